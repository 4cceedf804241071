"""The ``chargedem`` command line (typer)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True, help="chargedem: discrete-element simulation of charged granular matter (SI units).")
console = Console()
err_console = Console(stderr=True)


def _fail(message: str) -> None:
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def describe_fit(label: str, f: dict) -> str:
    """One line for a fit of ``chargedem analyze``: a line (slope, intercept) or a quadratic (R² only),
    or the reason it was not computed. A line through 2 points (a parabola through 3) has R² = 1 and
    no uncertainty; the line says so rather than print a perfect R²."""
    def g(x, spec: str) -> str:
        return "nan" if x is None else format(x, spec)

    n = f.get("n_points")
    exact = f" (through {n} points: exact, no uncertainty)" if n is not None and n <= (3 if "a" in f else 2) else (f", {n} points" if n else "")
    if "slope" in f:
        return (f"{label}: slope {g(f['slope'], '.4g')} +- {g(f.get('slope_err'), '.2g')}, intercept {g(f['intercept'], '.4g')} "
                f"+- {g(f.get('intercept_err'), '.2g')}, R2 = {g(f.get('r_squared'), '.3f')}{exact}")
    if "a" in f:
        return f"{label}: R2 = {g(f.get('r_squared'), '.3f')}{exact}"
    return f"{label}: {f.get('reason', 'not computed')}"


@app.command()
def validate(json_output: bool = typer.Option(False, "--json", help="print a JSON list instead of a table")) -> None:
    """Run the physical validation cases; exit status 1 if any fails."""
    from chargedem.validate import run_all

    results = run_all()
    if json_output:
        print(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        table = Table(title="chargedem validate")
        for col in ("case", "measured", "expected", "tolerance", "pass"):
            table.add_column(col)
        for r in results:
            unit = f" {r.unit}" if r.unit else ""
            table.add_row(r.name, f"{r.measured:.6g}{unit}", f"{r.expected:.6g}{unit}", f"{r.tolerance:.3g}{unit}", "[green]yes[/]" if r.passed else "[red]NO[/]")
        console.print(table)
    if not all(r.passed for r in results):
        raise typer.Exit(code=1)


@app.command()
def bench(
    json_output: bool = typer.Option(False, "--json", help="print a JSON object"),
    n: int = typer.Option(1000, "--n", min=1, help="free grains (box widened in x, y at fixed phi)"),
    steps: int = typer.Option(20_000, "--steps", min=1, help="timed steps per repeat"),
    repeats: int = typer.Option(5, "--repeats", min=1, help="repeats (median reported, min-max as noise)"),
    threads: int = typer.Option(1, "--threads", min=1, help="threads of a step, the Coulomb evaluation included (used from 10 000 particles on)"),
    model: str = typer.Option("mechanics", "--model", help="mechanics | full (with Coulomb forces at 1e-4)"),
    update: str = typer.Option("extrapolated", "--update", help="full model: extrapolated | adaptive | every-step"),
    dimension: int = typer.Option(3, "--dimension", help="3: the reference bed; 2: the reference 2D bed (preset paper-2d: 400 disks, area fraction 0.75, MMM1D)"),
) -> None:
    """Steps per second of the production loop of the reference bed, with a per-stage breakdown."""
    from chargedem.bench import run_bench

    if model not in ("mechanics", "full"):
        _fail(f"--model {model!r} is not allowed: use 'mechanics' or 'full'")
    if update not in ("adaptive", "extrapolated", "every-step"):
        _fail(f"--update {update!r} is not allowed: use 'adaptive', 'extrapolated' or 'every-step'")
    if dimension not in (2, 3):
        _fail(f"--dimension {dimension} is not allowed: use 3 or 2")
    config = None
    if dimension == 2:
        from chargedem.presets import paper_2d

        if n != 1000:
            _fail("--n applies to the 3D bed; the 2D reference bed is the paper-2d preset (400 disks)")
        config = paper_2d()
    result = run_bench(n=n, steps=steps, repeats=repeats, threads=threads, model=model, update=update, quiet=json_output, config=config)
    if json_output:
        print(json.dumps(result, indent=2))
        return
    console.print(
        f"[bold]{result['model']}[/], {result['dimension']}D, N = {result['n_particles']} free grains + {result['n_wall_grains']} wall grains, phi = {result['phi']:.3f}, "
        f"{threads} thread(s), {steps} steps x {repeats}"
    )
    console.print(
        f"steps/s: [bold]{result['steps_per_second']:.0f}[/] (min {result['steps_per_second_min']:.0f}, max {result['steps_per_second_max']:.0f}); "
        f"{result['ns_per_particle_step']:.1f} ns per particle-step"
    )
    if model == "full":
        console.print(
            f"electrostatics ({update}): {result['electrostatics_ms_per_evaluation']:.3f} ms per evaluation "
            f"(real space {result['electrostatics_real_ms_per_evaluation']:.3f}, mesh {result['electrostatics_mesh_ms_per_evaluation']:.3f}), "
            f"one every {result['electrostatics_interval_steps']:.1f} steps, {result['electrostatics_pair_list_builds']} pair-list builds; "
            f"update policy {result['electrostatics_policy_us_per_step']:.1f} µs per step; {result['electrostatics']}"
        )
    table = Table(title="time per stage (median repeat)")
    table.add_column("stage")
    table.add_column("seconds")
    table.add_column("share")
    total = sum(result["stages"].values()) or 1.0
    for k, v in result["stages"].items():
        table.add_row(k, f"{v:.3f}", f"{100 * v / total:.1f} %")
    console.print(table)


def _parse_set(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs; VALUE is read as a TOML value (a bare word is a string)."""
    import tomllib

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            _fail(f"--set {item!r} is not allowed: write --set section.key=value, e.g. --set shear.v_s=20")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value.strip()
    return out


