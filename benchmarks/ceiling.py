"""What a second core can give on this host, beside what chargedem's threads take from it.

At N = 10^5 (the bench's tiled reference bed, sorted as a run keeps it), per round and back to
back:

- alone: one process steps STEPS steps on one thread;
- pair:  two such processes step at once (started together, after both have loaded): their
         summed steps/s over `alone` is the most any two-thread run can reach on this host, as
         two processes share nothing but the machine (caches, memory bandwidth, the
         hypervisor's time);
- two:   one process steps on two threads.

Prints each round, then the medians of pair/alone (the host's ceiling), two/alone (the thread
target of docs/performance.md) and two/pair (the parallel efficiency that is chargedem's own).
Unlike two `chargedem bench` processes, whose loading phases overlap the other's timed steps,
the processes here start their timed steps at one agreed time; `overlap` is the fraction of
the longer timed window that both share.

    .venv/bin/python benchmarks/ceiling.py [--model mechanics|full] [--rounds 3] [--steps 1000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LEAD_SECONDS = 12.0  # room for the processes to load the bed before the agreed start


def _step(snapshot: str, threads: int, start: float, steps: int) -> None:
    """Child process: load, sort, wait for `start` (a Unix time), step; print the window."""
    from chargedem.simulation import Simulation

    sim = Simulation.load_checkpoint(snapshot, threads=threads)
    sim.sort_particles()
    sim.step(20)
    while time.time() < start:
        time.sleep(0.005)
    t0 = time.time()
    sim.step(steps)
    t1 = time.time()
    print(json.dumps({"t0": t0, "t1": t1, "rate": steps / (t1 - t0)}))


def _run(snapshot: Path, threads: list[int], steps: int) -> list[dict]:
    """Starts one child per entry of `threads` at one agreed time; their windows."""
    start = time.time() + LEAD_SECONDS
    cmd = lambda t: [sys.executable, __file__, "--child", str(snapshot), str(t), repr(start), str(steps)]
    procs = [subprocess.Popen(cmd(t), stdout=subprocess.PIPE, text=True) for t in threads]
    out = []
    for p in procs:
        text, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"a stepping process failed (exit {p.returncode})")
        out.append(json.loads(text.strip().splitlines()[-1]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=["mechanics", "full"], default="mechanics")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args()
    if args.rounds < 1 or args.steps < 1:
        raise SystemExit(f"--rounds {args.rounds} and --steps {args.steps} must be at least 1")
    from chargedem import bench

    _, base = bench.bench_bed(100_000)
    bench.charge_for_model(base, args.model)
    with tempfile.TemporaryDirectory() as tmp:
        snapshot = Path(tmp) / "bed.h5"
        base.save_checkpoint(snapshot)
        del base
        ceiling, target, efficiency = [], [], []
        for r in range(1, args.rounds + 1):
            (alone,) = _run(snapshot, [1], args.steps)
            a, b = _run(snapshot, [1, 1], args.steps)
            (two,) = _run(snapshot, [2], args.steps)
            pair = a["rate"] + b["rate"]
            overlap = (min(a["t1"], b["t1"]) - max(a["t0"], b["t0"])) / max(a["t1"] - a["t0"], b["t1"] - b["t0"])
            ceiling.append(pair / alone["rate"])
            target.append(two["rate"] / alone["rate"])
            efficiency.append(two["rate"] / pair)
            print(f"{args.model} round {r}: alone {alone['rate']:.1f}; two processes {a['rate']:.1f} + {b['rate']:.1f} "
                  f"(overlap {overlap:.2f}); two threads {two['rate']:.1f} steps/s", flush=True)
    med = statistics.median
    print(f"{args.model}: medians: two processes/alone {med(ceiling):.2f}x (the host's ceiling), "
          f"two threads/alone {med(target):.2f}x, two threads/two processes {med(efficiency):.2f}")


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--child":
        _step(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]))
    else:
        main()
