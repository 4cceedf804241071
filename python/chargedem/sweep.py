"""Run every point of a study on Dask distributed: ``chargedem sweep STUDY.toml``.

Study directory
---------------
``study.toml``
    The study file as given (its base config is copied beside it as ``base.toml`` when the study
    names one, so the directory is self-contained).
``points.json``
    The planned points of the last sweep: hash, seed, axes and grids of each.
``sweep.json``
    The outcome of the last sweep: one entry per point (status, error), counts, wall time.
``runs/<hash>/``
    One run directory per point (layout: :mod:`chargedem.run`), named by
    :func:`chargedem.study.config_hash` of the point's resolved config, plus
    ``point.json`` (the point's coordinates), ``error.json`` (the last failure: type, message,
    traceback, host) and, while a worker owns it, ``lock``.

Execution. Each point is one Dask task, :func:`run_point`, that runs in a worker process: it takes
the directory's lock, then runs the pipeline (:func:`chargedem.run.run`) or continues it from its
checkpoint (:func:`chargedem.run.resume`), and returns a small dict; everything else goes to disk.
By default the tasks go to a :class:`dask.distributed.LocalCluster` with one single-threaded worker
process per core; ``scheduler=ADDRESS`` sends them to an existing cluster instead, whose workers
must see the study directory at the same path (a shared file system).

Never twice. A rerun skips finished runs (``summary.json`` present) without submitting them,
resumes unfinished ones and, unless ``retry_failed``, leaves points that failed before alone
(they are reported again). The lock (``runs/<hash>/lock``: host, pid, time; refreshed every
:data:`HEARTBEAT_S` seconds) keeps two workers, of this sweep or of another, out of one directory;
a lock whose process is dead (same host) or whose heartbeat stopped (:data:`STALE_AFTER_S`) is
taken over, so a task that Dask retries after its worker died continues the run.

A cluster on SLURM (dask-jobqueue)::

    from dask_jobqueue import SLURMCluster
    cluster = SLURMCluster(cores=1, processes=1, memory="2GB", walltime="12:00:00")
    cluster.scale(jobs=100)
    print(cluster.scheduler_address)   # then: chargedem sweep STUDY.toml --scheduler tcp://...

Each job is one single-threaded worker; the study directory must be on the shared file system.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

from chargedem.io import atomic_write_text
from chargedem.study import Point, Study

RUNS_DIR = "runs"
STUDY_FILE = "study.toml"
BASE_FILE = "base.toml"
POINTS_FILE = "points.json"
SWEEP_FILE = "sweep.json"
POINT_FILE = "point.json"
ERROR_FILE = "error.json"
LOCK_FILE = "lock"
HEARTBEAT_S = 20.0
STALE_AFTER_S = 120.0

#: Outcomes of one point.
STATUSES = ("done", "resumed", "skipped", "failed", "failed-before", "busy")


class SweepError(RuntimeError):
    """The sweep cannot start (bad study directory, unreachable scheduler). One line."""


# -- locks ------------------------------------------------------------------------------------------------
class LockBusy(RuntimeError):
    """Another live process owns the run directory."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def lock_owner(run_dir: Path) -> Optional[dict]:
    """The content of the lock, with ``age_s`` since its last heartbeat; None if unlocked."""
    p = Path(run_dir) / LOCK_FILE
    try:
        info = json.loads(p.read_text())
        info["age_s"] = time.time() - p.stat().st_mtime
        return info
    except FileNotFoundError:
        return None
    except (ValueError, OSError):
        try:
            return {"host": "?", "pid": -1, "age_s": time.time() - p.stat().st_mtime}
        except FileNotFoundError:
            return None


def lock_is_stale(info: dict, stale_after: float = STALE_AFTER_S) -> bool:
    """Dead owner on this host, or a heartbeat older than ``stale_after`` seconds."""
    if info.get("host") == socket.gethostname() and isinstance(info.get("pid"), int) and info["pid"] > 0:
        if not _pid_alive(info["pid"]):
            return True
    return info.get("age_s", 0.0) > stale_after


