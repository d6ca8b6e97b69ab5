"""Helpers shared by ``dem``, ``bridge`` and ``cosserat``, one module per concern.

* :mod:`dembc_common.files`    — atomic writes (text, bytes, JSON, any writer that wants a
  file name), JSON conversion, SHA-256 of a file;
* :mod:`dembc_common.validate` — the one number validator and the typed schema that checks a
  configuration dataclass's fields by type and range before anything is written;
* :mod:`dembc_common.tomlio`   — TOML written with ``tomli-w`` and read back before it lands;
* :mod:`dembc_common.locks`    — exclusive file locks (``flock``), blocking or refusing at once;
* :mod:`dembc_common.jit`      — the Numba flags of every compiled kernel;
* :mod:`dembc_common.lazy`     — public names that import their module on first use.

This package imports only the standard library at import time (numpy and tomli-w inside the
functions that need them) and none of our packages, so every package may import it.
"""
from .files import (atomic_output, atomic_write_bytes, atomic_write_json, atomic_write_text,
                    read_json, sha256, to_jsonable)
from .validate import (ConfigError, Range, check_int, check_number, check_schema, param,
                       validate_fields, validate_instance)

__all__ = ["atomic_output", "atomic_write_bytes", "atomic_write_json", "atomic_write_text",
           "read_json", "sha256", "to_jsonable", "ConfigError", "Range", "check_int",
           "check_number", "check_schema", "param", "validate_fields", "validate_instance"]
