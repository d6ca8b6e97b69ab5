"""The DEM run folder: JSON, CSV histories and profiles, VTU snapshots with a PVD index.

Files of a run folder (architecture.md, design rule 7)::

    config.json      resolved configuration + package versions + date (resolved_config)
    stats.json       the bridge's InterfaceStats (written by the scenario)
    history.csv      one row every N steps (History; resumable)
    profiles.csv     profiles across the height at the residual state (write_profiles_csv)
    particles_*.vtu  grain/member snapshots (write_particles_vtu), walls_*.vtu (write_mesh_vtu)
    particles.pvd    ParaView time-series index (write_pvd)
    checkpoint.npz   engine state (System.save; numpy.savez + JSON, no pickle)

Every file is written atomically (temp file in the same folder, then os.replace), except
history.csv, which is appended one flushed row at a time and truncated on resume.

JSON: numpy scalars and arrays, tuples, dataclasses, paths and mappings are converted to
plain JSON.  Non-finite floats are written as ``null`` (default, ``nonfinite="null"``) or as
the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"`` (``nonfinite="string"``); the file is
always strict JSON (``allow_nan=False``).  CSV: comma separated, one header line, floats
with ``repr`` (round-trip exact), non-finite as ``nan``, ``inf``, ``-inf``.
"""
from __future__ import annotations

import csv
import datetime as _dt
import io as _io
import json
import os
import platform
import xml.etree.ElementTree as ET
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from dembc_common.files import (atomic_output, atomic_write_bytes, atomic_write_json,
                                atomic_write_text, read_json, to_jsonable)

from .walls import Plane

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_write_json", "read_json",
           "to_jsonable", "History", "read_history", "write_profiles_csv", "read_profiles_csv",
           "write_particles_vtu", "write_mesh_vtu", "write_pvd", "read_pvd", "resolved_config",
           "STATE_SCHEMA", "state_dict", "system_config", "write_state", "read_state",
           "save_system", "load_extra"]


# ------------------------------------------------------------------ atomic files
# atomic_write_text/bytes/json, to_jsonable and read_json are dembc_common.files' (imported above)


# ------------------------------------------------------------------ CSV


