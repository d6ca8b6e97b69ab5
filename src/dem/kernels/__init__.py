"""Numba kernels of the DEM.  Only this sub-package uses numba.

Every kernel is a top-level ``@njit(**JIT)`` (or ``**JIT_PAR``) function on
C-contiguous float64/int64 arrays, scalars and namedtuples of them: no classes,
dicts or closures.

Numba's on-disk cache does not notice when a kernel in *another* file changes (a
cached caller keeps the old callee).  The cache directory is therefore keyed by a
hash of all kernel sources and of the flags' module (``dembc_common.jit``), so any
edit (or upgrade) recompiles everything once.

``JIT``/``JIT_PAR`` are re-exported from :mod:`dembc_common.jit` (the kernels import
``from . import JIT, JIT_PAR``).
"""
import hashlib
import os
from pathlib import Path

import numba

from dembc_common import jit as _jit
from dembc_common.jit import JIT, JIT_PAR

__all__ = ["JIT", "JIT_PAR"]


def _cache_dir() -> str:
    here = Path(__file__).parent
    h = hashlib.sha1()
    for p in sorted(here.glob("*.py")) + [Path(_jit.__file__)]:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    tag = f"dembc-{h.hexdigest()[:12]}"
    base = os.environ.get("NUMBA_CACHE_DIR")
    if base:
        return str(Path(base) / tag)
    target = here / "__pycache__" / tag
    try:
        target.mkdir(parents=True, exist_ok=True)
        for old in target.parent.glob("dembc-*"):  # caches of earlier kernel versions
            if old != target:
                import shutil

                shutil.rmtree(old, ignore_errors=True)
        probe = target / ".write-test"
        probe.write_text("")
        probe.unlink()
        return str(target)
    except OSError:  # read-only install: fall back to the user's cache
        return str(Path(os.path.expanduser("~/.cache/dembc")) / tag)


numba.config.CACHE_DIR = _cache_dir()

# Threading layer: OpenMP first.  Numba prefers TBB whenever libtbb is loadable (e.g. once
# Debian's yade package pulls in libtbb12), and TBB's per-launch cost made a 120-sphere
# 2-thread run 78x slower here (3.9 s against 0.05 s for 5000 steps).  NUMBA_THREADING_LAYER
# or NUMBA_THREADING_LAYER_PRIORITY set by the user still win.
if "NUMBA_THREADING_LAYER" not in os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