@app.command()
def run(
    config: Optional[Path] = typer.Argument(None, help="run configuration (TOML); absent keys take their defaults"),
    preset: Optional[str] = typer.Option(None, "--preset", help="a named configuration: paper-3d, paper-3d-18pC, smoke, demo"),
    out: Optional[Path] = typer.Option(None, "--out", help="run directory (default: runs/<preset or config name>)"),
    resume: Optional[Path] = typer.Option(None, "--resume", help="continue the stopped run in this directory"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace a run already in --out (only its files are removed)"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress display (batch use)"),
    set_: list[str] = typer.Option([], "--set", help="override one value, e.g. --set shear.v_s=20 (repeatable)"),
) -> None:
    """Prepare, shear to a steady state, charge and run the production phase of one bed; write a run directory."""
    from chargedem.config import Config, ConfigError
    from chargedem.output import OutputError
    from chargedem.presets import preset as get_preset
    from chargedem.run import RunError, RunInterrupted
    from chargedem.run import resume as resume_run
    from chargedem.run import run as run_pipeline
    from chargedem.simulation import CheckpointError

    try:
        if resume is not None:
            if config is not None or preset is not None or set_ or out is not None or overwrite:
                _fail("--resume DIR continues a run with its own config: do not also give CONFIG, --preset, --set, --out or --overwrite")
            summary = resume_run(resume, quiet=quiet)
            target = resume
        else:
            if config is not None and preset is not None:
                _fail("give either CONFIG or --preset, not both")
            if config is not None:
                cfg = Config.from_toml(config)
                name = config.stem
            elif preset is not None:
                name = preset
                cfg = get_preset(name)
            else:
                from chargedem.presets import PRESETS

                _fail(f"give a CONFIG file or --preset NAME (presets: {', '.join(PRESETS)})")
            if set_:
                cfg = cfg.with_updates(**_parse_set(set_))
            target = out if out is not None else Path("runs") / name
            summary = run_pipeline(cfg, target, overwrite=overwrite, quiet=quiet, preset=preset if config is None else None, overrides=list(set_) or None)
    except RunInterrupted as e:
        err_console.print(f"[bold yellow]interrupted:[/] {e}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=130)
    except (ConfigError, RunError, CheckpointError, OutputError) as e:
        _fail(str(e))
    if not quiet:
        s = summary
        console.print(
            f"finished: {s['steps']} steps in {s['wall_seconds']:.0f} s; over t >= {s['average_from_s']:g} s: "
            f"dS = {_fmt(s['S_inf_delta']['mean'])} (S_raw {_fmt(s['S_inf_raw']['mean'])}, S_shuf {_fmt(s['S_inf_shuf']['mean'])}), "
            f"E_MI/E_ini = {_fmt(s['E_MI_rel']['mean'], '.5f')}",
            highlight=False,
        )
        console.print(f"run directory: {target}/ (figures in {target}/figures/)", highlight=False)


def _fmt(x, spec: str = "+.4f") -> str:
    return "nan" if x is None else format(x, spec)


@app.command()
def chain(
    sites: int = typer.Option(10, "--sites", min=2, help="sites of the chain"),
    strong: int = typer.Option(5, "--strong", min=0, help="sites with the strong charge +2q"),
    json_output: bool = typer.Option(False, "--json", help="print every ordering as JSON, sorted by energy"),
    figure: Optional[Path] = typer.Option(None, "--figure", help="write the paper's Fig. 4a to this PNG"),
) -> None:
    """The paper's 1D chain: every ordering of +2q and +q charges, energies in k_e q^2/a."""
    from chargedem.analysis.chain import chain_json
    from chargedem.analysis.plots import plot_chain

    if strong > sites:
        _fail(f"--strong {strong} is not allowed: at most --sites = {sites}")
    try:
        result = chain_json(sites, strong)
    except ValueError as e:
        _fail(str(e))
    if figure is not None:
        plot_chain(result, figure)
    if json_output:
        print(json.dumps(result, indent=2))
        return
    gs = result["ground_state"]
    console.print(f"{sites} sites, {strong} x (+2q), {sites - strong} x (+q): {len(result['orderings'])} orderings; energies in k_e q^2/a")
    console.print(f"ground state E = {gs['energy']:.6f} = {gs['energy_exact']}, {len(gs['sequences'])}-fold: {', '.join(gs['sequences'])}")
    if result["alternating_energy"] is not None:
        alt = result["alternating_energy"]
        console.print(f"alternating {result['alternating_sequence']}: E = {alt:.6f} = {result['alternating_energy_exact']} "
                      f"(ground state {100 * (gs['energy'] - alt) / alt:+.2f} %)")
    table = Table(title="lowest orderings")
    table.add_column("rank")
    table.add_column("sequence")
    table.add_column("E [k_e q^2/a]")
    for k, o in enumerate(result["orderings"][:10], 1):
        table.add_row(str(k), o["sequence"], f"{o['energy']:.6f}")
    console.print(table)
    if figure is not None:
        console.print(f"figure: {figure}")


@app.command()
def demo(out: Path = typer.Option(Path("demo-output"), "--out", help="output directory"), quiet: bool = typer.Option(False, "--quiet")) -> None:
    """The paper's reference case, shortened (about 10 minutes): prepare, shear, charge, produce; print where the figures are."""
    from chargedem.demo import run_demo
    from chargedem.run import RunInterrupted

    try:
        run_demo(out, quiet=quiet)
    except RunInterrupted as e:
        err_console.print(f"[bold yellow]interrupted:[/] {e}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=130)
    except (ValueError, RuntimeError) as e:
        _fail(str(e))

# -- the study: sweep, analyze, reproduce ---------------------------------------------------------------------
def _sweep_progress(quiet: bool):
    """A rich progress bar over runs and a callback for :func:`chargedem.sweep.sweep`."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=err_console, disable=quiet)
    tasks: dict[str, int] = {}

    def on_result(name: str, r: dict, done: int, total: int) -> None:
        if name not in tasks:
            tasks[name] = progress.add_task(name, total=total)
        progress.update(tasks[name], completed=done, total=total)
        if r["status"] in ("failed", "busy") and not quiet:
            progress.console.print(f"[red]{r['status']}[/] {r['dir']}: {r.get('error')}", highlight=False, soft_wrap=True)

    return progress, on_result


def _print_counts(res) -> None:
    c = res.counts()
    console.print(
        f"{c['done']} done, {c['resumed']} resumed, {c['skipped']} already finished, {c['failed']} failed"
        + (f", {c['failed-before']} failed before (not retried; --retry-failed)" if c["failed-before"] else "")
        + (f", {c['busy']} busy (owned by another process)" if c["busy"] else "")
        + f" in {res.wall_s:.0f} s",
        highlight=False,
    )
    for r in res.results:
        if r["status"] in ("failed", "failed-before"):
            console.print(f"  [red]failed[/] {r['dir']}: {r['error']}", highlight=False, soft_wrap=True)


@app.command()
def sweep(
    study: str = typer.Argument(..., help="study file (TOML), or the name of a bundled study (quick-3d, paper-3d, ...)"),
    out: Optional[Path] = typer.Option(None, "--out", help="study directory (default: runs/<study name>)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="address of a running Dask scheduler (default: a LocalCluster on this machine)"),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="LocalCluster workers, one single-threaded process each (default: one per core)"),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="run again the points that failed before (default: report them, run nothing)"),
    dashboard: Optional[str] = typer.Option(None, "--dashboard", help="serve the LocalCluster's Dask dashboard at this address, e.g. :8787"),
    dry_run: bool = typer.Option(False, "--dry-run", help="validate the study and list its runs and their state; run nothing"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bar"),
) -> None:
    """Run every point of a study on Dask; finished runs are skipped, unfinished ones resumed, failures recorded."""
    from chargedem.study import StudyError, load_study
    from chargedem.sweep import SweepError, point_state, run_dir
    from chargedem.sweep import sweep as run_sweep

    try:
        st = load_study(study)
        target = out if out is not None else Path("runs") / st.name
        if dry_run:
            points = st.points()
            table = Table(title=f"{st.name}: {len(points)} runs")
            for col in ("run directory", "grids", "point", "seed", "state"):
                table.add_column(col)
            for p in points:
                axes = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in p.axes.items())
                table.add_row(str(run_dir(target, p)), ",".join(p.grids), axes, str(p.seed), point_state(target, p))
            console.print(table)
            return
        progress, cb = _sweep_progress(quiet)
        with progress:
            res = run_sweep(st, target, scheduler=scheduler, n_workers=workers, retry_failed=retry_failed, dashboard=dashboard,
                            on_result=lambda r, d, t: cb(st.name, r, d, t))
    except (StudyError, SweepError) as e:
        _fail(str(e))
    _print_counts(res)
    console.print(f"study directory: {res.study_dir}/ (analyse with: chargedem analyze {res.study_dir})", highlight=False)
    if not res.ok:
        raise typer.Exit(code=1)


@app.command()
def analyze(
    study_dir: Path = typer.Argument(..., help="study directory written by chargedem sweep"),
    average_from: Optional[float] = typer.Option(None, "--average-from", min=0, help="S_inf window t >= this [s] (default: the study's [analysis] average_from)"),
    json_output: bool = typer.Option(False, "--json", help="print the fits as JSON"),
    no_figures: bool = typer.Option(False, "--no-figures", help="write the table only"),
) -> None:
    """Ensemble statistics over seeds, the paper's fits and figures of a study directory (written to STUDY_DIR/analysis/)."""
    from chargedem.analyze import analyze as run_analysis
    from chargedem.study import StudyError
    from chargedem.sweep import SweepError

    try:
        a = run_analysis(study_dir, average_from=average_from, figures=not no_figures)
    except (StudyError, SweepError) as e:
        _fail(str(e))
    if json_output:
        from chargedem.analyze import _plain

        print(json.dumps(_plain({k: v for k, v in a.fits.items()}), indent=2))
        return
    n_fin = sum(1 for s in a.status if s["state"] == "finished")
    console.print(f"{len(a.points)} points from {n_fin} finished runs of {len(a.status)}", highlight=False)
    for key, label in (("s_max_vs_phi", "max dS_inf vs phi"), ("v_opt_vs_phi", "optimal v_s vs phi"), ("T_vs_v", "T vs v_s (quadratic)"), ("D_vs_v", "D_z vs v_s")):
        console.print(describe_fit(label, a.fits.get(key) or {}), highlight=False)
    console.print(f"table: {study_dir / 'analysis' / 'table.csv'}; figures: {study_dir / 'analysis' / 'figures'}/ ({len(a.figures)} drawn)", highlight=False)


@app.command()
def reproduce(
    scale: str = typer.Option("quick", "--scale", help="quick (the pipeline end to end, about 1 h on 2 cores), standard (the trimmed study of docs/study.md, about 7 h) or paper (the full study, for a cluster)"),
    out: Optional[Path] = typer.Option(None, "--out", help="output directory (default: runs/reproduce-<scale>)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="address of a running Dask scheduler (default: a LocalCluster)"),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="LocalCluster workers (default: one per core)"),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="run again the points that failed before"),
    no_run: bool = typer.Option(False, "--no-run", help="run nothing: analyse and report what --out holds now (a stopped or running reproduction)"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bar"),
) -> None:
    """The paper's whole study: sweep the bundled studies, analyse them and write a self-contained report.html."""
    from chargedem.reproduce import reproduce as run_reproduce
    from chargedem.study import StudyError
    from chargedem.sweep import SweepError

    progress, cb = _sweep_progress(quiet)
    try:
        with progress:
            path = run_reproduce(scale, out, scheduler=scheduler, n_workers=workers, retry_failed=retry_failed, no_run=no_run, on_result=cb,
                                 log=lambda m: progress.console.print(m, highlight=False, soft_wrap=True))
    except (StudyError, SweepError) as e:
        _fail(str(e))
    console.print(f"report: {path}", highlight=False)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)
