#!/bin/bash
# The thread target of docs/performance.md in one window: `chargedem bench` at N = 10^5 with
# 1 and 2 threads, alternating, ROUNDS times, for each model; prints each run and the ratio of
# the medians, with the vCPUs' cache-line round trip before and after. This host's speed drifts
# by up to ~30 % over minutes, so only runs taken back to back compare.
#
#   benchmarks/threads.sh [ROUNDS] [STEPS]      (defaults 3, 300)
#
# CHARGEDEM (default: .venv/bin/chargedem) names the interpreter.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
rounds=${1:-3}
steps=${2:-300}
chargedem=${CHARGEDEM:-$here/../.venv/bin/chargedem}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# The vCPUs' cache-line round trip before and after (host_probes.c, if a C compiler is here):
# on this host it varies several-fold within an hour, and the two-thread ratio with it.
probe() { if [ -x "$dir/probes" ]; then "$dir/probes" pingpong; fi; }
if command -v cc >/dev/null 2>&1; then cc -O2 -pthread "$here/host_probes.c" -o "$dir/probes" 2>/dev/null || true; fi
probe
for model in mechanics full; do
  for r in $(seq "$rounds"); do
    for t in 1 2; do
      "$chargedem" bench --json --model "$model" --n 100000 --steps "$steps" --repeats 3 --threads "$t" >"$dir/$model-$r-$t.json" 2>/dev/null
    done
  done
  python3 - "$dir" "$model" "$rounds" <<'PY'
import json, statistics, sys
d, model, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
runs = {1: [], 2: []}
for r in range(1, rounds + 1):
    for t in (1, 2):
        b = json.load(open(f"{d}/{model}-{r}-{t}.json"))
        runs[t].append(b["steps_per_second"])
        st = {k: round(v, 3) for k, v in b["stages"].items()}
        print(model, t, "thread(s):", round(b["steps_per_second"], 1), "steps/s; peak RSS", b["peak_rss_bytes"] // 2**20, "MiB;", st)
m1, m2 = statistics.median(runs[1]), statistics.median(runs[2])
print(f"{model}: median {m1:.1f} (1 thread) and {m2:.1f} (2 threads) steps/s: {m2 / m1:.2f}x")
PY
done
probe
