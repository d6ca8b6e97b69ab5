"""Atomic file writes and JSON conversion: the one implementation every package uses.

Every writer goes through a temp file in the destination folder and ``os.replace``: a
reader (or a rerun after a crash) sees the old file or the new one, never a partial one,
and a failed write leaves no temp file behind.
"""
from __future__ import annotations

import contextlib
import dataclasses
import enum
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator, Mapping

__all__ = ["atomic_output", "atomic_write_text", "atomic_write_bytes", "atomic_write_json",
           "to_jsonable", "read_json", "sha256"]


def _fsync(path: str) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_output(path, suffix: str | None = None) -> Iterator[str]:
    """Yield the name of a temp file beside ``path`` for any writer that wants a file name
    (meshio, matplotlib, numpy); when the block ends without an exception the temp file is
    synced and moved onto ``path``, otherwise it is removed.  ``suffix`` defaults to
    ``path``'s own (writers that pick the format from the name keep working)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=p.suffix if suffix is None else suffix,
                               dir=p.parent)
    os.close(fd)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    with atomic_output(path, suffix=".tmp") as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)


def atomic_write_bytes(path, data: bytes) -> None:
    """Binary version of :func:`atomic_write_text`."""
    with atomic_output(path, suffix=".tmp") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def _float(x: float, nonfinite: str):
    if math.isfinite(x):
        return x
    if nonfinite == "null":
        return None
    return "NaN" if math.isnan(x) else ("Infinity" if x > 0 else "-Infinity")


def to_jsonable(obj: Any, nonfinite: str = "null") -> Any:
    """Plain-JSON copy of ``obj``: dataclasses -> dicts, numpy scalars/arrays -> numbers/lists,
    tuples/sets -> lists, paths/enums -> strings, mapping keys -> strings; non-finite floats
    -> None (``nonfinite="null"``) or "NaN"/"Infinity"/"-Infinity" (``"string"``).
    Anything else raises TypeError."""
    if nonfinite not in ("null", "string"):
        raise ValueError(f"nonfinite must be 'null' or 'string', got {nonfinite!r}")
    f = lambda o: to_jsonable(o, nonfinite)  # noqa: E731
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    import numpy as np                     # imported here: the module stays light

    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return _float(float(obj), nonfinite)
    if isinstance(obj, np.ndarray):
        return f(obj.tolist())
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _float(obj, nonfinite)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {fl.name: f(getattr(obj, fl.name)) for fl in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): f(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [f(v) for v in (sorted(obj) if isinstance(obj, (set, frozenset)) else obj)]
    if isinstance(obj, enum.Enum):
        return f(obj.value)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON: {obj!r:.80}")


def atomic_write_json(path, obj: Any, nonfinite: str = "null", indent: int = 2) -> None:
    """Serialize ``obj`` (see :func:`to_jsonable`) and write it atomically.  Serialization
    happens before any file is touched, so a failure leaves the old file intact."""
    text = json.dumps(to_jsonable(obj, nonfinite), indent=indent, allow_nan=False) + "\n"
    atomic_write_text(path, text)


def read_json(path, error: type[Exception] | None = None) -> Any:
    """Load a JSON file (strict; ``null`` stays None).  With ``error``, text that is not JSON
    raises ``error("<path>: not valid JSON (<why>)")`` (one line) instead of a decode error."""
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    if error is None:
        return json.loads(text)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None


def sha256(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()
