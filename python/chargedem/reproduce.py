"""The paper's whole study in one call: ``chargedem reproduce [--scale quick|standard|paper] [--out DIR]``.

Scales: ``quick`` checks the whole pipeline in about an hour on 2 cores (its verdicts are noise,
not findings); ``standard`` is the trimmed study of ``docs/study.md`` (about 7 h on 2 cores);
``paper`` is the full study, for a cluster.

For the scale S, the bundled studies ``S-3d`` (reference case, φ × v_s grid, charge magnitudes),
``S-2d`` and ``S-lees-edwards`` are each swept into ``OUT/<study name>/`` and analysed; then
``OUT/report.html`` is written (:mod:`chargedem.report`). A study that this chargedem cannot run
yet (2D, Lees–Edwards) is listed in the report as "not run" with the reason. Stopping and calling
again continues: finished runs are skipped and unfinished ones resumed from their checkpoints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from chargedem.report import Part, write_report
from chargedem.study import StudyError, bundled_studies, load_study

SCALES = ("quick", "standard", "paper")
PARTS = (("3d", "3D: reference case, φ × v_s grid, charge magnitudes"), ("2d", "2D variant (Fig. 5d)"), ("lees-edwards", "Lees–Edwards control"))


def reproduce(scale: str = "quick", out: str | Path | None = None, *, scheduler: Optional[str] = None, n_workers: Optional[int] = None,
              retry_failed: bool = False, no_run: bool = False, on_result: Optional[Callable[[str, dict, int, int], None]] = None,
              log: Callable[[str], None] = print) -> Path:
    """Sweep, analyse and report every bundled study of ``scale``; returns the path of ``report.html``.

    ``no_run``: sweep nothing; analyse and report what the study directories hold now (for a
    reproduction that was stopped, or is still running elsewhere).
    """
    from chargedem.analyze import analyze
    from chargedem.sweep import sweep

    if scale not in SCALES:
        raise StudyError(f"--scale {scale!r} is not allowed (scales: {', '.join(SCALES)})")
    out = Path(out) if out is not None else Path("runs") / f"reproduce-{scale}"
    out.mkdir(parents=True, exist_ok=True)
    available = bundled_studies()
    parts: list[Part] = []
    for suffix, title in PARTS:
        name = f"{scale}-{suffix}"
        if name not in available:
            parts.append(Part(name, title, reason="no bundled study file"))
            continue
        try:
            study = load_study(available[name])
        except StudyError as e:
            parts.append(Part(name, title, reason=str(e).split(": ", 1)[-1]))
            log(f"{name}: not run: {e}")
            continue
        counts = None
        if no_run:
            if not (out / name / "points.json").is_file():
                parts.append(Part(name, title, reason=f"not swept yet (run chargedem reproduce --scale {scale} --out {out})"))
                continue
        else:
            log(f"{name}: {len(study.points())} runs into {out / name}")
            res = sweep(study, out / name, scheduler=scheduler, n_workers=n_workers, retry_failed=retry_failed,
                        on_result=(lambda r, d, t, _n=name: on_result(_n, r, d, t)) if on_result else None)
            counts = res.counts()
            log(f"{name}: " + ", ".join(f"{v} {k}" for k, v in counts.items() if v) + f" in {res.wall_s:.0f} s")
        a = analyze(out / name)
        parts.append(Part(name, title, analysis=a, notes=tuple(study.spec.study.notes), sweep=counts))
    return write_report(out / "report.html", parts, scale=scale)


__all__ = ["reproduce", "SCALES"]
