"""Files of a run directory: the HDF5 time series and the GSD trajectory.

Time series (``timeseries.h5``). Tables are HDF5 groups; a column is a dataset whose first axis is
the row, with ``units`` and ``description`` attributes (``"1"`` for dimensionless). The root
carries ``format``, ``format_version``, ``chargedem_version`` and ``config_toml``. The writer keeps
the rows in memory and replaces the whole file atomically (write a temporary file, then rename)
on every :meth:`TimeSeries.flush`: a reader, even one opening the file while the run goes on,
always sees a complete file, and a killed run never leaves a half-written one. The files are
small (hundreds of rows), so rewriting is cheap.

Trajectory (``trajectory.gsd``). HOOMD schema, read by OVITO and ``gsd.hoomd``: types
``['weak', 'strong', 'wall']``, ``particles.position`` (centred box, see :func:`gsd_box`),
``diameter``, ``charge``, ``velocity``, ``typeid``; ``log/chargedem/time`` is the time since
charging [s] and ``configuration.step`` the step count. Particles are in id order.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

import numpy as np

from chargedem.io import atomic_path

TIMESERIES_FORMAT = "chargedem-timeseries"
TIMESERIES_VERSION = 1
GSD_TYPES = ["weak", "strong", "wall"]
TYPE_WEAK, TYPE_STRONG, TYPE_WALL = 0, 1, 2


class OutputError(RuntimeError):
    """A run file is missing, corrupt or not what it should be."""


@dataclasses.dataclass(frozen=True)
class Column:
    """One column of a table: a value (or fixed-shape array) per row."""

    name: str
    units: str
    description: str
    shape: tuple[int, ...] = ()
    dtype: str = "f8"


class TimeSeries:
    """Tables of rows, kept in memory and written atomically to one HDF5 file.

    Parameters
    ----------
    path
        The HDF5 file.
    tables
        Table name -> columns. Every row of a table must give every column.
    attrs
        Root attributes (strings and numbers).
    """

    def __init__(self, path: str | Path, tables: Mapping[str, Iterable[Column]], attrs: Optional[Mapping[str, Any]] = None):
        self.path = Path(path)
        self.tables: dict[str, list[Column]] = {name: list(cols) for name, cols in tables.items()}
        self.attrs = dict(attrs or {})
        self.statics: dict[str, tuple[np.ndarray, str, str]] = {}
        self._rows: dict[str, dict[str, list]] = {t: {c.name: [] for c in cols} for t, cols in self.tables.items()}

    def set_static(self, name: str, value: np.ndarray, units: str, description: str) -> None:
        """A dataset at the root that does not grow (e.g. slice edges)."""
        self.statics[name] = (np.asarray(value), units, description)

    def n_rows(self, table: str) -> int:
        cols = self.tables[table]
        return len(self._rows[table][cols[0].name]) if cols else 0

    def append(self, table: str, row: Mapping[str, Any]) -> None:
        """Add one row; raises ``KeyError`` naming a missing or unknown column."""
        cols = self.tables[table]
        names = {c.name for c in cols}
        unknown = set(row) - names
        if unknown:
            raise KeyError(f"table {table!r} has no column(s) {sorted(unknown)}")
        for c in cols:
            if c.name not in row:
                raise KeyError(f"row of table {table!r} lacks column {c.name!r}")
            v = np.asarray(row[c.name], dtype=c.dtype)
            if v.shape != c.shape:
                raise ValueError(f"column {table}/{c.name} takes shape {c.shape}, got {v.shape}")
            self._rows[table][c.name].append(v)

    def column(self, table: str, name: str) -> np.ndarray:
        """The rows so far of one column."""
        c = next(c for c in self.tables[table] if c.name == name)
        vals = self._rows[table][name]
        return np.array(vals, dtype=c.dtype).reshape((len(vals),) + c.shape)

    def truncate(self, table: str, keep: np.ndarray | int) -> None:
        """Keep the first ``keep`` rows (an int) or the rows where ``keep`` (a bool mask) is true."""
        n = self.n_rows(table)
        mask = np.arange(n) < keep if isinstance(keep, (int, np.integer)) else np.asarray(keep, dtype=bool)
        for name, vals in self._rows[table].items():
            self._rows[table][name] = [v for v, k in zip(vals, mask) if k]

    def flush(self) -> None:
        """Replace the file atomically with everything so far."""
        import h5py

        with atomic_path(self.path) as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = TIMESERIES_FORMAT
                f.attrs["format_version"] = TIMESERIES_VERSION
                for k, v in self.attrs.items():
                    f.attrs[k] = v
                for name, (value, units, desc) in self.statics.items():
                    d = f.create_dataset(name, data=value)
                    d.attrs["units"] = units
                    d.attrs["description"] = desc
                for table, cols in self.tables.items():
                    g = f.create_group(table)
                    for c in cols:
                        d = g.create_dataset(c.name, data=self.column(table, c.name), maxshape=(None,) + c.shape, chunks=True)
                        d.attrs["units"] = c.units
                        d.attrs["description"] = c.description
        self.path.chmod(0o644)

    def load_rows(self) -> None:
        """Read the rows of an existing file (to continue a run); the columns must match."""
        import h5py

        try:
            f = h5py.File(self.path, "r")
        except OSError as e:
            raise OutputError(f"time series {self.path} cannot be read ({e})") from None
        with f:
            if f.attrs.get("format") != TIMESERIES_FORMAT:
                raise OutputError(f"{self.path} is not a chargedem time series")
            for table, cols in self.tables.items():
                if table not in f:
                    raise OutputError(f"time series {self.path} lacks table {table!r}")
                for c in cols:
                    if c.name not in f[table]:
                        raise OutputError(f"time series {self.path} lacks column {table}/{c.name}")
                    self._rows[table][c.name] = list(np.asarray(f[table][c.name][()], dtype=c.dtype))


def read_timeseries(path: str | Path) -> dict[str, Any]:
    """Read a time series file: ``{table: {column: array}}`` plus ``"units"`` and ``"attrs"``.

    Works on a file that a running simulation is still writing (it is replaced atomically).
    """
    import h5py

    out: dict[str, Any] = {"units": {}, "attrs": {}}
    with h5py.File(path, "r") as f:
        out["attrs"] = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        for key, item in f.items():
            if isinstance(item, h5py.Group):
                out[key] = {name: ds[()] for name, ds in item.items()}
                out["units"][key] = {name: str(ds.attrs.get("units", "")) for name, ds in item.items()}
            else:
                out[key] = item[()]
                out["units"][key] = str(item.attrs.get("units", ""))
    return out


# -- GSD -------------------------------------------------------------------------------------------
def gsd_box(lx: float, ly: float, wall_z: np.ndarray, radius_mean: float) -> tuple[list[float], float]:
    """HOOMD box [Lx, Ly, Lz, 0, 0, 0] holding the walls, and the z of its centre [m].

    L_z spans the wall grains' outer tangent planes, (z_top − z_bot) + 2R̄. HOOMD boxes are centred
    on the origin, so positions are written shifted by (L_x/2, L_y/2, z_centre).
    """
    lz = float(wall_z[1] - wall_z[0]) + 2.0 * radius_mean
    return [float(lx), float(ly), lz, 0.0, 0.0, 0.0], float(0.5 * (wall_z[0] + wall_z[1]))


class Trajectory:
    """Appends frames to a GSD file (opened, appended, closed per frame)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def append(self, *, step: int, time: float, positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray,
               charges: np.ndarray, typeid: np.ndarray, box: tuple[float, float], wall_z: np.ndarray, radius_mean: float,
               dimension: int = 3) -> None:
        """Write one frame; arrays are in the order they should appear (id order).

        A 2D bed (disks in the x–z plane) is written in GSD's 2D mode: (x, z) become the frame's
        (x, y), z = 0, and the box is [L_x, L_gap, 0].
        """
        import gsd.hoomd

        hbox, zc = gsd_box(box[0], box[1], wall_z, radius_mean)
        pos = np.array(positions, dtype=float)
        vel = np.array(velocities, dtype=float)
        pos[:, 0] = np.mod(pos[:, 0], box[0]) - 0.5 * box[0]
        pos[:, 1] = np.mod(pos[:, 1], box[1]) - 0.5 * box[1]
        pos[:, 2] -= zc
        if dimension == 2:
            pos = np.column_stack([pos[:, 0], pos[:, 2], np.zeros(len(pos))])
            vel = np.column_stack([vel[:, 0], vel[:, 2], np.zeros(len(vel))])
            hbox = [hbox[0], hbox[2], 0.0, 0.0, 0.0, 0.0]
        frame = gsd.hoomd.Frame()
        frame.configuration.step = int(step)
        frame.configuration.dimensions = int(dimension)
        frame.configuration.box = hbox
        frame.particles.N = len(pos)
        frame.particles.types = list(GSD_TYPES)
        frame.particles.typeid = np.asarray(typeid, dtype=np.uint32)
        frame.particles.position = pos.astype(np.float32)
        frame.particles.velocity = vel.astype(np.float32)
        frame.particles.diameter = (2.0 * np.asarray(radii)).astype(np.float32)
        frame.particles.charge = np.asarray(charges, dtype=np.float32)
        frame.log["chargedem/time"] = np.array([time], dtype=np.float64)
        new = not self.path.exists()
        with gsd.hoomd.open(str(self.path), mode="a") as traj:
            traj.append(frame)
        if new:
            self.path.chmod(0o644)

    def n_frames(self) -> int:
        import gsd.hoomd

        if not self.path.exists():
            return 0
        with gsd.hoomd.open(str(self.path), mode="r") as traj:
            return len(traj)

    def truncate(self, max_step: int) -> int:
        """Keep the frames with ``configuration.step <= max_step`` (rewritten atomically); return their number."""
        import gsd.hoomd

        if not self.path.exists():
            return 0
        try:
            with gsd.hoomd.open(str(self.path), mode="r") as traj:
                frames = [frame for frame in traj if frame.configuration.step <= max_step]
        except Exception as e:  # gsd raises RuntimeError/OSError of several kinds on damage
            raise OutputError(f"trajectory {self.path} cannot be read ({e}); move it away to continue without it") from None
        with atomic_path(self.path) as tmp:
            tmp.unlink()
            with gsd.hoomd.open(str(tmp), mode="w") as out:
                for frame in frames:
                    out.append(frame)
        self.path.chmod(0o644)
        return len(frames)


__all__ = [
    "Column",
    "TimeSeries",
    "read_timeseries",
    "Trajectory",
    "gsd_box",
    "GSD_TYPES",
    "OutputError",
    "TYPE_WEAK",
    "TYPE_STRONG",
    "TYPE_WALL",
]
