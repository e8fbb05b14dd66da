"""The file names of a results folder's records and traces: a case id's or strategy label's
(:func:`safe_name`, and :func:`legacy_safe_name` for folders of formats 1 to 3) and a sweep
point's (:func:`point_name`), each injective and safe on every file system."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping

from ..schema import swept_text

#: The characters a file name keeps as they are: lower-case ASCII letters, digits, ``_`` and
#: ``-``; every other character is written as the ``%xx`` escapes of its UTF-8 bytes.
SAFE_CHARACTERS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789_-")
#: Longest file name :func:`safe_name` gives (in ASCII characters, so bytes too); a longer one
#: is cut and its label's SHA-256 appended (file systems allow 255 bytes, a temporary file's
#: name adds 15 and the extension 8).
MAX_NAME = 120


def safe_name(label: str) -> str:
    """The file name of a case id or strategy label: injective, also on case-insensitive and
    Unicode-normalising file systems, and never a name of the folder's own (``..``,
    ``manifest``, a hidden file).

    Characters of :data:`SAFE_CHARACTERS` stay; every other one (upper case, ``.``, ``%``,
    ``/``, non-ASCII) becomes the ``%xx`` escapes of its UTF-8 bytes in lower-case hex, so the
    name is lower-case ASCII (case folding and normalisation leave it as it is) and decodes to
    the label. Past :data:`MAX_NAME` characters the name is its first characters, ``~`` and
    32 hex digits of the label's SHA-256 (``~`` is in no unhashed name)."""
    name = "".join(c if c in SAFE_CHARACTERS else _escape(c) for c in label)
    if name and len(name) <= MAX_NAME:
        return name
    digest = hashlib.sha256(label.encode("utf-8", "surrogatepass")).hexdigest()[:32]
    head = name[: MAX_NAME - len(digest) - 1]
    head = head[: head.rfind("%")] if "%" in head[-2:] else head  # no escape cut in two
    return f"{head}~{digest}"


def _escape(char: str) -> str:
    return "".join(f"%{b:02x}" for b in char.encode("utf-8", "surrogatepass"))


def legacy_safe_name(label: str) -> str:
    """The file name of a label in results formats 1 to 3 (``%{ord:02x}`` escapes, which
    collide above U+00FF, upper case and ``.`` kept, a leading ``.`` escaped by the last of
    them): how folders of those formats are read."""
    name = re.sub(r"[^A-Za-z0-9_.-]", lambda m: f"%{ord(m.group()):02x}", label)
    return f"%2e{name[1:]}" if name.startswith(".") else name


#: Longest readable point name; longer ones are hashed (file systems allow 255 bytes).
MAX_POINT_NAME = 200


def point_name(point: Mapping[str, object]) -> str:
    """A file-name-safe, injective name of a sweep point's values ``{key: value}``, keys
    sorted: ``limits.velocity_scale=0.5,simulation.dt=0.001``. In keys and values, characters
    other than lower-case letters, digits and ``_.+-`` are escaped as ``%xx`` (upper case too,
    so that names differ on case-insensitive file systems); hashed when longer than
    :data:`MAX_POINT_NAME`."""
    text = ",".join(f"{k}={swept_text(point[k])}" for k in sorted(point))

    def escape(part: str) -> str:
        return re.sub(r"[^a-z0-9_.+-]", lambda m: "".join(f"%{b:02x}" for b in m.group().encode()),
                      part)  # fmt: skip

    name = ",".join(f"{escape(k)}={escape(swept_text(point[k]))}" for k in sorted(point))
    if len(name) > MAX_POINT_NAME:
        return "point-" + hashlib.sha256(text.encode()).hexdigest()[:32]
    return name
