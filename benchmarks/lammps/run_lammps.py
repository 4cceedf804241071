"""Time LAMMPS on the exported reference bed: N repeats, one rank, one thread.

Run with the LAMMPS venv after make_inputs.py, with the background simulation paused:

    /work/runs/quiet.sh /work/lammps-venv/bin/python benchmarks/lammps/run_lammps.py contacts
    /work/runs/quiet.sh /work/lammps-venv/bin/python benchmarks/lammps/run_lammps.py coulomb

Each repeat is a fresh LAMMPS instance: read bed.data, ``run WARMUP`` (untimed: builds the
tangential contact history, and for coulomb sets up pppm), then ``run STEPS``; the rate is
STEPS / (LAMMPS's "Loop time" of the second run), which excludes the run setup. Prints JSON
with steps_per_second per repeat, the median, min and max, the LAMMPS timing breakdown of
the median repeat (seconds) and the pppm settings LAMMPS chose.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from _lmp import HERE, make_lammps, parse_log

DEFAULTS = {  # input, timed steps, warm-up steps, repeats
    "contacts": ("in.contacts", 20_000, 1_000, 5),
    "coulomb": ("in.coulomb", 2_000, 200, 3),
    "contacts_classic": ("in.contacts_classic", 20_000, 1_000, 5),
    "coulomb_classic": ("in.coulomb_classic", 2_000, 200, 3),
}


def one_run(inp: str, steps: int, warmup: int, variables: dict, log: Path) -> dict:
    lmp = make_lammps(log, {"steps": steps, "warmup": warmup, **variables})
    cwd = os.getcwd()
    os.chdir(HERE)
    t0 = time.perf_counter()
    try:
        lmp.file(inp)
    finally:
        os.chdir(cwd)
    wall = time.perf_counter() - t0
    lmp.close()
    info = parse_log(log.read_text())
    assert info["loop_steps"] == steps, info
    info["wall_s_incl_setup_and_warmup"] = wall
    info["steps_per_second"] = steps / info["loop_time_s"]
    if info.get("cpu_use_percent"):
        # LAMMPS's "% CPU use" = process CPU time / loop wall time: below 100 % the rank was
        # descheduled (other jobs, hypervisor steal); steps per CPU-second discounts that.
        info["steps_per_cpu_second"] = steps / (info["loop_time_s"] * info["cpu_use_percent"] / 100.0)
    return info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=sorted(DEFAULTS))
    ap.add_argument("--steps", type=int)
    ap.add_argument("--warmup", type=int)
    ap.add_argument("--repeats", type=int)
    ap.add_argument("--var", action="append", default=[], metavar="NAME=VALUE", help="LAMMPS -var, e.g. acc=3e-6, table=12, rc=0.003")
    ap.add_argument("--min-cpu", type=float, default=0.0, help="discard (and redo) repeats whose LAMMPS '%% CPU use' is below this (shared machines)")
    ap.add_argument("--max-attempts", type=int, help="give up after this many runs (default: 3 x repeats)")
    ap.add_argument("--time-budget", type=float, default=80.0, help="start no new run after this many seconds [s]")
    ap.add_argument("--keep-logs", type=Path, help="copy the LAMMPS logs into this folder")
    args = ap.parse_args()
    inp, steps, warmup, repeats = DEFAULTS[args.case]
    steps = args.steps or steps
    warmup = args.warmup if args.warmup is not None else warmup
    repeats = args.repeats or repeats
    variables = dict(v.split("=", 1) for v in args.var)

    load0 = os.getloadavg()
    runs, rejected = [], []
    max_attempts = args.max_attempts or 3 * repeats
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        attempt = 0
        while len(runs) < repeats and attempt < max_attempts and (attempt == 0 or time.perf_counter() - start < args.time_budget):
            log = Path(tmp) / f"log.{args.case}.{attempt}"
            run = one_run(inp, steps, warmup, variables, log)
            attempt += 1
            (runs if run.get("cpu_use_percent", 100.0) >= args.min_cpu else rejected).append(run)
            if args.keep_logs:
                args.keep_logs.mkdir(parents=True, exist_ok=True)
                (args.keep_logs / log.name).write_text(log.read_text())
    if not runs:
        raise SystemExit(json.dumps({"case": args.case, "error": f"no run reached {args.min_cpu} % CPU use", "rejected_cpu_use_percent": [r.get("cpu_use_percent") for r in rejected], "rejected_steps_per_second": [r["steps_per_second"] for r in rejected]}))
    rates = [run["steps_per_second"] for run in runs]
    median = statistics.median(rates)
    mid = runs[sorted(range(len(rates)), key=rates.__getitem__)[len(rates) // 2]]
    result = {
        "case": args.case,
        "input": inp,
        "variables": variables,
        "steps": steps,
        "warmup_steps": warmup,
        "repeats": len(runs),
        "repeats_requested": repeats,
        "min_cpu_percent": args.min_cpu,
        "rejected_cpu_use_percent": [run.get("cpu_use_percent") for run in rejected],
        "rejected_steps_per_second": [run["steps_per_second"] for run in rejected],
        "steps_per_second_each": rates,
        "steps_per_second": median,
        "cpu_use_percent_each": [run.get("cpu_use_percent") for run in runs],
        "steps_per_cpu_second_each": [run.get("steps_per_cpu_second") for run in runs],
        "steps_per_cpu_second_median": statistics.median([run.get("steps_per_cpu_second", float("nan")) for run in runs]),
        "steps_per_second_min": min(rates),
        "steps_per_second_max": max(rates),
        "ms_per_step_by_stage_median_run": {k: 1e3 * v / steps for k, v in mid.get("stages_s", {}).items()},
        "neighbors_per_atom": mid.get("neighbors_per_atom"),
        "neighbor_builds": mid.get("neighbor_builds"),
        "neighbor_cutoff_m": mid.get("neighbor_cutoff"),
        "host": platform.node(),
        "loadavg_at_start": load0,
        "omp_threads": os.environ.get("OMP_NUM_THREADS"),
    }
    for k in ("g_ewald", "mesh", "order", "estimated_absolute_rms_force_error"):
        if k in mid:
            result[k] = mid[k]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
