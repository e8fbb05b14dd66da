"""A results folder reads and writes only its own files.

- **Writes never pass through a link the folder did not create.** While this process holds a
  folder's lock (:class:`~hqp_compare.storage.FolderLock` registers it here), every atomic write
  below that folder (:func:`~hqp_compare.storage.atomic_write`) first checks that each folder
  between the results folder and the file is a real folder, not a symbolic link (``figures/``,
  ``runs/``, ``runs/<case>/`` linked elsewhere would make the write land there): such a link is
  refused with one line naming it. The file itself may be a link: the atomic rename replaces the
  link, never its target. The results folder itself may be a link (the user's choice of where it
  lives); the folder never creates links, so any link inside it is foreign.
- **Reads are bounded and of regular files** (:func:`read_bounded`, :func:`open_regular`): a
  record, a manifest or a table is opened without following a link at its own name, without
  blocking (a FIFO would hang the reader), checked to be a regular file (not a folder, a FIFO or
  a device such as ``/dev/zero``) and read up to a size limit; each failure is a
  :class:`Unreadable` naming what the file is, which the callers turn into their one-line error
  (a broken record is named and recomputed, a broken manifest named with the way out).

The checks are made when the file is written or read, not atomically with it: a colleague who
can swap a folder for a link between the check and the write can also write the files directly.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import threading
from collections import Counter
from pathlib import Path

from ..errors import ResultsError
from ..nesting import nesting_depth

#: The folders whose lock this process holds (absolute paths as given, not resolved), counted.
_held: Counter[str] = Counter()
_held_lock = threading.Lock()


def hold(root: Path) -> None:
    """Register ``root`` as a results folder this process writes (its lock is held)."""
    with _held_lock:
        _held[os.path.abspath(root)] += 1


def release(root: Path) -> None:
    """Undo one :func:`hold` of ``root``."""
    key = os.path.abspath(root)
    with _held_lock:
        _held[key] -= 1
        if _held[key] <= 0:
            del _held[key]


def _root_of(path: Path) -> str | None:
    """The innermost held results folder that ``path`` is under (lexically), or None."""
    target = os.path.abspath(path)
    with _held_lock:
        roots = [r for r in _held if target.startswith(r.rstrip(os.sep) + os.sep)]
    return max(roots, key=len) if roots else None


def check_contained(path: Path) -> None:
    """ResultsError when ``path`` is below a held results folder and a folder between the two
    is a symbolic link or not a folder; a folder that does not exist yet is fine (it is made
    by ``mkdir``, not through a link)."""
    root = _root_of(path)
    if root is None:
        return
    current = Path(root)
    for part in Path(os.path.abspath(path)).relative_to(root).parts[:-1]:
        current = current / part
        try:
            mode = os.lstat(current).st_mode
        except FileNotFoundError:
            return
        except OSError as exc:
            raise ResultsError(f"{current} cannot be read ({exc.strerror or exc})") from None
        if stat.S_ISLNK(mode):
            _refuse_link(current, root)
        if not stat.S_ISDIR(mode):
            raise ResultsError(f"{current} is {file_kind(mode)} where the results folder {root} "
                               "keeps a folder: remove it and run again")  # fmt: skip


#: The folders of a results folder that hold folders of their own (per point, per case).
NESTED = ("runs", "traces", "figures")


def check_no_links(root: Path) -> None:
    """ResultsError naming the first folder below the results folder ``root``'s
    :data:`NESTED` folders (or one of them) that is a symbolic link: checked before a run or
    a report writes anything (the writes check again, :func:`check_contained`)."""
    for name in NESTED:
        top = Path(root) / name
        if top.is_symlink():
            _refuse_link(top, root)
        for here, dirs, _ in os.walk(top, followlinks=False):
            for d in dirs:
                if os.path.islink(os.path.join(here, d)):
                    _refuse_link(Path(here, d), root)


def _refuse_link(link: Path, root: Path | str) -> None:
    raise ResultsError(f"{link} is a symbolic link inside the results folder {root}: "
                       "hqp-compare never writes through a link it did not make; replace it by "
                       "a folder (or remove it) and run again")  # fmt: skip


def ensure_folder(path: Path) -> Path:
    """``mkdir -p path``, with the checks of :func:`check_contained` on ``path`` itself (a
    folder such as ``figures/`` that the folder's files are written into)."""
    check_contained(path / "x")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ResultsError(f"{path} cannot be made ({exc.strerror or exc}): remove what is in "
                           "the way or choose another folder") from None  # fmt: skip
    return path


def file_kind(mode: int) -> str:
    """What a file of ``mode`` is, in words: ``a folder``, ``a FIFO``, ``a device``, ..."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    return "a file" if stat.S_ISREG(mode) else "not a file"


class Unreadable(ValueError):
    """A file that :func:`read_bounded` or :func:`open_regular` will not read; the message says
    why in a few words (``a folder, not a file``, ``larger than 16 MiB``)."""


def _size(limit: int) -> str:
    return f"{limit / 2**20:g} MiB" if limit >= 2**20 else f"{limit:,} bytes"


def open_regular(path: Path, follow: bool = False) -> int:
    """A read-only descriptor of the regular file ``path``, opened without blocking (a FIFO
    does not hang) and, unless ``follow``, without following a link at its name; the caller
    closes it. :class:`Unreadable` for anything else."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise Unreadable("a symbolic link: the results folder never makes links") from None
        raise Unreadable(exc.strerror or str(exc)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise Unreadable(f"{file_kind(mode)}, not a file")
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_bounded(path: Path, limit: int, follow: bool = False) -> bytes:
    """The bytes of the regular file ``path`` (:func:`open_regular`), at most ``limit`` of
    them: :class:`Unreadable` when it is larger."""
    fd = open_regular(path, follow)
    try:
        if os.fstat(fd).st_size > limit:
            raise Unreadable(f"larger than {_size(limit)}, the most this reads")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit:  # it grew while read
            raise Unreadable(f"larger than {_size(limit)}, the most this reads")
        return b"".join(chunks)
    except OSError as exc:
        raise Unreadable(exc.strerror or str(exc)) from None
    finally:
        os.close(fd)


#: The deepest nesting of arrays and objects accepted in a JSON file of a results folder (the
#: folder writes at most a few levels; a deeper file is foreign, and would exhaust the stack).
MAX_JSON_DEPTH = 64


def parse_json(data: bytes) -> object:
    """``data`` (UTF-8 JSON) parsed; :class:`Unreadable` (a ValueError) when it is not UTF-8,
    not JSON or nested deeper than :data:`MAX_JSON_DEPTH`."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise Unreadable(f"not UTF-8 (byte {exc.start})") from None
    try:
        value = json.loads(text)
    except RecursionError:
        raise Unreadable(f"nested deeper than {MAX_JSON_DEPTH} levels") from None
    except ValueError as exc:
        raise Unreadable(str(exc).splitlines()[0] if str(exc) else "not JSON") from None
    if nesting_depth(value, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
        raise Unreadable(f"nested deeper than {MAX_JSON_DEPTH} levels")
    return value