class RunLock:
    """Exclusive ownership of a run directory (O_EXCL lock file, heartbeat thread, stale take-over)."""

    def __init__(self, run_dir: Path, heartbeat: float = HEARTBEAT_S, stale_after: float = STALE_AFTER_S):
        self.path = Path(run_dir) / LOCK_FILE
        self.heartbeat = heartbeat
        self.stale_after = stale_after
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.took_over: Optional[dict] = None

    def _try_create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            json.dump({"host": socket.gethostname(), "pid": os.getpid(), "since": time.time()}, f)
        return True

    def acquire(self, wait: float = 0.0, poll: float = 1.0) -> None:
        """Take the lock; wait up to ``wait`` seconds for a live owner; raise :class:`LockBusy`."""
        deadline = time.monotonic() + wait
        while True:
            if self._try_create():
                break
            info = lock_owner(self.path.parent)
            if info is None:
                continue  # released between the two calls
            if lock_is_stale(info, self.stale_after):
                # Remove only the stale file we looked at (a rename is atomic; another taker loses the race).
                grave = self.path.with_name(f".{LOCK_FILE}.stale.{os.getpid()}")
                try:
                    os.replace(self.path, grave)
                    grave.unlink()
                    self.took_over = info
                except FileNotFoundError:
                    pass
                continue
            if time.monotonic() >= deadline:
                raise LockBusy(f"{self.path.parent} is owned by pid {info.get('pid')} on {info.get('host')}")
            time.sleep(poll)
        self._stop.clear()
        self._thread = threading.Thread(target=self._beat, daemon=True, name=f"chargedem-lock-{self.path.parent.name}")
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat):
            try:
                os.utime(self.path)
            except FileNotFoundError:
                return

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        try:
            info = json.loads(self.path.read_text())
            if info.get("pid") == os.getpid() and info.get("host") == socket.gethostname():
                self.path.unlink()
        except (FileNotFoundError, ValueError):
            pass

    def __enter__(self) -> "RunLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


# -- one point (runs in a worker) -------------------------------------------------------------------
def run_point(run_dir: str, config_toml: str, meta: dict, retry_failed: bool = False, lock_wait: float = STALE_AFTER_S + 30.0,
              _abort_after_sample: Optional[int] = None) -> dict:
    """Run or continue the point in ``run_dir``; returns {hash, status, dir, error, wall_s}. Never raises.

    ``status`` is one of :data:`STATUSES`. The failure of the pipeline (any exception) is written
    to ``error.json`` and returned; the run directory keeps whatever the pipeline left (a
    checkpoint, so ``retry_failed`` continues it).
    """
    from chargedem.config import Config
    from chargedem.run import directory_state, resume, run

    out = Path(run_dir)
    t0 = time.perf_counter()
    res: dict[str, Any] = {"hash": meta.get("hash"), "dir": str(out), "status": "failed", "error": None, "host": socket.gethostname(), "pid": os.getpid()}
    out.mkdir(parents=True, exist_ok=True)
    lock = RunLock(out)
    try:
        lock.acquire(wait=lock_wait)
    except LockBusy as e:
        res.update(status="busy", error=str(e))
        return res
    try:
        atomic_write_text(out / POINT_FILE, json.dumps(meta, indent=2) + "\n")
        state = directory_state(out)
        err = out / ERROR_FILE
        if state == "finished":
            res["status"] = "skipped"
            return res
        if err.exists() and not retry_failed:
            res.update(status="failed-before", error=_read_error(out))
            return res
        err.unlink(missing_ok=True)
        try:
            if state == "unfinished":
                resume(out, quiet=True, abort_after_sample=_abort_after_sample)
                res["status"] = "resumed"
            else:
                cfg = Config.from_toml_string(config_toml, source=str(out / "config.toml"))
                run(cfg, out, quiet=True, abort_after_sample=_abort_after_sample)
                res["status"] = "done"
        except BaseException as e:  # noqa: BLE001  (recorded, never raised: the other points go on)
            if isinstance(e, (KeyboardInterrupt, SystemExit)):
                raise
            text = f"{type(e).__name__}: {e}"
            atomic_write_text(err, json.dumps({"type": type(e).__name__, "message": str(e), "traceback": traceback.format_exc(),
                                               "host": socket.gethostname(), "pid": os.getpid(), "time": time.time()}, indent=2) + "\n")
            res.update(status="failed", error=text)
    finally:
        lock.release()
        res["wall_s"] = time.perf_counter() - t0
    return res


