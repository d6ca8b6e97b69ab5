"""Exclusive file locks (``flock``): the one implementation every package uses.

A lock belongs to the open file, so it is released when the block ends or when the process
that holds it dies (a crashed run never leaves a stale lock behind).  On a system or file
system without ``flock`` the lock is skipped, never faked.
"""
from __future__ import annotations

import contextlib
import os
from typing import IO, Iterator

__all__ = ["LockHeld", "file_lock"]


class LockHeld(OSError):
    """Raised by a non-blocking :func:`file_lock` when another open file holds the lock."""


@contextlib.contextmanager
def file_lock(path, blocking: bool = True) -> Iterator[IO[str]]:
    """Open ``path`` for appending (creating its folder), lock it exclusively and yield the
    file.  ``blocking``: wait until the holder releases it; otherwise raise
    :class:`LockHeld` at once, with nothing written."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "a") as fh:
        try:
            import fcntl
        except ImportError:          # pragma: no cover - not POSIX
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
            except BlockingIOError:
                raise LockHeld(f"{path} is locked by another process") from None
            except OSError:          # pragma: no cover - no flock on this file system
                pass
        yield fh
