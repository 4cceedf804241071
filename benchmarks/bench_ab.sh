#!/bin/bash
# Same-window A/B of `chargedem bench` between two builds of the extension module: each round
# copies OLD.so, then NEW.so, over the checkout's python/chargedem/_core.abi3.so and runs the
# same bench, so that both see the same machine (this host's speed drifts by ~30 % over hours).
#
#   benchmarks/bench_ab.sh OLD.so NEW.so ROUNDS -- [chargedem bench args]
#   e.g. benchmarks/bench_ab.sh /tmp/s3.so /tmp/new.so 3 -- --model full --steps 5000 --repeats 3
#
# CHECKOUT (default: this repository) is an editable install with its venv in CHECKOUT/.venv;
# use a separate worktree if studies run from this one. NEW.so is left in place at the end.
set -euo pipefail
OLD=$1; NEW=$2; N=$3; shift 4
CHECKOUT=${CHECKOUT:-$(cd "$(dirname "$0")/.." && pwd)}
SO=$CHECKOUT/python/chargedem/_core.abi3.so
for i in $(seq "$N"); do
  for tag in OLD NEW; do
    if [ $tag = OLD ]; then cp "$OLD" "$SO"; else cp "$NEW" "$SO"; fi
    "$CHECKOUT/.venv/bin/chargedem" bench "$@" --json 2>/dev/null | "$CHECKOUT/.venv/bin/python" -c "
import json, sys
d = json.load(sys.stdin)
print('$tag', round(d['steps_per_second']), 'steps/s; ms/eval', round(d.get('electrostatics_ms_per_evaluation') or 0, 3),
      {k: round(v, 3) for k, v in d.get('stages', {}).items()})"
  done
done
cp "$NEW" "$SO"