def _read_error(run_dir: Path) -> str:
    try:
        e = json.loads((Path(run_dir) / ERROR_FILE).read_text())
        return f"{e.get('type', 'Error')}: {e.get('message', '')}"
    except (FileNotFoundError, ValueError):
        return "unknown error"


# -- the study directory ----------------------------------------------------------------------------------
def run_dir(study_dir: Path, point: Point) -> Path:
    return Path(study_dir) / RUNS_DIR / point.hash


def point_state(study_dir: Path, point: Point) -> str:
    """``finished``, ``failed`` (error.json), ``unfinished``, ``locked`` or ``new``."""
    from chargedem.run import directory_state

    d = run_dir(study_dir, point)
    if directory_state(d) == "finished":
        return "finished"
    if (d / ERROR_FILE).exists():
        return "failed"
    info = lock_owner(d)
    if info is not None and not lock_is_stale(info):
        return "locked"
    return "unfinished" if directory_state(d) == "unfinished" else "new"


def prepare_study_dir(study: Study, study_dir: Path) -> list[Point]:
    """Create the study directory (refusing one that holds another study) and write the plan."""
    study_dir = Path(study_dir)
    existing = study_dir / STUDY_FILE
    if existing.exists():
        import tomllib

        try:
            old = tomllib.loads(existing.read_text()).get("study", {}).get("name")
        except tomllib.TOMLDecodeError:
            old = None
        if old != study.name:
            raise SweepError(f"{study_dir} holds study {old!r}, not {study.name!r}; choose another --out")
    elif study_dir.exists() and any(study_dir.iterdir()):
        raise SweepError(f"{study_dir} exists, is not empty and holds no {STUDY_FILE}; choose another --out")
    points = study.points()
    (study_dir / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    text = study.text
    if study.spec.study.base_config is not None:
        atomic_write_text(study_dir / BASE_FILE, study.base.to_toml())
        text = _retarget_base(text, study.spec.study.base_config)
    atomic_write_text(study_dir / STUDY_FILE, text)
    atomic_write_text(study_dir / POINTS_FILE, json.dumps([p.meta() for p in points], indent=1) + "\n")
    return points


def _retarget_base(text: str, old: str) -> str:
    """Point ``base_config`` of the copied study file at the copied ``base.toml``."""
    lines = []
    for line in text.splitlines():
        if line.strip().startswith("base_config") and old in line:
            line = f'base_config = "{BASE_FILE}"'
        lines.append(line)
    return "\n".join(lines) + "\n"


def load_study_dir(study_dir: Path) -> Study:
    """The study of a study directory (from its ``study.toml``)."""
    p = Path(study_dir) / STUDY_FILE
    if not p.is_file():
        raise SweepError(f"{study_dir} holds no {STUDY_FILE}: not a study directory (create one with chargedem sweep)")
    return Study.from_toml(p)


# -- the sweep -----------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What a sweep did, one entry per point."""

    study_dir: Path
    results: list[dict] = field(default_factory=list)
    wall_s: float = 0.0

    def counts(self) -> dict[str, int]:
        c = {s: 0 for s in STATUSES}
        for r in self.results:
            c[r["status"]] = c.get(r["status"], 0) + 1
        return c

    @property
    def ok(self) -> bool:
        c = self.counts()
        return c["failed"] == 0 and c["failed-before"] == 0 and c["busy"] == 0

    def to_dict(self) -> dict:
        return {"study_dir": str(self.study_dir), "wall_s": self.wall_s, "counts": self.counts(), "results": self.results}


def _local_cluster(n_workers: int, dashboard: Optional[str]):
    import logging

    from dask.distributed import LocalCluster

    # The scheduler serves HTTP (metrics, dashboard) in any case; without --dashboard it takes a free port (":0")
    # rather than the default 8787, which another cluster on this machine may hold.
    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=dashboard or ":0", silence_logs=logging.ERROR,
                        env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})


