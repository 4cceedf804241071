#!/bin/bash
# One round of issue #6's targets in one window (docs/performance.md, "Where it stands"):
# `chargedem bench --json` for both models at N = 10^3, 10^4 and 10^5 (20 000, 2000 and 300
# steps, 3 repeats each), the full model with the forces evaluated every step (4000 steps), and
# benchmarks/threads.sh 3 300, with the memory's speed before and after; then each target's
# figure. Takes 3-5 minutes.
#
#   benchmarks/targets.sh [OUT]      (OUT: a folder for the JSON files; default a temporary one)
#
# CHARGEDEM (default: .venv/bin/chargedem) names the interpreter. This host's speed drifts by up
# to ~30 % within an hour: compare only rounds taken back to back.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
chargedem=${CHARGEDEM:-$here/../.venv/bin/chargedem}
out=${1:-$(mktemp -d)}
mkdir -p "$out"
# The memory's speed before and after (host_probes.c's stream probe, if a C compiler is here):
# ns per 64-byte line of an in-place pass over 0.5 MiB (L2), 32 MiB (the L3's size) and 128 MiB
# (memory). Other guests on the host share the L3 and the memory: in a slow spell the N = 10^5
# runs slow down with the last two while the N = 1000 runs, in L2, do not.
probes=$(mktemp)
trap 'rm -f "$probes"' EXIT
if command -v cc >/dev/null 2>&1; then
  cc -O3 -march=native -pthread "$here/host_probes.c" -o "$probes" 2>/dev/null || cc -O2 -pthread "$here/host_probes.c" -o "$probes" 2>/dev/null || true
fi
memory() { if [ -x "$probes" ] && [ -s "$probes" ]; then "$probes" stream 0.5 32 128 | awk 'NR > 1 { printf "%s%s", sep, $2; sep = " / " } END { print " ns per line at 0.5 / 32 / 128 MiB" }'; fi; }
memory >"$out/memory.txt" || true
for model in full mechanics; do
  "$chargedem" bench --json --model "$model" --n 1000 --steps 20000 --repeats 3 >"$out/$model-1000.json"
  "$chargedem" bench --json --model "$model" --n 10000 --steps 2000 --repeats 3 >"$out/$model-10000.json"
  "$chargedem" bench --json --model "$model" --n 100000 --steps 300 --repeats 3 >"$out/$model-100000.json"
done
"$chargedem" bench --json --model full --update every-step --steps 4000 --repeats 3 >"$out/every-step.json"
CHARGEDEM=$chargedem "$here/threads.sh" 3 300 >"$out/threads.txt" 2>&1
memory >>"$out/memory.txt" || true
python3 - "$out" <<'PY'
import json, re, sys
d = sys.argv[1]
get = lambda name: json.load(open(f"{d}/{name}.json"))
print(f"results in {d}")
for model, target in (("full", 15000), ("mechanics", 20000)):
    a, b, c = (get(f"{model}-{n}") for n in (1000, 10000, 100000))
    ns = [x["ns_per_particle_step"] for x in (a, b, c)]
    print(f"{model}: {a['steps_per_second']:.0f} steps/s at N = 1000 (target >= {target}); "
          f"ns per particle-step {ns[0]:.1f} / {ns[1]:.1f} / {ns[2]:.1f}: "
          f"10^4/10^3 {ns[1] / ns[0]:.2f}, 10^5/10^3 {ns[2] / ns[0]:.2f} (targets <= 1.3); "
          f"peak RSS at 10^5 {c['peak_rss_bytes'] / 2**20:.0f} MiB (target < 1024)")
print(f"full, every step: {get('every-step')['steps_per_second']:.0f} steps/s (target >= 1500)")
for line in open(f"{d}/threads.txt"):
    line = line.strip()
    if line.endswith("x"):
        print(line, "(target >= 1.6x)")
    elif "round trip" in line:
        print(line)
for when, line in zip(("before", "after"), open(f"{d}/memory.txt")):
    print(f"memory {when}: {line.strip()}")
PY
