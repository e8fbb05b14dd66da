"""The strategies of a run beyond its scenario's: spec strings, and Strategy classes or
instances given inline (defined in a notebook, a script or a test).

Runs execute in worker processes (:mod:`hqp_compare.fork_server`), which receive each
run's :class:`StrategySpec` by pickle. A name or a ``file.py:Class`` spec is a string the
worker resolves again; an inline strategy travels as its cloudpickled bytes
(:class:`InlineStrategySpec`), so a class defined in ``__main__`` or inside a function works as
well as an importable one.
"""

from __future__ import annotations

import inspect
import itertools
import json
import re
import types
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from ..errors import StrategyError, UsageError
from ..fingerprint import digest
from ..metrics.sweep import variant_name
from ..scenario.loader import Scenario, StrategySpec
from ..strategies.base import Strategy
from ..strategies.contained import check_strategies
from ..strategies.registry import absolute_spec


@dataclass(frozen=True)
class InlineStrategySpec(StrategySpec):
    """A strategy given as a class (built without arguments) or an instance (a fresh copy for
    every run, its ``params()`` recorded as ``params``), carried as ``payload``, its
    cloudpickled bytes; ``name`` is its class's ``module.qualname``, for display."""

    payload: bytes = b""
    #: :func:`inline_identity` of the strategy, made where it was given (a worker sees only
    #: the payload).
    digest: str = ""

    def identity(self) -> str:
        """The :attr:`digest`: the class's code and the instance's state, not only its
        ``params()`` (an instance whose ``params()`` leave state out, or a class edited in a
        notebook, is run again)."""
        return self.digest

    def build(self) -> Strategy:
        """A fresh strategy from the payload."""
        import cloudpickle

        obj = cloudpickle.loads(self.payload)
        if not isinstance(obj, type):
            return obj
        try:
            return obj()
        except (TypeError, ValueError) as exc:
            raise StrategyError(f"strategy {self.name} cannot be built without arguments "
                                f"({exc}): pass an instance") from None  # fmt: skip

    def summary(self) -> dict[str, object]:
        """What a manifest records of it (the payload is left out)."""
        return {"label": self.label, "name": self.name, "params": self.params, "inline": True}


def spec_summary(spec: StrategySpec) -> dict[str, object]:
    """What a manifest records of ``spec``."""
    if isinstance(spec, InlineStrategySpec):
        return spec.summary()
    return {"label": spec.label, "name": spec.name, "params": spec.params}


def inline_spec(strategy: type[Strategy] | Strategy, taken: Iterable[str]) -> InlineStrategySpec:
    """The spec of a Strategy class or instance; its label is the class's ``name`` (else the
    class name), ``name[k=v,...]`` when that is ``taken`` and an instance has parameters.

    Raises
    ------
    StrategyError
        When it is not a Strategy or cannot be pickled for the workers.
    """
    import cloudpickle

    cls = strategy if isinstance(strategy, type) else type(strategy)
    if not issubclass(cls, Strategy):
        raise StrategyError(f"{cls.__module__}.{cls.__qualname__} is not a subclass of "
                            "hqp_compare.Strategy")  # fmt: skip
    shown = f"{cls.__module__}.{cls.__qualname__}"
    params = {} if isinstance(strategy, type) else dict(strategy.params())
    try:
        payload = cloudpickle.dumps(strategy)
    except Exception as exc:
        reason = " ".join(str(exc).split())
        raise StrategyError(
            f"strategy {shown} cannot be sent to the worker processes (cloudpickle: "
            f"{type(exc).__name__}: {reason}): keep unpicklable state (locks, open files, "
            "solvers) out of the instance, or put the class in a module and pass "
            "'file.py:Class' or 'module:Class'"
        ) from None
    label = _label(cls.name or cls.__name__, params, taken)
    return InlineStrategySpec(label=label, name=shown, params=params, payload=payload,
                              digest=inline_identity(strategy))  # fmt: skip