def sweep(study: Study, study_dir: str | Path, *, scheduler: Optional[str] = None, n_workers: Optional[int] = None, retry_failed: bool = False,
          dashboard: Optional[str] = None, on_result: Optional[Callable[[dict, int, int], None]] = None, client=None,
          _abort_after_sample: Optional[dict[str, int]] = None) -> SweepResult:
    """Run every point of ``study`` that is not finished; returns a :class:`SweepResult`.

    ``scheduler``: address of an existing Dask scheduler; otherwise a LocalCluster of ``n_workers``
    (default: the number of cores) single-threaded worker processes is started and closed.
    ``client``: an existing :class:`dask.distributed.Client` (takes precedence). ``on_result`` is
    called as ``on_result(result, done, total)`` after each point. ``_abort_after_sample``: test
    hook, {hash: sample} makes those runs stop without a checkpoint after that sample.
    """
    from dask.distributed import Client, as_completed

    study_dir = Path(study_dir).resolve()
    t0 = time.perf_counter()
    points = prepare_study_dir(study, study_dir)
    result = SweepResult(study_dir)
    todo: list[Point] = []
    for p in points:
        state = point_state(study_dir, p)
        d = run_dir(study_dir, p)
        if state == "finished":
            result.results.append({"hash": p.hash, "dir": str(d), "status": "skipped", "error": None})
        elif state == "failed" and not retry_failed:
            result.results.append({"hash": p.hash, "dir": str(d), "status": "failed-before", "error": _read_error(d)})
        else:
            todo.append(p)
    total = len(points)
    done = len(result.results)
    for r in result.results:
        if on_result:
            on_result(r, done, total)
    if todo:
        own_cluster = None
        own_client = None
        try:
            if client is None:
                if scheduler is not None:
                    try:
                        own_client = Client(scheduler, timeout="30s")
                    except (OSError, TimeoutError) as e:
                        raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {e}") from None
                else:
                    own_cluster = _local_cluster(n_workers or os.cpu_count() or 1, dashboard)
                    own_client = Client(own_cluster)
                client = own_client
            futures = {}
            for p in todo:
                abort = (_abort_after_sample or {}).get(p.hash)
                fut = client.submit(run_point, str(run_dir(study_dir, p)), p.config.to_toml(), p.meta(), retry_failed, key=f"chargedem-run-{p.hash}",
                                    _abort_after_sample=abort, pure=False)
                futures[fut] = p
            for fut in as_completed(list(futures)):
                p = futures[fut]
                try:
                    r = fut.result()
                except Exception as e:  # noqa: BLE001  (KilledWorker after Dask's retries, a lost scheduler, ...)
                    d = run_dir(study_dir, p)
                    r = {"hash": p.hash, "dir": str(d), "status": "failed", "error": f"{type(e).__name__}: {e}"}
                    d.mkdir(parents=True, exist_ok=True)
                    atomic_write_text(d / ERROR_FILE, json.dumps({"type": type(e).__name__, "message": str(e), "traceback": "",
                                                                  "host": socket.gethostname(), "pid": os.getpid(), "time": time.time()}) + "\n")
                result.results.append(r)
                done += 1
                if on_result:
                    on_result(r, done, total)
        finally:
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()
    order = {p.hash: i for i, p in enumerate(points)}
    result.results.sort(key=lambda r: order.get(r["hash"], 0))
    result.wall_s = time.perf_counter() - t0
    atomic_write_text(study_dir / SWEEP_FILE, json.dumps(result.to_dict(), indent=1) + "\n")
    return result


def iter_runs(study_dir: Path) -> Iterator[tuple[dict, Path]]:
    """(point meta, run directory) for every planned point of the study directory (``points.json``)."""
    study_dir = Path(study_dir)
    p = study_dir / POINTS_FILE
    if not p.is_file():
        raise SweepError(f"{study_dir} holds no {POINTS_FILE}: run chargedem sweep first")
    for meta in json.loads(p.read_text()):
        yield meta, study_dir / RUNS_DIR / meta["hash"]


__all__ = ["sweep", "run_point", "SweepResult", "SweepError", "RunLock", "LockBusy", "lock_owner", "lock_is_stale", "point_state", "prepare_study_dir",
           "load_study_dir", "iter_runs", "STATUSES"]
