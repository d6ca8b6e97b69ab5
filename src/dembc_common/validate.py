"""The one number validator and the typed schema of configuration dataclasses.

:func:`check_number` is what every reader (stats.json, laws.json, triax stats, CLI options)
uses to accept a number: type (a real number, not a bool or a string), finiteness and range,
with a one-line message naming the value, why it is refused and what would be valid.

A configuration dataclass declares its fields with :func:`param` (type from the annotation,
range and unit in the field's metadata); :func:`validate_fields` checks a mapping of user
values against that schema (unknown keys, types, ranges, tuple lengths) before the dataclass
is built, and :func:`validate_instance` checks a built one (``__post_init__``), so a bad value
is refused before any folder is created.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

__all__ = ["ConfigError", "Range", "param", "check_number", "check_int", "check_field", "check_schema", "validate_fields",
           "validate_instance", "schema_of"]


class ConfigError(ValueError):
    """Invalid user input (one line: which value, why, what would be valid)."""


def _default_fail(name: str, why: str) -> Exception:
    return ConfigError(f"{name}: {why}")


@dataclass(frozen=True)
class Range:
    """Bounds of a number: ``lo < v`` (``lo_open``) or ``lo <= v``, likewise ``hi``; ``unit``
    is the hint shown in messages ("m", "Pa", "a fraction, not a percentage")."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def describe(self) -> str:
        parts = []
        if self.lo > -math.inf:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi < math.inf:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        rng = " and ".join(parts)
        return ", ".join(p for p in (self.unit, rng) if p)

    def contains(self, v: float) -> bool:
        return not (v < self.lo or v > self.hi or (self.lo_open and v == self.lo)
                    or (self.hi_open and v == self.hi))


def check_number(value: Any, name: str, rng: Range = Range(), *, nullable: bool = False,
                 fail: Callable[[str, str], Exception] = _default_fail) -> float | None:
    """``value`` as a finite float inside ``rng``, else ``fail(name, why)`` is raised.
    ``nullable``: None is accepted and returned."""
    if value is None and nullable:
        return None
    hint = rng.describe()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        import numpy as np                     # numpy scalars are numbers too

        if not isinstance(value, (np.integer, np.floating)):
            raise fail(name, f"must be a number{f' ({hint})' if hint else ''}, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise fail(name, f"must be finite{f' ({hint})' if hint else ''}, got {v}")
    if not rng.contains(v):
        raise fail(name, f"{v:g} is out of range ({hint})")
    return v


def check_field(section: Mapping, key: str, where: str, rng: Range = Range(), *,
                nullable: bool = False, integer: bool = False,
                fail: Callable[[str, str], Exception] = _default_fail):
    """``section[key]`` checked as :func:`check_number` (or :func:`check_int`), named
    ``"<where>.<key>"`` in messages; a missing key is refused as "missing"."""
    name = f"{where}.{key}"
    if key not in section:
        raise fail(name, "missing")
    if integer:
        return check_int(section[key], name, rng, fail=fail)
    return check_number(section[key], name, rng, nullable=nullable, fail=fail)


def check_int(value: Any, name: str, rng: Range = Range(), *,
              fail: Callable[[str, str], Exception] = _default_fail) -> int:
    """``value`` as an int inside ``rng`` (a bool or a float such as 1.5 or 2.0 is refused)."""
    hint = rng.describe()
    if isinstance(value, bool) or not isinstance(value, int):
        import numpy as np

        if not isinstance(value, np.integer):
            raise fail(name, f"must be an integer{f' ({hint})' if hint else ''}, "
                             f"got {value!r}")
    if not rng.contains(value):
        raise fail(name, f"{value} is out of range ({hint})")
    return int(value)


# ------------------------------------------------------------------ dataclass schema
@dataclass(frozen=True)
class Spec:
    """Schema of one field: its range (numbers and tuple elements), choices (strings),
    tuple length (None: any) and whether an empty tuple is allowed."""

    range: Range = Range()
    choices: tuple = ()
    length: int | None = None
    min_length: int = 0


def param(default, *, gt=None, ge=None, lt=None, le=None, unit: str = "", choices=(),
          length: int | None = None, min_length: int = 0):
    """A dataclass field with its schema: ``d50: float = param(5e-4, gt=0, le=0.1, unit="m")``."""
    lo, lo_open = (gt, True) if gt is not None else (ge, False) if ge is not None else (-math.inf, False)
    hi, hi_open = (lt, True) if lt is not None else (le, False) if le is not None else (math.inf, False)
    spec = Spec(Range(lo, hi, lo_open, hi_open, unit), tuple(choices), length, min_length)
    return dataclasses.field(default=default, metadata={"schema": spec})


def schema_of(cls) -> dict:
    """``{name: (type name, Spec)}`` of a dataclass (type from the annotation)."""
    out = {}
    for f in dataclasses.fields(cls):
        t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        out[f.name] = (t.split("[")[0].strip() if "|" not in t else t.strip(),
                       f.metadata.get("schema", Spec()))
    return out


def _check_value(name: str, t: str, spec: Spec, v: Any, fail) -> Any:
    if t.endswith("| None"):                       # optional: None means "derived"
        return None if v is None else _check_value(name, t[:-6].strip(), spec, v, fail)
    if t == "float":
        return check_number(v, name, spec.range, fail=fail)
    if t == "int":
        return check_int(v, name, spec.range, fail=fail)
    if t == "bool":
        if not isinstance(v, bool):
            raise fail(name, f"must be true or false, got {v!r}")
        return v
    if t == "str":
        if not isinstance(v, str):
            raise fail(name, f"must be a string{', one of ' + ', '.join(spec.choices) if spec.choices else ''}"
                             f", got {v!r}")
        if spec.choices and v not in spec.choices:
            raise fail(name, f"{v!r} is not one of {', '.join(spec.choices)}")
        return v
    if t == "tuple":
        if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)):
            raise fail(name, f"must be a list of numbers{_len_hint(spec)}, got {v!r}")
        if spec.length is not None and len(v) != spec.length:
            raise fail(name, f"must hold {spec.length} numbers, got {len(v)} ({list(v)!r})")
        if len(v) < spec.min_length:
            raise fail(name, f"must hold at least {spec.min_length} number(s), got {list(v)!r}")
        return tuple(check_number(a, f"{name}[{i}]", spec.range, fail=fail)
                     for i, a in enumerate(v))
    return v


