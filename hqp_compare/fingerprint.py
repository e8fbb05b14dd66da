"""Stable digests of Python values: a strategy's parameters, or a strategy object with its
state and the code of its class, the same in every process and call for the same content.

:func:`canonical` turns a value into plain JSON data: numbers, strings and lists as they are;
a dict as sorted ``[key, value]`` pairs; a set sorted; an array by dtype, shape and the
SHA-256 of its bytes; a function by its code (bytecode, constants, names, nested code),
defaults and closure; a bound method by its function and object; a ``functools.partial`` by
its parts; an object by its class, attributes and slots; a repeated object by a back
reference. A value it cannot read (a C object) gets a token unique to this call, so that a
run it belongs to is never taken for another one's: it is run again instead.
"""

from __future__ import annotations

import functools
import hashlib
import json
import types
import uuid


def digest(value: object) -> str:
    """16 hex digits of SHA-256 over the canonical JSON of ``value``."""
    text = json.dumps(canonical(value), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def canonical(value: object, _seen: dict[int, int] | None = None) -> object:
    """``value`` as plain JSON data (see the module's notes)."""
    seen = {} if _seen is None else _seen
    again = functools.partial(canonical, _seen=seen)
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else repr(value)
    if isinstance(value, bytes):
        return ["bytes", hashlib.sha256(value).hexdigest()]
    if isinstance(value, type):  # before arrays: numpy's scalar types have a dtype too
        return ["class", f"{value.__module__}.{value.__qualname__}"]
    if hasattr(value, "dtype") and hasattr(value, "tobytes") and hasattr(value, "shape"):
        data = value.tobytes()
        return ["array", str(value.dtype), list(value.shape), hashlib.sha256(data).hexdigest()]
    if isinstance(value, types.CodeType):
        return ["code", value.co_code.hex(), [again(c) for c in value.co_consts],
                list(value.co_names)]  # fmt: skip
    if isinstance(value, (types.BuiltinFunctionType, types.ModuleType)):
        return [type(value).__name__, f"{getattr(value, '__module__', '')}.{value.__name__}"]
    if isinstance(value, tuple):  # immutable: a cycle passes through something mutable
        return ["tuple", [again(v) for v in value]]
    if id(value) in seen:  # a cycle or a shared object
        return ["ref", seen[id(value)]]
    seen[id(value)] = len(seen)
    if isinstance(value, list):
        return ["list", [again(v) for v in value]]
    if isinstance(value, dict):
        pairs = [[again(k), again(v)] for k, v in value.items()]
        return ["dict", sorted(pairs, key=lambda kv: json.dumps(kv[0], sort_keys=True))]
    if isinstance(value, (set, frozenset)):
        return ["set", sorted((again(v) for v in value), key=lambda v: json.dumps(v))]
    if isinstance(value, types.FunctionType):
        cells = [again(c.cell_contents) for c in value.__closure__ or ()]
        return ["function", value.__qualname__, again(value.__code__),
                again(value.__defaults__), again(value.__kwdefaults__), cells]  # fmt: skip
    if isinstance(value, types.MethodType):
        return ["method", again(value.__func__), again(value.__self__)]
    if isinstance(value, functools.partial):
        return ["partial", again(value.func), again(value.args), again(value.keywords)]
    slots = [name for cls in type(value).__mro__ for name in getattr(cls, "__slots__", ())]
    attributes = getattr(value, "__dict__", None)
    if isinstance(attributes, dict) or slots:
        state = {name: getattr(value, name) for name in slots if hasattr(value, name)}
        state.update(attributes or {})
        return ["object", f"{type(value).__module__}.{type(value).__qualname__}", again(state)]
    name = getattr(value, "__qualname__", None) or getattr(value, "__name__", None)
    if isinstance(name, str):  # e.g. a numpy ufunc
        return ["named", type(value).__qualname__, getattr(value, "__module__", None), name]
    return ["unreadable", type(value).__qualname__, uuid.uuid4().hex]
