"""Build robots from example-robot-data by name, or from a user URDF, without parsing meshes.

The loader's ``load(name)`` parses every mesh (0.3-2 s a robot); the kinematic model needs
only the URDF (1-15 ms). Here the loader's robot table
(``example_robot_data.robots_loader.ROBOTS[name]``) gives the URDF and SRDF paths, pinocchio
builds the model (with a free-flyer root when the table says so) and reads the SRDF's
reference configurations.

A robot travels to worker processes as its :meth:`~PinocchioRobot.spec`, a small dict::

    {"model": "panda", "locked_joints": [...], "free_flyer": False, "reference": "default"}
    {"urdf": "<robot ...>...</robot>", "sha256": "...", "free_flyer": False,
     "locked_joints": [], "srdf": "<robot ...>" or None, "reference": None, "name": "arm"}

and :func:`robot_from_spec` rebuilds it, once per process and spec (an LRU cache). A URDF
spec carries the text, so a worker needs no shared folder; mesh ``package://`` URIs are never
resolved (no meshes are read), hence no ``package_dirs``.

Importing this module imports pinocchio and example_robot_data.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import hashlib
import json
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import RobotError
from .pinocchio_robot import PinocchioRobot
from .urdf_depth import check_depth

_MODEL_KEYS = {"model", "locked_joints", "free_flyer", "reference"}
_URDF_KEYS = {"urdf", "sha256", "locked_joints", "free_flyer", "srdf", "reference", "name"}


def _robots_table() -> dict:
    from example_robot_data import robots_loader

    return robots_loader.ROBOTS


def known_robots() -> tuple[str, ...]:
    """Names of the example-robot-data robot table, sorted."""
    return tuple(sorted(_robots_table()))


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def sha256(text: str) -> str:
    """Hex SHA-256 of ``text`` (UTF-8)."""
    return hashlib.sha256(text.encode()).hexdigest()


def model_files(name: str) -> tuple[Path, Path | None, bool, str | None]:
    """``(urdf, srdf or None, free_flyer, reference posture name)`` of a table entry."""
    from example_robot_data import robots_loader

    table = _robots_table()
    try:
        loader = table[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(table), n=3)
        hint = f" (did you mean {close}?)" if close else ""
        raise RobotError(
            f"unknown robot {name!r}{hint}; example-robot-data knows {sorted(table)}"
        ) from None
    if loader.__init__ is not robots_loader.RobotLoader.__init__:
        raise RobotError(
            f"robot {name!r}: its loader ({loader.__name__}) edits the model in Python after "
            "parsing, which this catalog does not replay; load its URDF with load_urdf() or "
            "pick another robot"
        )
    if not loader.urdf_filename:
        raise RobotError(f"robot {name!r} is described by an SDF file only; pick a URDF robot")
    relative = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        root = robots_loader.getModelPath(relative)
    except OSError:
        raise RobotError(
            f"robot {name!r}: {relative} is not installed; reinstall example-robot-data"
        ) from None
    urdf = Path(root, relative)
    srdf = None
    if loader.srdf_filename:
        srdf = Path(root, loader.path, loader.srdf_subpath, loader.srdf_filename)
        if not srdf.is_file():
            srdf = None
    return urdf, srdf, bool(loader.free_flyer), loader.ref_posture


def _references(model: pin.Model, srdf_text: str | None) -> dict[str, np.ndarray]:
    """The SRDF's ``<group_state>`` configurations of ``model`` (empty without an SRDF)."""
    if not srdf_text:
        return {}
    try:
        pin.loadReferenceConfigurationsFromXML(model, srdf_text, False)
    except (RuntimeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise RobotError(f"pinocchio cannot parse the SRDF: {first}") from None
    return {e.key(): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """The process's file descriptor 2 to the null device in this block: the URDF parser
    (urdfdom, C++) prints its own error lines there, before the one-line error that follows
    names the problem."""
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2: nothing to quiet
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            sys.stderr.flush()
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def _parse(urdf_text: str, free_flyer: bool, label: str) -> pin.Model:
    check_depth(urdf_text, label)  # before pinocchio's parser, which crashes on a deep chain
    try:
        with _quiet_stderr():
            if free_flyer:
                return pin.buildModelFromXML(urdf_text, pin.JointModelFreeFlyer())
            return pin.buildModelFromXML(urdf_text)
    except (RuntimeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise RobotError(f"robot {label}: pinocchio cannot parse the URDF: {first}") from None


def _reduce(
    model: pin.Model,
    references: dict[str, np.ndarray],
    q_lock: np.ndarray,
    locked: Sequence[str],
    label: str,
) -> tuple[pin.Model, dict[str, np.ndarray]]:
    """The model with the ``locked`` joints fixed at ``q_lock``, and the reference
    configurations restricted to the remaining joints."""
    names = list(model.names)[1:]
    ids = set()
    for joint in locked:
        if joint not in names:
            close = difflib.get_close_matches(joint, names, n=5, cutoff=0.5)
            raise RobotError(f"robot {label}: cannot lock unknown joint {joint!r}; close "
                             f"matches: {close or 'none'}")  # fmt: skip
        jid = names.index(joint) + 1
        if model.joints[jid].shortname() == "JointModelFreeFlyer":
            raise RobotError(f"robot {label}: cannot lock the free-flyer {joint!r}: build it "
                             "with free_flyer=False instead")  # fmt: skip
        ids.add(jid)
    keep = [
        i
        for j in range(1, model.njoints)
        if j not in ids
        for i in range(model.joints[j].idx_q, model.joints[j].idx_q + model.joints[j].nq)
    ]
    reduced = pin.buildReducedModel(model, sorted(ids), q_lock)
    return reduced, {key: value[keep] for key, value in references.items()}


def _build(
    urdf_text: str,
    *,
    free_flyer: bool,
    locked_joints: Sequence[str],
    srdf_text: str | None,
    reference: str | None,
    preferred: str | None,
    name: str | None,
    spec: dict[str, object],
    manifest: dict[str, object],
) -> PinocchioRobot:
    """Parse, read the SRDF, reduce, and wrap. ``reference`` must exist when given;
    ``preferred`` (the table's ``ref_posture``) is used only when the SRDF defines it. The
    resolved reference and name are written into ``spec``."""
    label = repr(name) if name else "from URDF"
    if isinstance(locked_joints, str):
        raise RobotError(f"robot {label}: locked_joints must be a list of joint names, got "
                         f"{locked_joints!r}")  # fmt: skip
    model = _parse(urdf_text, free_flyer, label)
    name = name or model.name or "robot"
    references = _references(model, srdf_text)
    if reference is not None and reference not in references:
        raise RobotError(
            f"robot {name!r}: no reference configuration {reference!r}; known: "
            f"{sorted(references) or 'none (no SRDF)'}"
        )
    if reference is None and preferred in references:
        reference = preferred
    if locked_joints:
        q_lock = references[reference] if reference is not None else pin.neutral(model)
        model, references = _reduce(model, references, q_lock, locked_joints, repr(name))
    spec["reference"] = reference
    if "urdf" in spec:
        spec["name"] = name
    return PinocchioRobot(model, name=name, spec=spec, references=references,
                          default_reference=reference, manifest=manifest,
                          rebuild=robot_from_spec)  # fmt: skip


def _manifest(urdf_text: str, source: str, extra: Mapping[str, object]) -> dict[str, object]:
    return {
        "source": source,
        **extra,
        "urdf_sha256": sha256(urdf_text),
        "example_robot_data": _version("example-robot-data"),
        "example_robot_data_loaders": _version("example-robot-data-loaders"),
    }


def load_robot(
    name: str,
    *,
    locked_joints: Sequence[str] = (),
    free_flyer: bool | None = None,
    reference: str | None = None,
) -> PinocchioRobot:
    """The example-robot-data robot ``name`` (see :func:`known_robots`), meshes not parsed.

    Parameters
    ----------
    locked_joints
        Joints fixed at the default reference configuration (a reduced model, e.g. panda's
        ``panda_finger_joint1``, ``panda_finger_joint2`` for a 7-DoF arm).
    free_flyer
        Add a free-flyer root joint; ``None``: as the robot table says (humanoids, quadrupeds).
    reference
        The SRDF reference configuration returned by ``reference()``; ``None``: the table's
        ``ref_posture`` when the SRDF defines it, else the neutral configuration.
    """
    urdf, srdf, table_ff, ref_posture = model_files(name)
    ff = table_ff if free_flyer is None else bool(free_flyer)
    urdf_text = read_model_file(urdf, "URDF")
    spec = {"model": name, "locked_joints": list(locked_joints), "free_flyer": ff}
    manifest = _manifest(
        urdf_text,
        "example-robot-data",
        {"urdf_path": str(urdf), "srdf_path": str(srdf) if srdf else None},
    )
    return _build(urdf_text, free_flyer=ff, locked_joints=locked_joints,
                  srdf_text=read_model_file(srdf, "SRDF") if srdf else None, reference=reference,
                  preferred=ref_posture, name=name, spec=spec, manifest=manifest)  # fmt: skip


def load_urdf(
    urdf: str | os.PathLike,
    *,
    free_flyer: bool = False,
    locked_joints: Sequence[str] = (),
    srdf: str | os.PathLike | None = None,
    reference: str | None = None,
    name: str | None = None,
) -> PinocchioRobot:
    """A robot from a URDF file path or URDF text (``<robot ...>``), meshes not parsed.

    ``srdf`` (path or text) supplies reference configurations; ``name`` defaults to the
    URDF's robot name. The robot's spec carries the URDF text and its SHA-256, so a worker
    rebuilds it without access to the file.
    """
    urdf_text, path = _text(urdf, "URDF")
    srdf_text = _text(srdf, "SRDF")[0] if srdf is not None else None
    spec = {"urdf": urdf_text, "sha256": sha256(urdf_text), "free_flyer": bool(free_flyer),
            "locked_joints": list(locked_joints), "srdf": srdf_text}  # fmt: skip
    manifest = _manifest(urdf_text, "urdf", {"urdf_path": path})
    return _build(urdf_text, free_flyer=bool(free_flyer), locked_joints=locked_joints,
                  srdf_text=srdf_text, reference=reference, preferred=None, name=name,
                  spec=spec, manifest=manifest)  # fmt: skip


def _text(source: str | os.PathLike, what: str) -> tuple[str, str | None]:
    """``(text, path or None)``: ``source`` is XML text when it starts with ``<``."""
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return source, None
    path = Path(source)
    if not path.is_file():
        raise RobotError(f"{what} file {str(path)!r} does not exist: give a path or the XML text")
    return read_model_file(path, what), str(path)


#: The largest URDF or SRDF file read (the XML of a robot; meshes are separate files): a
#: humanoid's URDF is a few hundred kilobytes.
MAX_MODEL_BYTES = 64 * 2**20


def read_model_file(path: Path, what: str) -> str:
    """The text of the URDF or SRDF file ``path``; RobotError for a file that is not a regular
    file, is larger than :data:`MAX_MODEL_BYTES` or is not UTF-8."""
    from ..storage.guard import Unreadable, read_bounded

    try:
        data = read_bounded(path, MAX_MODEL_BYTES, follow=True)
    except Unreadable as exc:
        raise RobotError(f"{what} file {str(path)!r} cannot be read ({exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RobotError(f"{what} file {str(path)!r} is not UTF-8 text (byte {exc.start}): "
                         "save it as UTF-8") from None  # fmt: skip


def robot_from_spec(spec: Mapping[str, object]) -> PinocchioRobot:
    """The robot described by ``spec`` (a robot's :meth:`~PinocchioRobot.spec`), built once
    per process: later calls with an equal spec return the same (shared) robot."""
    if "model" in spec:
        allowed = _MODEL_KEYS
    elif "urdf" in spec:
        allowed = _URDF_KEYS
    else:
        raise RobotError(f"robot spec needs a 'model' (an example-robot-data name) or a 'urdf' "
                         f"(text or path); got keys {sorted(spec)}")  # fmt: skip
    extra = sorted(set(spec) - allowed)
    if "package_dirs" in extra:
        raise RobotError("robot spec: remove 'package_dirs': meshes are never loaded, the "
                         "kinematic model needs only the URDF")  # fmt: skip
    if extra:
        raise RobotError(f"robot spec: unknown keys {extra}; allowed: {sorted(allowed)}")
    if "model" in spec:
        key: dict[str, Any] = {k: spec.get(k) for k in sorted(_MODEL_KEYS)}
        key["locked_joints"] = list(key["locked_joints"] or ())
    else:
        text = _text(str(spec["urdf"]), "URDF")[0]
        digest = sha256(text)
        if spec.get("sha256") is not None and spec["sha256"] != digest:
            raise RobotError(f"robot spec: the URDF's sha256 is {digest}, not {spec['sha256']}: "
                             "the file changed since the spec was written")  # fmt: skip
        srdf: Any = spec.get("srdf")
        locked: Any = spec.get("locked_joints") or ()
        key = {"urdf": text, "free_flyer": bool(spec.get("free_flyer", False)),
               "locked_joints": list(locked),
               "srdf": _text(srdf, "SRDF")[0] if srdf is not None else None,
               "reference": spec.get("reference"), "name": spec.get("name")}  # fmt: skip
    return _cached(json.dumps(key, sort_keys=True))


@functools.lru_cache(maxsize=32)
def _cached(key: str) -> PinocchioRobot:
    spec = json.loads(key)
    common = {"locked_joints": spec["locked_joints"], "reference": spec["reference"]}
    if "model" in spec:
        return load_robot(spec["model"], free_flyer=spec["free_flyer"], **common)
    return load_urdf(spec["urdf"], free_flyer=spec["free_flyer"], srdf=spec["srdf"],
                     name=spec["name"], **common)  # fmt: skip
