"""Measured rms Coulomb force error of LAMMPS coul/long + pppm (slab) on the reference bed.

Run with the LAMMPS venv, after make_inputs.py:

    /work/lammps-venv/bin/python benchmarks/lammps/check_accuracy.py [ACC ...]

For each pppm accuracy ACC (LAMMPS: absolute, in units of the force between two electrons
one Angstrom apart, i.e. 2.307e-8 N in units si), runs in.coulomb_only (coul/long + pppm with
``kspace_modify slab 3.0``, ``run 0``), takes the per-atom forces and compares them with
reference_forces.npy (chargedem's exact 2D-periodic Ewald sum, accuracy 1e-7). Prints JSON:
the mesh and order LAMMPS chose, g_ewald, and rms|F_lammps - F_ref| / rms|F_ref| over the
free (charged) grains.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from _lmp import HERE, make_lammps, parse_log


def measure(acc: float, workdir: Path, rc: float | None = None, table: int = 0) -> dict:
    ref = np.load(HERE / "reference_forces.npy")
    log = workdir / f"log.accuracy.{acc:g}"
    lmp = make_lammps(log, {"acc": acc, "table": table, **({"rc": rc} if rc else {})})
    cwd = os.getcwd()
    os.chdir(HERE)
    try:
        lmp.file("in.coulomb_only")
    finally:
        os.chdir(cwd)
    n = lmp.extract_global("nlocal")
    ids = np.asarray(lmp.numpy.extract_atom("id"))[:n].copy()
    f = np.asarray(lmp.numpy.extract_atom("f"))[:n].copy()
    q = np.asarray(lmp.numpy.extract_atom("q"))[:n].copy()
    lmp.close()
    order = np.argsort(ids)
    f, q = f[order], q[order]
    charged = q != 0
    err = f[charged] - ref[charged]
    rms_ref = float(np.sqrt(np.mean(np.sum(ref[charged] ** 2, axis=1))))
    rms_err = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    info = parse_log(log.read_text())
    keep = ("g_ewald", "mesh", "order", "estimated_absolute_rms_force_error")
    res = {"accuracy": acc, "r_cut": rc, "table_bits": table, **{k: info[k] for k in keep if k in info}}
    res.update(
        rms_reference_force=rms_ref,
        rms_error=rms_err,
        relative_rms_error=rms_err / rms_ref,
        max_relative_error=float(np.max(np.linalg.norm(err, axis=1)) / rms_ref),
        net_force=float(np.linalg.norm(f[charged].sum(axis=0)) / rms_ref),
    )
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("acc", type=float, nargs="*", default=[1e-5], help="pppm accuracies to try")
    ap.add_argument("--rc", type=float, default=None, help="coul/long cutoff [m] (default: the one in in.coulomb_only)")
    ap.add_argument("--table", type=int, default=0, help="coul/long table bits (0: analytic erfc, this folder's choice; 12: the LAMMPS default)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = [measure(a, Path(tmp), args.rc, args.table) for a in args.acc]
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
