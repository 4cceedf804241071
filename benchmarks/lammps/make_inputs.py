"""Export chargedem's prepared reference bed to LAMMPS and write the two LAMMPS inputs.

Run with the chargedem environment (it needs ``chargedem``, not LAMMPS):

    /work/main/.venv/bin/python benchmarks/lammps/make_inputs.py [--out DIR]

Writes into DIR (default: this folder):

* ``bed.data``       the sheared 1000-grain bed of ``chargedem.bench.bench_bed(1000)`` (the
                     state ``chargedem bench`` times), 1000 free grains (type 1) + 2 x 100 wall
                     grains (type 2 bottom, 3 top), positions, radii, equal masses, velocities,
                     angular velocities, and the bench charges (+q/+2q, q = 0.05 pC, exact 50/50
                     split, seed 0, ``chargedem.bench.reference_charges``; walls neutral);
* ``in.contacts``    granular contacts only;
* ``in.coulomb``     the same plus coul/long + pppm with the slab correction;
* ``in.contacts_classic``, ``in.coulomb_classic`` the same with pair gran/hooke/history;
* ``in.coulomb_only`` coul/long + pppm alone, ``run 0`` (used by check_accuracy.py);
* ``reference_forces.npy`` exact Coulomb forces on every atom (ids 1..N order) from
                     ``chargedem.electrostatics.slab_forces(..., accuracy=1e-7, method="ewald2d")``
                     (the 2D-periodic slab Ewald sum), for check_accuracy.py;
* ``bed.json``       what was exported and the derived contact parameters.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from chargedem.bench import bench_bed, reference_charges
from chargedem.electrostatics import slab_forces

HERE = Path(__file__).resolve().parent

# Real-space cutoff of coul/long: 5 R̄ (the r_c of chargedem's validated P3M settings, physics.md §4).
R_CUT_FACTOR = 5.0
# Slab factor: the mesh box is 3 x the LAMMPS box height (physics.md §4: L_z >= 2.3 H_w).
SLAB = 3.0
# Default pppm accuracy (LAMMPS: absolute, in units of the force between two unit charges
# (e) one Angstrom apart, 2.307e-8 N in units si). Tuned with check_accuracy.py so that the
# measured rms force error is at most 1.2e-4 of the rms Coulomb force (1.07e-4 with
# ``pair_modify table 0``, which the inputs set); see README.md.
PPPM_ACCURACY = 3.0e-6


def contact_parameters(cfg) -> dict:
    """LAMMPS granular parameters standing in for chargedem's Walton-Braun + Haff-Werner law."""
    c = cfg.contact
    rbar = cfg.particles.radius_mean
    m = 4.0 / 3.0 * math.pi * rbar**3 * cfg.particles.density
    m_eff = m / 2.0  # grain-grain reduced mass (LAMMPS also uses m/2 against the moving wall grains)
    k_n = c.k_unload  # hooke stiffness = k_u (the earlier comparison's choice)
    e = math.sqrt(c.k_load / c.k_unload)  # Walton-Braun restitution, 0.935
    # linear spring-dashpot with this restitution: zeta = -ln e / sqrt(pi^2 + ln^2 e)
    zeta = -math.log(e) / math.sqrt(math.pi**2 + math.log(e) ** 2)
    eta_n = 2.0 * zeta * math.sqrt(m_eff * k_n)  # [kg/s]
    eta_n0 = eta_n / m_eff  # 'damping mass_velocity': eta_n = eta_n0 * m_eff  [1/s]
    # Haff-Werner gamma_t = (2/7) m_eff / tau_t; LAMMPS: gamma_t = x_gamma_t * eta_n
    gamma_t = (2.0 / 7.0) * m_eff / c.sticking_time
    x_gamma_t = gamma_t / eta_n
    k_t = c.k_tangential if c.k_tangential is not None else (2.0 / 7.0) * c.k_load  # chargedem's Cundall-Strack default
    return {
        "mass": m,
        "k_n": k_n,
        "restitution": e,
        "zeta": zeta,
        "eta_n": eta_n,
        "eta_n0": eta_n0,
        "k_t": k_t,
        "gamma_t": gamma_t,
        "x_gamma_t": x_gamma_t,
        "mu": c.mu,
    }