def _cell(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if v is None:
        return "nan"
    return str(v)


def _columns_from_rows(header: Sequence[str], rows: Iterable[Sequence[str]]) -> dict:
    cols = list(zip(*rows)) if rows else [()] * len(header)
    out = {}
    for name, col in zip(header, cols):
        try:
            a = np.array([float(x) for x in col], float)
            if a.size and all(("." not in x and "e" not in x.lower() and "n" not in x.lower())
                              for x in col):
                a = a.astype(np.int64)        # an all-integer column (e.g. step) stays integer
        except ValueError:
            a = np.array(col, dtype=str)
        out[name] = a
    return out


def _read_csv(path) -> tuple[list[str], list[list[str]]]:
    with open(path, encoding="utf-8", newline="") as fh:
        text = fh.read()
    complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
    rows = list(csv.reader(_io.StringIO(complete)))
    if not rows:
        raise ValueError(f"{path}: empty CSV file (no header)")
    header = rows[0]
    return header, [r for r in rows[1:] if len(r) == len(header)]


class History:
    """Append-only CSV time series, one flushed row at a time (``history.csv``).

    ``History(path, columns)`` starts a new file with the header (an existing file is
    replaced); ``History.resume(path, up_to_step)`` reopens an existing one after dropping the
    rows with ``step > up_to_step`` and any partially written last line, so that a run resumed
    from a checkpoint at ``up_to_step`` does not duplicate rows.  Rows are dicts keyed by the
    column names (missing keys are written as ``nan``) or sequences in column order.
    """

    def __init__(self, path, columns: Sequence[str], _append: bool = False):
        self.path = Path(path)
        self.columns = list(columns)
        if len(set(self.columns)) != len(self.columns) or not self.columns:
            raise ValueError(f"History columns must be unique and non-empty: {self.columns}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not _append:
            atomic_write_text(self.path, ",".join(self.columns) + "\n")
        self._fh = open(self.path, "a", encoding="utf-8", newline="")
        self._w = csv.writer(self._fh, lineterminator="\n")

    @classmethod
    def resume(cls, path, up_to_step: int, step_column: str = "step",
               columns: Sequence[str] | None = None) -> "History":
        """Reopen ``path`` keeping the rows with ``step <= up_to_step`` (an absent file is
        started fresh with ``columns``).  ``columns``, if given, must match the header."""
        p = Path(path)
        if not p.exists():
            if columns is None:
                raise FileNotFoundError(f"{p}: no history to resume and no columns given")
            return cls(p, columns)
        header, rows = _read_csv(p)
        if columns is not None and list(columns) != header:
            raise ValueError(f"{p}: header {header} differs from the columns {list(columns)}")
        if step_column not in header:
            raise ValueError(f"{p}: no column {step_column!r} in {header}")
        k = header.index(step_column)
        keep = [r for r in rows if float(r[k]) <= up_to_step]
        buf = _io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        w.writerows(keep)
        atomic_write_text(p, buf.getvalue())
        return cls(p, header, _append=True)

    def append(self, row) -> None:
        """Write one row and flush it."""
        if isinstance(row, Mapping):
            unknown = set(row) - set(self.columns)
            if unknown:
                raise KeyError(f"History: unknown columns {sorted(unknown)}")
            vals = [row.get(c) for c in self.columns]
        else:
            vals = list(row)
            if len(vals) != len(self.columns):
                raise ValueError(f"History: {len(vals)} values for {len(self.columns)} columns")
        self._w.writerow([_cell(v) for v in vals])
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> "History":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_history(path) -> dict:
    """``history.csv`` as a dict of numpy arrays (integer columns as int64, numbers as float,
    anything else as str); a partially written last line is ignored."""
    return _columns_from_rows(*_read_csv(path))


def write_profiles_csv(path, columns: Mapping[str, Any]) -> None:
    """Write equal-length 1-D columns (``profiles.csv``) atomically, header = the keys."""
    names = list(columns)
    arrs = [np.asarray(columns[n]).reshape(-1) for n in names]
    if len({len(a) for a in arrs}) > 1:
        raise ValueError("profiles: columns of different lengths: "
                         + ", ".join(f"{n}={len(a)}" for n, a in zip(names, arrs)))
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*arrs):
        w.writerow([_cell(v.item() if isinstance(v, np.generic) else v) for v in row])
    atomic_write_text(path, buf.getvalue())


def read_profiles_csv(path) -> dict:
    """``profiles.csv`` as a dict of numpy arrays."""
    return _columns_from_rows(*_read_csv(path))


# ------------------------------------------------------------------ VTU / PVD


def _atomic_meshio(path, mesh) -> None:
    import meshio

    with atomic_output(path, suffix=".vtu") as tmp:
        meshio.write(tmp, mesh, file_format="vtu")


def write_particles_vtu(path, centres, radii, point_data: Mapping[str, Any] | None = None) -> None:
    """Spheres as VTK vertices with point data (like YADE's VTKRecorder "spheres"): always
    ``radius``; add e.g. grain_id, velocity (N, 3), omega (N, 3), rotation_y, displacement
    (N, 3), force (N, 3).  In ParaView: Glyph -> Sphere, scale by ``radius`` (factor 2 for a
    unit-diameter glyph)."""
    import meshio
    X = np.ascontiguousarray(np.asarray(centres, float).reshape(-1, 3))
    n = len(X)
    data = {"radius": np.asarray(radii, float).reshape(n)}
    for k, v in (point_data or {}).items():
        a = np.asarray(v)
        if a.shape[0] != n:
            raise ValueError(f"point data {k!r} has {a.shape[0]} rows for {n} points")
        data[k] = a if a.dtype.kind in "fiu" else a.astype(float)
    mesh = meshio.Mesh(X, [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
                       point_data=data)
    _atomic_meshio(path, mesh)


def write_mesh_vtu(path, vertices, faces, cell_data: Mapping[str, Any] | None = None) -> None:
    """Wall surface mesh: ``faces`` (F, 3) triangles or (F, 4) quads, ``cell_data`` one value
    (or row) per face, e.g. wall_id, force."""
    import meshio
    V = np.asarray(vertices, float).reshape(-1, 3)
    Fc = np.asarray(faces, np.int64)
    kind = {3: "triangle", 4: "quad"}.get(Fc.shape[1] if Fc.ndim == 2 else 0)
    if kind is None:
        raise ValueError(f"faces must be (F, 3) or (F, 4), got shape {Fc.shape}")
    cd = {k: [np.asarray(v)] for k, v in (cell_data or {}).items()}
    for k, (v,) in cd.items():
        if v.shape[0] != len(Fc):
            raise ValueError(f"cell data {k!r} has {v.shape[0]} rows for {len(Fc)} faces")
    _atomic_meshio(path, meshio.Mesh(V, [(kind, Fc)], cell_data=cd))


def write_pvd(path, entries: Iterable[Sequence]) -> None:
    """ParaView collection (``.pvd``) of ``(time, relative_file)`` or ``(time, relative_file,
    part)`` entries, written atomically.  Files are relative to the .pvd's folder."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for e in entries:
        t, f = float(e[0]), os.fspath(e[1])
        part = int(e[2]) if len(e) > 2 else 0
        ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part=str(part), file=f)
    ET.indent(root)
    atomic_write_text(path, '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
                      + "\n")


def read_pvd(path) -> list[tuple[float, str, int]]:
    """Entries ``(time, file, part)`` of a .pvd (to append snapshots after a resume)."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file"), int(d.get("part", 0)))
            for d in root.iter("DataSet")]


