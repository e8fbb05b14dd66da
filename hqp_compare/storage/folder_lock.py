"""One writer per results folder: an exclusive lock on ``DIR/.lock`` naming its holder.

The lock is an advisory ``flock`` on the file, held for the whole run; the operating system
releases it when the holding process ends, however it ends, so a lock left by a killed run is
taken over at once by the next one (the file itself stays, rewritten by each holder).

The lock file is opened without following a link and without blocking: a ``.lock`` that is a
link (to a file elsewhere, which the holder would overwrite), a folder, a FIFO or a device is
refused with one line naming it. While the lock is held, the writes of this process below the
folder do not pass through links (:mod:`.guard`).
"""

from __future__ import annotations

import datetime as dt
import errno
import fcntl
import json
import os
import socket
import stat
from pathlib import Path
from types import TracebackType

from ..errors import ResultsError
from .atomic import write_failed
from .guard import file_kind, hold, release

LOCK_NAME = ".lock"


class FolderLock:
    """``with FolderLock(folder):`` holds the folder's write lock or raises
    :class:`~hqp_compare.errors.ResultsError` naming the process that holds it."""

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK_NAME
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        fd = self._open()
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise ResultsError(
                f"{self.path.parent} is being written by another hqp-compare run ({holder}); "
                "wait for it to finish or use another --out"
            ) from None
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "since": dt.datetime.now().isoformat(timespec="seconds")}  # fmt: skip
        try:
            os.ftruncate(fd, 0)
            os.write(fd, json.dumps(info).encode())
        except OSError as exc:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            raise write_failed(self.path, exc) from None
        self._fd = fd
        hold(self.path.parent)
        return self

    def _open(self) -> int:
        """The lock file's descriptor (made if absent); ResultsError for what is not a regular
        file of the folder's own."""
        flags = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0)
        try:
            fd = os.open(self.path, flags | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise ResultsError(f"{self.path} is a symbolic link, not the folder's lock file "
                                   "(writing it would write the file it points to): remove it "
                                   "and run again") from None  # fmt: skip
            if exc.errno == errno.EISDIR:
                raise ResultsError(f"{self.path} is a folder, not the folder's lock file: "
                                   "remove it and run again") from None  # fmt: skip
            raise write_failed(self.path, exc) from None
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            os.close(fd)
            raise ResultsError(f"{self.path} is {file_kind(mode)}, not the folder's lock file: "
                               "remove it and run again")  # fmt: skip
        return fd

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._fd is not None:
            release(self.path.parent)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def _holder(fd: int) -> str:
    """Who holds the lock, from the file's content (best effort)."""
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        return f"pid {info['pid']} on {info['host']}, since {info['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "holder unknown"