def write_data(path: Path, sim, charges: np.ndarray, rbar: float) -> dict:
    lx, ly = sim.box
    pos = sim.positions.copy()
    pos[:, 0] = np.mod(pos[:, 0], lx)
    pos[:, 1] = np.mod(pos[:, 1], ly)
    pos[pos[:, 0] >= lx, 0] = 0.0
    pos[pos[:, 1] >= ly, 1] = 0.0
    vel = sim.velocities
    omega = sim.angular_velocities
    radii = sim.radii
    mass = sim.masses
    kinds = sim.kinds  # 0 free, 1 bottom wall, 2 top wall -> LAMMPS types 1, 2, 3
    zw = sim.wall_z
    zlo, zhi = float(zw[0] - rbar), float(zw[1] + rbar)
    density = mass / (4.0 / 3.0 * math.pi * radii**3)
    n = len(radii)
    lines = [
        "chargedem reference bed (bench_bed(1000)), units si; atom_style hybrid sphere charge",
        "",
        f"{n} atoms",
        "3 atom types",
        "",
        f"0.0 {lx!r} xlo xhi",
        f"0.0 {ly!r} ylo yhi",
        f"{zlo!r} {zhi!r} zlo zhi",
        "",
        "Atoms # hybrid",
        "",
    ]
    # hybrid sphere charge: id type x y z diameter density q
    for i in range(n):
        x, y, z = (float(c) for c in pos[i])
        lines.append(f"{i + 1} {int(kinds[i]) + 1} {x!r} {y!r} {z!r} {float(2.0 * radii[i])!r} {float(density[i])!r} {float(charges[i])!r}")
    lines += ["", "Velocities", ""]
    # hybrid sphere charge: id vx vy vz wx wy wz
    for i in range(n):
        w = [float(c) for c in omega[i]] if kinds[i] == 0 else [0.0, 0.0, 0.0]
        vx, vy, vz = (float(c) for c in vel[i])
        lines.append(f"{i + 1} {vx!r} {vy!r} {vz!r} {w[0]!r} {w[1]!r} {w[2]!r}")
    path.write_text("\n".join(lines) + "\n")
    return {"positions": pos, "zlo": zlo, "zhi": zhi}


COMMON = """# {title}
# generated by make_inputs.py from chargedem's reference bed; units si
# variables (set with -var NAME VALUE): warmup (untimed steps), steps (timed steps)
variable        warmup index {warmup}
variable        steps  index {steps}
units           si
dimension       3
boundary        p p f
atom_style      hybrid sphere charge
atom_modify     map array
comm_modify     vel yes
newton          on
read_data       bed.data
group           free type 1
group           bottom type 2
group           top type 3
{pair}
neighbor        {skin!r} bin
neigh_modify    delay 0 every 1 check yes
timestep        {dt!r}
fix             integrate free nve/sphere
fix             wall_bottom bottom move linear {vw_bottom!r} 0.0 0.0
fix             wall_top top move linear {vw_top!r} 0.0 0.0
thermo_style    custom step atoms ke pe
thermo          1000000
"""

RUNS = """run             ${warmup}
run             ${steps}
"""


def granular_coeff(cp: dict, prefix: str) -> str:
    return (
        f"pair_coeff      * * {prefix}hooke {cp['k_n']!r} {cp['eta_n0']!r} "
        f"tangential linear_history {cp['k_t']!r} {cp['x_gamma_t']!r} {cp['mu']!r} damping mass_velocity"
    )


