"""Writing files the way a user expects: atomically, and with the user's own umask.

Every file fxval writes goes through :func:`atomic_write_bytes`, or :func:`atomic_target` for a library
that writes a file by name (:mod:`fxval.imageio`, :mod:`fxval.baselines`): a temporary file beside the target, created with ``O_EXCL`` and mode ``0o666`` so the
umask applies exactly as for a plain ``open``, then moved onto the target with ``os.replace``. Folders
that fxval makes with :func:`tempfile.mkdtemp` (mode 0700) are given the umask's mode with
:func:`apply_umask_to_dir`.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import threading
from collections.abc import Iterator
from pathlib import Path

from fxval.processes import keep_on_forced_exit, remove_on_forced_exit

_umask_lock = threading.Lock()


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back, under a lock)."""
    with _umask_lock:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def apply_umask_to_dir(path: Path) -> None:
    """Give a folder made by ``mkdtemp`` (0700) the mode a plain ``mkdir`` would have given it."""
    os.chmod(path, 0o777 & ~current_umask())


@contextlib.contextmanager
def atomic_target(path: Path, *, fsync: bool = False) -> Iterator[Path]:
    """A new empty temporary file beside ``path``, for the caller to write (by name: OpenEXR, PIL, ...);
    moved onto ``path`` with ``os.replace`` when the block ends (after an ``fsync`` of it with ``fsync``).

    The file is created with ``O_EXCL`` and mode ``0o666``, so the umask applies exactly as for a plain
    ``open``. On any error or interrupt it is removed and ``path`` is left as it was.
    """
    path = Path(path)
    while True:
        tmp = path.parent / f".{path.name[:200]}.{secrets.token_hex(4)}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    remove_on_forced_exit(tmp)  # a signal that ends the process mid-write leaves no temporary file
    try:
        yield tmp
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        keep_on_forced_exit(tmp)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_target`); the parent folder is created when
    missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_target(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
