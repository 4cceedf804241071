"""Helpers shared by run_lammps.py and check_accuracy.py (run with the LAMMPS venv's python).

The PyPI ``lammps`` wheel links ``libmpi.so.12``, which the ``mpich`` wheel (the ``lammps[mpi]``
extra) puts in ``<venv>/lib`` where the loader does not look: preload it by path first.
"""

from __future__ import annotations

import ctypes
import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _preload_mpi() -> None:
    lib = Path(sys.prefix) / "lib" / "libmpi.so.12"
    if lib.is_file():
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)


def make_lammps(log: Path, variables: dict | None = None):
    """A one-rank, one-thread LAMMPS instance logging to ``log`` (nothing on the screen)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _preload_mpi()
    from lammps import lammps

    args = ["-nocite", "-screen", "none", "-log", str(log)]
    for k, v in (variables or {}).items():
        args += ["-var", str(k), str(v)]
    return lammps(cmdargs=args)


def parse_log(text: str) -> dict:
    """PPPM settings and the last run's loop time and timing breakdown from a LAMMPS log."""
    out: dict = {}
    m = re.search(r"G vector \(1/distance\) = (\S+)", text)
    if m:
        out["g_ewald"] = float(m.group(1))
    m = re.search(r"grid = (\d+) (\d+) (\d+)", text)
    if m:
        out["mesh"] = [int(g) for g in m.groups()]
    m = re.search(r"stencil order = (\d+)", text)
    if m:
        out["order"] = int(m.group(1))
    m = re.search(r"estimated absolute RMS force accuracy = (\S+)", text)
    if m:
        out["estimated_absolute_rms_force_error"] = float(m.group(1))
    m = re.search(r"estimated relative force accuracy = (\S+)", text)
    if m:
        out["estimated_relative_force_accuracy_lammps_units"] = float(m.group(1))
    loops = re.findall(r"Loop time of (\S+) on (\d+) procs for (\d+) steps", text)
    if loops:
        t, procs, steps = loops[-1]
        out["loop_time_s"] = float(t)
        out["procs"] = int(procs)
        out["loop_steps"] = int(steps)
    cpu = re.findall(r"(\S+)% CPU use with", text)
    if cpu:
        out["cpu_use_percent"] = float(cpu[-1])
    blocks = text.split("MPI task timing breakdown:")
    if len(blocks) > 1:
        stages = {}
        for line in blocks[-1].splitlines()[3:12]:
            cols = [c.strip() for c in line.split("|")]
            if len(cols) >= 3 and cols[0] and cols[0][0].isalpha():
                try:
                    stages[cols[0]] = float(cols[2])
                except ValueError:
                    pass
        out["stages_s"] = stages
    m = re.findall(r"Ave neighs/atom = (\S+)", text)
    if m:
        out["neighbors_per_atom"] = float(m[-1])
    m = re.findall(r"Neighbor list builds = (\d+)", text)
    if m:
        out["neighbor_builds"] = int(m[-1])
    m = re.findall(r"master list distance cutoff = (\S+)", text)
    if m:
        out["neighbor_cutoff"] = float(m[-1])
    return out