def inline_identity(strategy: type[Strategy] | Strategy) -> str:
    """16 hex digits of SHA-256 over the source of the strategy's class and its bases up to
    :class:`Strategy` (their functions' code where there is no source), the module-level
    values their functions read (:func:`_globals_read`) and, for an instance, the instance
    itself (:func:`~hqp_compare.fingerprint.canonical`: its attributes, slots, the functions
    it holds)."""
    cls = strategy if isinstance(strategy, type) else type(strategy)
    parts: list[object] = [f"{cls.__module__}.{cls.__qualname__}"]
    for klass in _own_classes(cls):
        try:
            parts.append(inspect.getsource(klass))
        except (OSError, TypeError):  # defined where no source is kept (abc's cache left out)
            parts.append({k: v for k, v in vars(klass).items() if k != "_abc_impl"})
    parts.append(_globals_read(cls))
    parts.append(None if isinstance(strategy, type) else strategy)
    return digest(parts)


def _own_classes(cls: type) -> list[type]:
    """``cls`` and its bases up to :class:`Strategy` (excluded)."""
    return list(itertools.takewhile(lambda k: k not in (Strategy, object), cls.__mro__))


def _globals_read(cls: type) -> dict[str, object]:
    """The module-level constants and functions that the functions of ``cls`` and its own bases
    read, directly or through those functions, by name: a number or text set in a notebook
    cell, an array, plain containers of them (:func:`_plain`), a function without closure
    and with plain defaults (by its code). Anything else (a module, a class, a random
    generator, a logger, a robot) is left out: it has no stable content to hash."""
    found: dict[str, object] = {}
    todo = [fn for klass in _own_classes(cls) for fn in map(_function, vars(klass).values())
            if fn is not None]  # fmt: skip
    seen: set[int] = set()
    while todo:
        fn = todo.pop()
        if id(fn) in seen:
            continue
        seen.add(id(fn))
        codes = [fn.__code__]
        while codes:
            code = codes.pop()
            codes.extend(c for c in code.co_consts if isinstance(c, types.CodeType))
            for name in code.co_names:
                value = fn.__globals__.get(name, _MISSING)
                if name in found or value is _MISSING:
                    continue
                if isinstance(value, types.FunctionType) and _plain_function(value):
                    found[name] = value
                    todo.append(value)
                elif _plain(value):
                    found[name] = value
    return found


_MISSING = object()


def _function(member: object) -> types.FunctionType | None:
    """The function of a class member (a method, static or class method, property getter)."""
    fn = getattr(member, "__func__", getattr(member, "fget", member))
    return fn if isinstance(fn, types.FunctionType) else None


def _plain_function(fn: types.FunctionType) -> bool:
    """A function without closure whose defaults are plain data."""
    defaults = [*(fn.__defaults__ or ()), *(fn.__kwdefaults__ or {}).values()]
    return not fn.__closure__ and all(_plain(d) for d in defaults)


def _plain(value: object, depth: int = 0) -> bool:
    """Whether ``value`` is plain data: None, a number, text, bytes, a numpy array of numbers,
    or a tuple, list, dict or set of plain data (nested at most 3 deep)."""
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return True
    if type(value).__name__ == "ndarray" and getattr(value, "dtype", None) is not None:
        return value.dtype.kind in "biufc"  # type: ignore[attr-defined]
    if depth >= 3 or not isinstance(value, (tuple, list, dict, set, frozenset)):
        return False
    items = [*value.keys(), *value.values()] if isinstance(value, dict) else list(value)
    return len(items) <= 10_000 and all(_plain(v, depth + 1) for v in items)


def _label(name: str, params: Mapping[str, object], taken: Iterable[str]) -> str:
    """``name``, or ``name[k=v,...]`` when ``name`` is ``taken`` and there are ``params``."""
    if name not in set(taken) or not params:
        return name
    shown = (f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in params.items())
    return f"{name}[{','.join(shown)}]"


