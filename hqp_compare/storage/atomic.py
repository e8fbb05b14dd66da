"""Atomic file writes: a file is written under a temporary name in its own folder, flushed to
disk and renamed over the target, so a reader never sees a half-written file and an interrupted
write leaves the old file (or none) in place.

The rename replaces a link at the target's name, never the file it points to; below a results
folder whose lock is held, a folder on the way that is a link is refused
(:func:`~hqp_compare.storage.guard.check_contained`). A write that fails (a full disk, a quota,
a read-only file system) is one :class:`~hqp_compare.errors.ResultsError` line naming the file
and the remedy, the old file left in place.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from collections.abc import Callable, Iterator
from pathlib import Path

from ..errors import ResultsError
from .guard import check_contained


def _file_mode() -> int:
    """The mode a new file gets here (``0o666`` less the umask), as ``open`` would give it."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


#: Mode of the files written (a temporary file is private, ``0o600``, until given this).
FILE_MODE = _file_mode()


def temporary_name(path: Path) -> Path:
    """A name ``.NAME.<16 random hex digits>.tmp`` beside ``path`` for a temporary file."""
    return path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"


def create_private(tmp: Path) -> None:
    """Create the empty file ``tmp``, readable by its owner only (``0o600``); FileExistsError
    when a file of that name is there already."""
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))


@contextlib.contextmanager
def private_temporary(path: Path) -> Iterator[Path]:
    """Create a private temporary file beside ``path`` (:func:`temporary_name`,
    :func:`create_private`), yield its path and remove it on leaving, whatever ends the block
    (a rename away leaves nothing to remove). The name is drawn before the file is created, so
    that an interrupt landing right after the creation still finds it to remove
    (``tempfile.mkstemp`` returns the name only after creating the file: an interrupt between
    the two left it behind); a file of that name already there (a 64-bit draw) is not ours and
    is left."""
    tmp = temporary_name(path)
    ours = True
    try:
        try:
            create_private(tmp)
        except FileExistsError:
            ours = False
            raise
        yield tmp
    finally:
        if ours:
            tmp.unlink(missing_ok=True)


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` then rename ``tmp`` over ``path`` (same folder, so atomic); the
    file gets the usual mode of a new file (:data:`FILE_MODE`). ResultsError when a folder on
    the way is a link inside a held results folder, when ``path`` is a folder, or when the
    file system refuses the write (:func:`write_failed`)."""
    path = Path(path)
    check_contained(path)
    try:
        if stat.S_ISDIR(os.lstat(path).st_mode):
            raise ResultsError(f"{path} is a folder where a file is to be written: remove it "
                               "(or give another path) and run again")  # fmt: skip
    except FileNotFoundError:
        pass
    except NotADirectoryError:
        raise ResultsError(f"{path}: a file is in the way of its folder: remove it and run "
                           "again") from None  # fmt: skip
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with private_temporary(path) as tmp:
            os.chmod(tmp, FILE_MODE)
            write(tmp)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
    except OSError as exc:
        raise write_failed(path, exc) from None


#: The remedy of each failure of a write, by errno.
_REMEDIES = {
    errno.ENOSPC: "the disk is full: free space on it (or give another folder), then run the "
                  "same command again (what was saved is kept)",
    errno.EDQUOT: "the disk quota is used up: free space (or give another folder), then run the "
                  "same command again (what was saved is kept)",
    errno.EROFS: "a read-only file system: give a writable folder",
    errno.EACCES: "no permission: give a folder you can write",
    errno.EPERM: "no permission: give a folder you can write",
    errno.ENAMETOOLONG: "a file name too long for the file system: use shorter names",
    errno.EEXIST: "a file is in the way of a folder: remove it and run again",
    errno.ENOTDIR: "a file is in the way of a folder: remove it and run again",
    errno.EISDIR: "a folder is in the way: remove it and run again",
}  # fmt: skip


def write_failed(path: Path, exc: OSError) -> ResultsError:
    """The one-line error of a failed write of ``path``: the file, the cause, the remedy."""
    cause = exc.strerror or str(exc) or type(exc).__name__
    remedy = _REMEDIES.get(exc.errno or 0, "check the folder, then run the same command again")
    return ResultsError(f"{path} cannot be written ({cause}): {remedy}")


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write(path, lambda tmp: tmp.write_text(text))