def classic_args(cp: dict) -> str:
    """gran/hooke/history Kn Kt gamma_n gamma_t xmu dampflag (gamma in 1/s, times m_eff)."""
    return f"{cp['k_n']!r} {cp['k_t']!r} {cp['eta_n0']!r} {cp['x_gamma_t'] * cp['eta_n0']!r} {cp['mu']!r} 1"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--accuracy", type=float, default=PPPM_ACCURACY, help="pppm accuracy written into in.coulomb (LAMMPS units: absolute)")
    args = ap.parse_args()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    cfg, sim = bench_bed(1000)
    rbar = cfg.particles.radius_mean
    charges = reference_charges(sim)
    cp = contact_parameters(cfg)
    exported = write_data(out / "bed.data", sim, charges, rbar)

    skin = cfg.integrator.skin if cfg.integrator.skin is not None else 0.2 * rbar
    vw = cfg.shear.v_s * 2.0 * rbar
    # wall velocities as chargedem has them (bottom -x, top +x)
    kinds = sim.kinds
    v = sim.velocities
    vw_bottom = float(v[kinds == 1, 0][0])
    vw_top = float(v[kinds == 2, 0][0])
    assert abs(abs(vw_bottom) - vw) < 1e-12 and abs(abs(vw_top) - vw) < 1e-12
    r_cut = R_CUT_FACTOR * rbar
    fmt = dict(skin=skin, dt=cfg.integrator.dt, vw_bottom=vw_bottom, vw_top=vw_top)

    # Two spellings of the same contact model: "granular" (pair_style granular: hooke +
    # linear_history + mass_velocity damping) and "classic" (pair_style gran/hooke/history,
    # the older dedicated implementation of the same law).
    styles = {
        "": ("granular", granular_coeff(cp, "")),
        "_classic": ("gran/hooke/history " + classic_args(cp), None),
    }
    for suffix, (style, coeff) in styles.items():
        name = style.split()[0]
        pair = f"pair_style      {style}" + (f"\n{coeff}" if coeff else "\npair_coeff      * *")
        (out / f"in.contacts{suffix}").write_text(
            COMMON.format(title=f"contacts only: pair {name}", warmup=1000, steps=20000, pair=pair, **fmt) + RUNS
        )
        if coeff:
            gran = f"pair_style      hybrid/overlay granular coul/long ${{rc}}\n" + granular_coeff(cp, "granular ")
        else:
            gran = f"pair_style      hybrid/overlay {style} coul/long ${{rc}}\npair_coeff      * * {name}"
        pair_c = (
            gran
            + "\npair_coeff      1 1 coul/long\n"
            + "pair_modify     pair coul/long table ${table}\n"
            + "kspace_style    pppm ${acc}\n"
            + f"kspace_modify   slab {SLAB}"
        )
        head = f"variable        acc index {args.accuracy!r}\nvariable        rc  index {r_cut!r}\nvariable        table index 0\n"
        (out / f"in.coulomb{suffix}").write_text(
            COMMON.format(title=f"contacts + electrostatics: {name} + coul/long + pppm with slab correction", warmup=200, steps=2000, pair=head + pair_c, **fmt)
            + RUNS
        )
    # electrostatics alone, run 0, for the accuracy check
    (out / "in.coulomb_only").write_text(
        f"""# coul/long + pppm (slab) alone, run 0: per-atom Coulomb forces for check_accuracy.py
variable        acc index {args.accuracy!r}
variable        rc  index {r_cut!r}
variable        table index 0
units           si
dimension       3
boundary        p p f
atom_style      hybrid sphere charge
atom_modify     map array
newton          on
read_data       bed.data
pair_style      coul/long ${{rc}}
pair_coeff      * *
pair_modify     table ${{table}}
kspace_style    pppm ${{acc}}
kspace_modify   slab {SLAB}
neighbor        {skin!r} bin
run             0
"""
    )

    free = sim.free
    t0 = time.perf_counter()
    f_free, energy = slab_forces(exported["positions"][free], charges[free], sim.box, accuracy=1e-7, method="ewald2d")
    t_ref = time.perf_counter() - t0
    f_ref = np.zeros((len(charges), 3))
    f_ref[free] = f_free
    np.save(out / "reference_forces.npy", f_ref)

    info = {
        "source": "chargedem.bench.bench_bed(1000) (prepared + 1 s pre-shear, cached)",
        "sim_time": sim.time,
        "n_free": int(free.sum()),
        "n_wall": int((~free).sum()),
        "box": [*sim.box, exported["zlo"], exported["zhi"]],
        "wall_z": [float(z) for z in sim.wall_z],
        "phi": sim.solid_fraction,
        "radius_min_max": [float(sim.radii[free].min()), float(sim.radii[free].max())],
        "contacts_chargedem": sim.contact_count(),
        "q": 5e-14,
        "total_charge": float(charges.sum()),
        "dt": cfg.integrator.dt,
        "skin": skin,
        "v_w": vw,
        "r_cut_coul": r_cut,
        "slab": SLAB,
        "pppm_accuracy": args.accuracy,
        "contact": cp,
        "reference": {"method": "ewald2d", "accuracy": 1e-7, "seconds": t_ref, "energy": energy,
                      "rms_force": float(np.sqrt(np.mean(np.sum(f_free**2, axis=1))))},
    }
    (out / "bed.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps(info, indent=2))


if __name__ == "__main__":
    main()