def parse_strategy_arg(text: str, taken: Iterable[str] = (), what: str = "--strategy"
                       ) -> StrategySpec:  # fmt: skip
    """``"SPEC k=v k=v"`` to a :class:`StrategySpec`. A value is read as JSON where it is JSON
    (``solver_options={"eps_abs": 1e-9}``, quotes and spaces inside kept), else as one word
    (quotes allowed). The label is the spec, or ``SPEC[k=v,...]`` when a strategy of the
    scenario (``taken``) already has that label. Errors name the option as ``what``."""
    name, _, rest = text.strip().partition(" ")
    if not name:
        raise UsageError(f"{what} needs a name or spec")
    params: dict[str, object] = {}
    decoder = json.JSONDecoder()
    i, rest = 0, rest.strip()
    while i < len(rest):
        match = re.match(r"([A-Za-z_][A-Za-z0-9_]*)=", rest[i:])
        if match is None:
            word = rest[i:].split(None, 1)[0]
            raise UsageError(f"{what} {text!r}: parameter {word!r} must look like key=value")
        key, i = match.group(1), i + match.end()
        if key in params:
            raise UsageError(f"{what} {text!r}: parameter {key!r} is given twice: give it once")
        try:
            value, end = decoder.raw_decode(rest, i)
            if end < len(rest) and not rest[end].isspace():
                raise json.JSONDecodeError("not a whole value", rest, end)
        except RecursionError:
            raise UsageError(f"{what}: the value of {key!r} is nested too deeply") from None
        except json.JSONDecodeError:
            value, end = _word(rest, i, text, what)
        params[key] = value
        i = end
        while i < len(rest) and rest[i].isspace():
            i += 1
    return StrategySpec(label=_label(name, params, taken), name=absolute_spec(name),
                        params=params)  # fmt: skip


def _word(text: str, start: int, whole: str, what: str) -> tuple[str, int]:
    """A plain or quoted word of ``text`` from ``start``: ``(word, end)``."""
    if start < len(text) and text[start] in "'\"":
        end = text.find(text[start], start + 1)
        if end < 0:
            raise UsageError(f"{what} {whole!r}: unbalanced quote {text[start]} in a value")
        return text[start + 1 : end], end + 1
    end = start
    while end < len(text) and not text[end].isspace():
        end += 1
    return text[start:end], end


def add_strategies(scenario: Scenario, specs: Iterable[StrategySpec], what: str) -> list[str]:
    """Append ``specs`` to the scenario's strategies, each built once now (a bad one fails
    here, with the registry's message, not in a worker; a plugin in a process of its own,
    :mod:`hqp_compare.strategies.contained`); returns their labels."""
    added = []
    variants = {variant_name(label, own) for point in scenario.points
                for label, runs in point.specs.items() for own, _ in runs}  # fmt: skip
    for spec in specs:
        if spec.label in {s.label for s in scenario.strategies}:
            raise UsageError(f"{what} {spec.label!r} is already in {scenario.source}: "
                             "give it parameters or leave it out")  # fmt: skip
        if spec.label in variants:
            raise UsageError(f"{what} {spec.label!r} is a variant the sweep of "
                             f"{scenario.source} already runs: leave it out")  # fmt: skip
        if isinstance(spec, InlineStrategySpec):
            spec.build()  # the caller's own class or instance, in the caller's process
        else:  # a plugin's import and constructor in a process of their own
            (error,) = check_strategies([(spec.name, spec.params)])
            if error is not None:
                raise error
        scenario.strategies.append(spec)
        added.append(spec.label)
    return added


def split_strategies(
    scenario: Scenario, items: Iterable[str | type[Strategy] | Strategy | StrategySpec]
) -> tuple[list[str], list[StrategySpec]]:
    """The labels of ``scenario`` among ``items`` (selected) and the specs of the others
    (to add): a name or ``file.py:Class k=v`` spec string, a Strategy class or instance, a
    :class:`StrategySpec`."""
    labels = [s.label for s in scenario.strategies]
    selected: list[str] = []
    added: list[StrategySpec] = []
    for item in items:
        taken = [*labels, *(s.label for s in added)]
        if isinstance(item, str) and item in labels:
            selected.append(item)
        elif isinstance(item, str):
            added.append(parse_strategy_arg(item, taken, what="strategy"))
        elif isinstance(item, StrategySpec):
            added.append(item)
        elif isinstance(item, (Strategy, type)):
            added.append(inline_spec(item, taken))
        else:
            raise StrategyError(f"a strategy must be a label, a name or spec string, a Strategy "
                                f"class or instance, got {item!r}")  # fmt: skip
    return selected, added
