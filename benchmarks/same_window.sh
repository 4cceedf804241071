#!/bin/bash
# chargedem against LAMMPS in one window: this host's speed drifts by up to ~30 % over hours, so
# only figures taken back to back compare (docs/performance.md). Prints the mechanics rates of
# `chargedem bench` and of LAMMPS `pair granular` (benchmarks/lammps, its README for the set-up:
# LAMMPS in its own venv, inputs from make_inputs.py) and their ratio.
#
#   benchmarks/same_window.sh [REPEATS]
#
# CHARGEDEM (default: .venv/bin/chargedem) and LAMMPS_PYTHON (default: /work/lammps-venv/bin/python)
# name the two interpreters. Pause anything else that runs (e.g. kill -STOP a background sweep).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repeats=${1:-5}
chargedem=${CHARGEDEM:-$here/../.venv/bin/chargedem}
lammps_python=${LAMMPS_PYTHON:-/work/lammps-venv/bin/python}
ours=$("$chargedem" bench --json --repeats "$repeats" 2>/dev/null)
theirs=$(cd "$here/lammps" && "$lammps_python" run_lammps.py contacts --repeats "$repeats" 2>/dev/null)
python3 - "$ours" "$theirs" <<'PY'
import json, sys
a, b = json.loads(sys.argv[1]), json.loads(sys.argv[2])
ra, rb = a["steps_per_second"], b["steps_per_second"]
print(f"chargedem mechanics {ra:.0f} steps/s ({a['steps_per_second_min']:.0f}-{a['steps_per_second_max']:.0f}); "
      f"LAMMPS pair granular {rb:.0f} ({b['steps_per_second_min']:.0f}-{b['steps_per_second_max']:.0f}); ratio {ra / rb:.2f}")
PY
