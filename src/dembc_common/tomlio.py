"""TOML written with ``tomli-w`` (strings escaped, floats at full precision) and read back
with ``tomllib`` before the file lands: what dembc writes, dembc can read."""
from __future__ import annotations

import tomllib
from typing import Any, Mapping

from .files import atomic_write_text

__all__ = ["dumps_toml", "write_toml"]


def dumps_toml(data: Mapping[str, Any], comment: str = "") -> str:
    """``data`` as TOML text, after ``# `` lines of ``comment``; refuses (ValueError) text
    that does not read back equal to ``data``."""
    import tomli_w

    head = "".join(f"# {ln}\n" if ln else "#\n" for ln in comment.splitlines())
    text = head + tomli_w.dumps(dict(data))
    if tomllib.loads(text) != _plain(data):
        raise ValueError("TOML does not read back identically")
    return text


def _plain(obj):
    """Tuples as lists, mappings as dicts: the values ``tomllib`` gives back."""
    if isinstance(obj, Mapping):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def write_toml(path, data: Mapping[str, Any], comment: str = "") -> None:
    """Write ``data`` as TOML atomically (see :func:`dumps_toml`)."""
    atomic_write_text(path, dumps_toml(data, comment))