# ------------------------------------------------------------------ resolved configuration


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


#: instruction-set extensions that change numba's generated code (and so the round-off of a
#: run): the same seed gives other bits on a CPU with another set (docs/engine.md)
_CPU_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512vl")


def host_cpu(cpuinfo: str = "/proc/cpuinfo") -> dict:
    """The host CPU, as recorded with a run: ``{"model", "flags", "logical_cores"}``.

    ``model`` is the first ``model name`` of ``cpuinfo`` (or ``platform.processor()`` where
    the file is absent, e.g. not Linux); ``flags`` are those of ``_CPU_FLAGS`` the CPU has,
    in that order (None where unknown).  Two runs of one seed are bit-identical only on CPUs
    with the same flags (and the same thread count)."""
    model, flags = None, None
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as f:
            text = f.read()
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, val = line.partition(":")
        key = key.strip()
        if key == "model name" and model is None:
            model = val.strip()
        elif key == "flags" and flags is None:
            have = set(val.split())
            flags = [f for f in _CPU_FLAGS if f in have]
        if model is not None and flags is not None:
            break
    return {"model": model or platform.processor() or None, "flags": flags,
            "logical_cores": os.cpu_count()}


def resolved_config(obj: Any, **extra) -> dict:
    """JSON-able record of a run's configuration: ``{"config": to_jsonable(obj), "versions":
    {dembc, numpy, numba, scipy, meshio, python}, "platform", "cpu" (:func:`host_cpu`),
    "date" (UTC, ISO 8601), **extra}``.  Non-finite floats become None."""
    versions = {d: _version(d) for d in ("dembc", "numpy", "numba", "scipy", "meshio")}
    versions["python"] = platform.python_version()
    rec = {"config": to_jsonable(obj), "versions": versions, "platform": platform.platform(),
           "cpu": host_cpu(),
           "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    rec.update(to_jsonable(extra))
    return rec


# ------------------------------------------------------------------ engine checkpoint
#: version of the checkpoint layout (state_dict keys); a file with a newer one is refused
STATE_SCHEMA = 1
#: runtime arrays of the checkpoint, by System attribute (dem.state namedtuples)
_STATE_GROUPS = ("B", "M", "P", "WS", "WR")
#: fields rebuilt from the thread count on load, never stored
_DERIVED = ("chunk_rows", "chunk_r")


def system_config(s) -> dict:
    """Resolved configuration of a System (JSON-able): settings, materials, walls, sizes."""
    s.finalize()
    return {"period": s.period.tolist(), "gravity": s.gravity.tolist(),
            "damping": s.damping, "dt": s.S.dt, "dt_critical": s.critical_time_step(),
            "skin": s.S.skin, "mass_scale": s.mass_scale, "threads": s.threads,
            "sphere_orientation": s.sphere_orientation,
            "contact": asdict(s.contact),
            "materials": [m.to_dict() for m in s.materials],
            "walls": [{"name": w.name, "kind": type(w.geometry).__name__, "material": w.material,
                       "velocity": w.velocity.tolist(), "radius_factor": w.radius_factor,
                       "origin": w.origin.tolist(), "servo_dir": np.asarray(w.servo_dir).tolist(),
                       "servo_target": w.servo_target, "servo_gain": w.servo_gain,
                       "servo_vmax": w.servo_vmax} for w in s.walls],
            "n_bodies": s.n_bodies, "n_members": s.n_members}


def state_dict(s, light: bool = False) -> dict:
    """All arrays and settings needed to continue a System's run exactly (numpy only):
    ``schema``, ``time``, ``step``, ``<group>.<field>`` copies of the runtime arrays and,
    unless ``light``, ``config`` (JSON of :func:`system_config`) and the wall geometries
    (``wall<i>.point``/``.normal`` or ``.vertices``/``.faces``)."""
    s.finalize()
    d = {"schema": STATE_SCHEMA, "time": s.time, "step": s.step}
    for group in _STATE_GROUPS:
        nt = getattr(s, group)
        for name in nt._fields:
            if name in _DERIVED:
                continue
            d[f"{group}.{name}"] = getattr(nt, name).copy()
    if not light:
        d["config"] = json.dumps(s.config())
        for wi, w in enumerate(s.walls):
            g = w.geometry
            if isinstance(g, Plane):
                d[f"wall{wi}.point"], d[f"wall{wi}.normal"] = g.point, g.normal
            else:
                d[f"wall{wi}.vertices"], d[f"wall{wi}.faces"] = g.vertices, g.faces
    return d


def write_state(d: Mapping[str, Any], path) -> None:
    """Write a full state dict (with ``config``) as ``.npz`` atomically (no pickle)."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **{k: np.asarray(v) for k, v in d.items()})


def read_state(path) -> dict:
    """The arrays of a checkpoint written by :func:`write_state`; refuses newer schemas."""
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    if int(d["schema"]) > STATE_SCHEMA:
        raise ValueError(f"{path}: state schema {int(d['schema'])} is newer than this "
                         f"version supports ({STATE_SCHEMA})")
    return d


def save_system(s, path, extra: Mapping[str, Any] | None = None) -> None:
    """Save the complete state of a System (atomic write, numpy .npz, no pickle).

    ``extra``: arrays of the caller (e.g. a scenario's per-grain bookkeeping) stored in
    the same file, so that they are never out of step with the engine state; read them
    back with :func:`load_extra`."""
    d = state_dict(s)
    d.update({f"extra.{k}": np.asarray(v) for k, v in (extra or {}).items()})
    write_state(d, path)


def load_extra(path) -> dict:
    """The ``extra`` arrays saved with :func:`save_system` (empty for files without any)."""
    with np.load(path, allow_pickle=False) as z:
        return {k[len("extra."):]: z[k] for k in z.files if k.startswith("extra.")}
