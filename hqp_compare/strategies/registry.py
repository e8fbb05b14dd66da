"""Strategy registry: built-ins, entry-point plugins and ad hoc ``file.py:Class`` specs.

Every strategy has a registry name. The built-ins register themselves with the
:func:`register_strategy` decorator when :mod:`hqp_compare.strategies` is imported; third-party
packages declare theirs in the entry-point group ``hqp_compare.strategies``::

    [project.entry-points."hqp_compare.strategies"]
    mine = "my_package.module:MyStrategy"      # the name must equal MyStrategy.name

Plugins are loaded lazily: looking up a built-in imports no plugin, looking up a plugin name
imports only the entry points of that name, and only listing (:func:`available_strategies`,
:func:`plugin_errors`) imports them all. A plugin that fails to load (import error, not a
Strategy, name clash, ...) is skipped with a :class:`PluginWarning` and reported by
:func:`plugin_errors`; it never breaks the tool.

A strategy can also be named ad hoc, without packaging, as ``path/to/file.py:ClassName`` (a
relative path is relative to the working directory; :func:`absolute_spec` makes it absolute,
from a scenario file's folder first) or ``package.module:ClassName`` (found on ``sys.path``,
then in the working directory). Such specs are plain strings, so they resolve the same way in
the worker processes of :mod:`hqp_compare.runner`.

Tests that change the registry do so inside :func:`isolated_registry`, which restores it.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib
import importlib.util
import inspect
import os
import re
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

from ..errors import HqpCompareError, StrategyError
from .base import Strategy

ENTRY_POINT_GROUP = "hqp_compare.strategies"

#: What a registered name may look like: it must survive ``--strategies a,b`` lists and never
#: look like an ad hoc ``module:Class`` spec.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")

_REGISTRY: dict[str, type[Strategy]] = {}
_PLUGIN_NAMES: set[str] = set()  # names registered from entry points
_PLUGIN_ERRORS: dict[str, str] = {}  # entry-point name -> error
_TRIED: set[tuple[str, str]] = set()  # (name, value) of entry points already loaded or failed
_all_plugins_loaded = False


class PluginWarning(UserWarning):
    """A strategy plugin could not be loaded and was skipped."""


def register_strategy(cls: type[Strategy]) -> type[Strategy]:
    """Register a Strategy subclass under ``cls.name`` (usable as a class decorator).

    Registering the same class twice is a no-op.

    Raises
    ------
    StrategyError
        If ``cls`` is not a concrete Strategy, its name is empty or malformed, or the name is
        taken by another class.
    """
    _check_strategy_class(cls, repr(cls))
    if not NAME_PATTERN.fullmatch(cls.name):
        raise StrategyError(
            f"{cls!r} has an invalid name {cls.name!r}: use letters, digits and '_.+-' only "
            "(no ':', ',' or spaces), starting with a letter or digit"
        )
    existing = _REGISTRY.get(cls.name)
    if existing is not None and existing is not cls:
        raise StrategyError(
            f"strategy name {cls.name!r} is already registered by "
            f"{existing.__module__}.{existing.__qualname__}; "
            f"{cls.__module__}.{cls.__qualname__} must choose another name"
        )
    _REGISTRY[cls.name] = cls
    return cls


def _check_strategy_class(cls: object, origin: str) -> None:
    if not inspect.isclass(cls):
        raise StrategyError(
            f"{origin} is a {type(cls).__name__}, not a class: "
            "it must name a subclass of hqp_compare.Strategy"
        )
    if not issubclass(cls, Strategy):
        raise StrategyError(
            f"{origin} is the class {cls.__module__}.{cls.__qualname__}, which is not a "
            "subclass of hqp_compare.Strategy"
        )
    if not isinstance(cls.name, str) or not cls.name:
        raise StrategyError(f"{origin} has no `name`: set the class attribute, e.g. name = 'mine'")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(cls.__abstractmethods__))
        raise StrategyError(f"{origin} is abstract: implement {missing}")
    if not isinstance(cls.kernel_family, str):
        raise StrategyError(f"{origin} has kernel_family {cls.kernel_family!r}: it must be a "
                            "string naming its compiled kernels ('' for none)")  # fmt: skip
    seconds = cls.compile_seconds
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not seconds >= 0:
        raise StrategyError(f"{origin} has compile_seconds {seconds!r}: it must be a number of "
                            "seconds >= 0")  # fmt: skip


# -- entry-point plugins ---------------------------------------------------------------------


def _entry_points() -> list[EntryPoint]:
    try:
        return list(entry_points(group=ENTRY_POINT_GROUP))
    except Exception as exc:  # corrupt metadata on sys.path must not break the tool either
        warnings.warn(
            f"hqp_compare: cannot read entry points {ENTRY_POINT_GROUP!r}: {exc}",
            PluginWarning,
            stacklevel=3,
        )
        return []


def _load_entry_point(ep: EntryPoint) -> None:
    dist = getattr(ep, "dist", None)
    source = f"entry point {ep.name!r} = {ep.value!r}" + (
        f" of {dist.name} {dist.version}" if dist is not None else ""
    )
    try:
        cls = ep.load()
        _check_strategy_class(cls, source)
        if cls.name != ep.name:
            raise StrategyError(
                f"{source} loads a class named {cls.name!r}; "
                "make the entry-point name equal the class's `name`"
            )
        register_strategy(cls)
    except (Exception, SystemExit) as exc:  # a broken plugin must never break the tool
        key = ep.name if ep.name not in _PLUGIN_ERRORS else f"{ep.name} ({ep.value})"
        _PLUGIN_ERRORS[key] = f"{type(exc).__name__}: {exc}"
        warnings.warn(
            f"hqp_compare: skipping strategy plugin {source}: {type(exc).__name__}: {exc}",
            PluginWarning,
            stacklevel=4,
        )
        return
    _PLUGIN_NAMES.add(cls.name)


def _load_plugins(name: str | None = None) -> None:
    """Load the entry points called ``name`` (all of them when ``name`` is None), once each."""
    global _all_plugins_loaded
    if _all_plugins_loaded:
        return
    for ep in _entry_points():
        if name is not None and ep.name != name:
            continue
        key = (ep.name, ep.value)
        if key in _TRIED:  # the same distribution seen twice on sys.path, or loaded before
            continue
        _TRIED.add(key)
        _load_entry_point(ep)
    if name is None:
        _all_plugins_loaded = True


def refresh_plugins() -> None:
    """Forget the plugins loaded so far, so that the next lookup scans the entry points again.

    Useful after installing a plugin into a running interpreter. Built-ins and classes
    registered with :func:`register_strategy` stay.
    """
    global _all_plugins_loaded
    for name in _PLUGIN_NAMES:
        _REGISTRY.pop(name, None)
    _PLUGIN_NAMES.clear()
    _PLUGIN_ERRORS.clear()
    _TRIED.clear()
    _all_plugins_loaded = False
    importlib.invalidate_caches()  # also clears importlib.metadata's directory caches


@contextmanager
def isolated_registry() -> Iterator[None]:
    """Restore the registry's whole state on exit, for tests that register strategies or fake
    plugins: classes registered and plugins loaded (or failed) inside the block are forgotten,
    and plugins forgotten there (:func:`refresh_plugins`) come back."""
    global _all_plugins_loaded
    registry, names, errors = dict(_REGISTRY), set(_PLUGIN_NAMES), dict(_PLUGIN_ERRORS)
    tried, loaded = set(_TRIED), _all_plugins_loaded
    try:
        yield
    finally:
        _REGISTRY.clear()
        _REGISTRY.update(registry)
        _PLUGIN_NAMES.clear()
        _PLUGIN_NAMES.update(names)
        _PLUGIN_ERRORS.clear()
        _PLUGIN_ERRORS.update(errors)
        _TRIED.clear()
        _TRIED.update(tried)
        _all_plugins_loaded = loaded


def plugin_errors() -> dict[str, str]:
    """Plugins that failed to load, by entry-point name, with their error."""
    _load_plugins()
    return dict(_PLUGIN_ERRORS)


def available_strategies() -> list[str]:
    """Sorted names of all registered strategies (built-ins and plugins that loaded)."""
    _load_plugins()
    return sorted(_REGISTRY)


# -- lookup ----------------------------------------------------------------------------------


def is_spec(name: str) -> bool:
    """True for an ad hoc ``file.py:Class`` / ``module:Class`` spec, False for a registry name."""
    return ":" in name


def strategy_class(name: str) -> type[Strategy]:
    """The class behind a registered name or an ad hoc ``file.py:Class`` / ``module:Class`` spec.

    Raises
    ------
    StrategyError
        Unknown name (the message lists the available ones) or a spec that cannot be loaded.
    """
    if not isinstance(name, str) or not name.strip():
        raise StrategyError(f"a strategy name must be a non-empty string, got {name!r}")
    if is_spec(name):
        return _load_spec(name)
    if name not in _REGISTRY:
        _load_plugins(name)
    try:
        return _REGISTRY[name]
    except KeyError:
        pass
    available = available_strategies()
    close = difflib.get_close_matches(name, available, n=3)
    if name in _PLUGIN_ERRORS:
        reason = f" (its plugin failed to load: {_PLUGIN_ERRORS[name]})"
    elif close:
        reason = f" (did you mean {' or '.join(map(repr, close))}?)"
    else:
        reason = ""
    raise StrategyError(
        f"unknown strategy {name!r}{reason}; available: {', '.join(available)} "
        "(or give an ad hoc 'path/to/file.py:ClassName' or 'module:ClassName')"
    )


def get_strategy(name: str, **params: object) -> Strategy:
    """Instantiate a strategy by name or spec with keyword parameters.

    Raises
    ------
    StrategyError
        Unknown name, unloadable spec, parameters the strategy does not accept, or parameter
        values its constructor rejects, or any other error it raises (its message is kept).
    """
    cls = strategy_class(name)
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):  # no introspectable signature: let the call decide
        signature = None
    if signature is not None:
        try:
            signature.bind(**params)
        except TypeError as exc:
            raise StrategyError(
                f"strategy {name!r} does not accept parameters {sorted(params)}: {exc}; "
                f"its signature is {cls.__name__}{signature}"
            ) from None
    try:
        return cls(**params)
    except (HqpCompareError, ImportError):  # one line already, or a package to name
        raise
    except (ValueError, TypeError) as exc:
        raise StrategyError(f"strategy {name!r}: invalid parameters {params}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001  (a plugin's constructor may raise anything)
        raise StrategyError(f"strategy {name!r} could not be built with {params}: "
                            f"{type(exc).__name__}: {exc}") from exc  # fmt: skip


# -- ad hoc specs ----------------------------------------------------------------------------


def _adhoc_module_name(path: Path) -> str:
    """A module name stable across processes (``hash()`` of a str is salted per process)."""
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:12]
    stem = re.sub(r"\W", "_", path.stem)
    return f"_hqp_compare_adhoc_{stem}_{digest}"


def _file_path(target: str) -> Path:
    """The file ``target`` of an ad hoc spec, resolved: relative to the working directory."""
    path = Path(target).expanduser()
    return (path if path.is_absolute() else Path.cwd() / path).resolve()


def absolute_spec(spec: str, folder: Path | None = None) -> str:
    """``spec`` with the file of an ad hoc ``path/to/file.py:Class`` made absolute, so that
    any process (a Dask worker started elsewhere) reads the same file: relative to ``folder``
    (a scenario file's) when the file is there, else to the working directory. Other names
    are returned as they are."""
    target, _, cls = spec.strip().rpartition(":")
    if not target.endswith(".py") or Path(target).expanduser().is_absolute():
        return spec
    beside = None if folder is None else (folder / target).resolve()
    path = beside if beside is not None and beside.is_file() else _file_path(target)
    return f"{path}:{cls}"


def spec_file(spec: str) -> Path | None:
    """The file an ad hoc ``path/to/file.py:Class`` spec reads (it may not exist), None for
    any other name."""
    target = spec.strip().rpartition(":")[0]
    return _file_path(target) if target.endswith(".py") else None


def _import_file(target: str, spec: str):
    path = _file_path(target)
    if not path.is_file():
        raise StrategyError(
            f"strategy spec {spec!r}: no such file {target!r} (looked for {path}; relative "
            "paths are relative to the working directory)"
        )
    mod_name = _adhoc_module_name(path)
    module = sys.modules.get(mod_name)
    if module is not None:
        return module
    module_spec = importlib.util.spec_from_file_location(mod_name, path)
    if module_spec is None or module_spec.loader is None:
        raise StrategyError(f"strategy spec {spec!r}: cannot load {path} as a Python module")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[mod_name] = module  # before exec: dataclasses and pickling look it up
    try:
        module_spec.loader.exec_module(module)
    except (Exception, SystemExit) as exc:
        del sys.modules[mod_name]  # a later attempt must run the (fixed) file again
        raise StrategyError(
            f"strategy spec {spec!r}: executing {path} failed: {type(exc).__name__}: {exc}"
        ) from exc
    return module


def _import_module(target: str, spec: str):
    if not all(part.isidentifier() for part in target.split(".")):
        raise StrategyError(
            f"strategy spec {spec!r}: {target!r} is neither a .py file nor a module name"
        )
    cwd = os.getcwd()
    try:
        try:
            return importlib.import_module(target)
        except ModuleNotFoundError as exc:
            on_path = any(os.path.abspath(p or ".") == cwd for p in sys.path)
            if exc.name != target.split(".")[0] or on_path:
                raise
        # Console scripts do not put the working directory on sys.path (python -m does): look
        # there too, last, so that a module next to the scenario resolves like a file spec.
        sys.path.append(cwd)
        importlib.invalidate_caches()
        try:
            return importlib.import_module(target)
        except ModuleNotFoundError:
            sys.path.remove(cwd)
            raise
    except ModuleNotFoundError as exc:
        raise StrategyError(
            f"strategy spec {spec!r}: cannot import {target!r}: {exc} (searched sys.path and "
            f"the working directory {cwd})"
        ) from exc
    except (Exception, SystemExit) as exc:
        raise StrategyError(
            f"strategy spec {spec!r}: importing {target!r} failed: {type(exc).__name__}: {exc}"
        ) from exc


def _load_spec(spec: str) -> type[Strategy]:
    target, _, attr = spec.strip().rpartition(":")
    if not target or not attr or not all(p.isidentifier() for p in attr.split(".")):
        raise StrategyError(
            f"strategy spec {spec!r} must look like 'path/to/file.py:ClassName' or "
            "'package.module:ClassName'"
        )
    if target.endswith(".py") or "/" in target or os.sep in target:
        if not target.endswith(".py"):
            raise StrategyError(f"strategy spec {spec!r}: {target!r} is not a .py file")
        module = _import_file(target, spec)
    else:
        module = _import_module(target, spec)
    obj: object = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            public = sorted(
                n for n, v in vars(module).items()
                if inspect.isclass(v) and issubclass(v, Strategy) and not inspect.isabstract(v)
            )  # fmt: skip
            hint = f"; Strategy classes there: {', '.join(public)}" if public else ""
            raise StrategyError(f"strategy spec {spec!r}: {target!r} has no {attr!r}{hint}")
        obj = getattr(obj, part)
    _check_strategy_class(obj, f"strategy spec {spec!r}")
    return obj  # type: ignore[return-value]