def _len_hint(spec: Spec) -> str:
    return f" of length {spec.length}" if spec.length is not None else ""


def validate_fields(cls, data: Mapping, what: str = "parameter",
                    fail: Callable[[str, str], Exception] = _default_fail) -> dict:
    """Check ``data`` against ``cls``'s schema: unknown keys (listing the valid ones), then each
    value's type and range; returns the values converted (tuples for lists, floats for ints)."""
    schema = schema_of(cls)
    if not isinstance(data, Mapping):
        raise fail(what, f"must be a table of KEY = VALUE, got {type(data).__name__}")
    unknown = sorted(k for k in data if k not in schema)
    if unknown:
        raise ConfigError(f"unknown {what}(s): {', '.join(map(str, unknown))} "
                          f"(valid: {', '.join(sorted(schema))})")
    return {k: _check_value(k, *schema[k], v, fail) for k, v in data.items()}


def validate_instance(obj, fail: Callable[[str, str], Exception] = _default_fail) -> None:
    """Check every field of a built dataclass against its schema (from ``__post_init__``)."""
    for name, (t, spec) in schema_of(type(obj)).items():
        _check_value(name, t, spec, getattr(obj, name), fail)


def check_schema(data: Mapping, schema: str, version: int,
                 fail: Callable[[str, str], Exception] = _default_fail) -> int:
    """The ``schema`` / ``schema_version`` header of a file dembc wrote: the schema name must
    match and the version be an integer from 1 to ``version`` (a newer file asks for a newer
    dembc).  Returns the version."""
    if data.get("schema") != schema:
        raise fail("schema", f"must be {schema!r}, got {data.get('schema')!r}"
                   + (" (missing)" if "schema" not in data else ""))
    ver = data.get("schema_version")
    if isinstance(ver, bool) or not isinstance(ver, int) or ver < 1:
        raise fail("schema_version", f"must be an integer >= 1, got {ver!r}")
    if ver > version:
        raise fail("schema_version",
                   f"{ver} is newer than this dembc reads ({version}); upgrade dembc")
    return ver
