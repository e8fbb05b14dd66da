"""Plugin code at scenario load, contained in a process as the runs are.

A scenario's strategies are built once when it loads, to name a bad name or parameter before
any run. A built-in is built here; a plugin (entry point, ``file.py:Class``, ``module:Class``)
is imported and built in one process for all of them (spawned, or forked from the runner's
fork server while it runs: :func:`~hqp_compare.fork_server.running_context`), so that its import or
constructor can neither hang this process past the run time limit (:func:`load_limit`, set
from ``--run-timeout``) nor kill it (a segfault is one line naming the plugin). The file
each plugin class was found in is kept (:func:`source_of`), so that a run's identity
(:func:`~hqp_compare.scenario.loader._code_digest`) needs no import here either.
"""

from __future__ import annotations

import contextlib
import inspect
import signal
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from ..errors import StrategyError
from ..fork_server import environment, running_context, take_environment
from ..kernels.backend import get_backend, use_backend
from . import registry

_limit: float | None = None  # seconds the plugin code of one load may take (None: no limit)
_sources: dict[str, str | None] = {}  # plugin name -> the file of its class


@contextlib.contextmanager
def load_limit(seconds: float | None) -> Iterator[None]:
    """Bound the plugin code of the scenarios loaded in this block to ``seconds``."""
    global _limit
    previous, _limit = _limit, seconds
    try:
        yield
    finally:
        _limit = previous


def is_builtin(name: str) -> bool:
    """Whether ``name`` is a strategy of hqp_compare itself (no plugin is loaded to tell)."""
    cls = registry._REGISTRY.get(name)
    return cls is not None and cls.__module__.partition(".")[0] == "hqp_compare"


def was_loaded(name: str) -> bool:
    """Whether plugin ``name`` was loaded in a process of its own (:func:`source_of` knows)."""
    return name in _sources


def source_of(name: str) -> str | None:
    """The file of the class of plugin ``name`` as its contained load found it (None: not
    loaded that way, or a class without a file)."""
    return _sources.get(name)


def check_strategies(specs: Sequence[tuple[str, Mapping[str, object]]]) -> list[Exception | None]:
    """The error of building each ``(name, params)`` (None where it builds): built-ins here,
    plugins in one spawned process; a plugin that crashes that process or runs out of the
    :func:`load_limit` is a StrategyError naming it (the ones after it are not tried)."""
    errors: list[Exception | None] = [None] * len(specs)
    plugins = [i for i, (name, _) in enumerate(specs) if not is_builtin(name)]
    for i, (name, params) in enumerate(specs):
        if i not in plugins:
            errors[i] = _build(name, params)
    if plugins:
        for i, error in zip(plugins, _in_process([specs[i] for i in plugins]), strict=True):
            errors[i] = error
    return errors


def _build(name: str, params: Mapping[str, object]) -> Exception | None:
    try:
        registry.get_strategy(name, **params)
    except Exception as exc:  # noqa: BLE001  (the caller names it)
        return exc
    return None


def _in_process(specs: list[tuple[str, Mapping[str, object]]]) -> list[Exception | None]:
    from ..main_module import spawnable_main

    ctx = running_context()  # forked from the runner's fork server where it runs
    receive, send = ctx.Pipe(duplex=False)
    with spawnable_main():
        process = ctx.Process(target=_load, args=(specs, send, get_backend(), environment()),
                              daemon=True, name="hqp_compare plugin load")  # fmt: skip
        process.start()
    send.close()
    errors: list[Exception | None] = []
    try:
        for name, _ in specs:
            if not receive.poll(_limit):
                raise StrategyError(f"strategy {name!r}: loading its plugin code (import and "
                                    f"constructor) took longer than --run-timeout {_limit:g} s")
            try:
                error, source = receive.recv()
            except EOFError:
                process.join(5)
                raise StrategyError(f"strategy {name!r}: its plugin code crashed the process "
                                    f"loading it ({_death(process.exitcode)})") from None
            _sources[name] = source
            errors.append(error)
    finally:
        receive.close()
        if process.is_alive():
            process.kill()
        process.join()
    return errors


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-exitcode).name}"
    return f"exit code {exitcode}"


def _load(specs: list[tuple[str, Mapping[str, object]]], send: Any, backend: str,
          environ: dict[str, str]) -> None:  # fmt: skip
    """In the plugin check's process (spawned, or forked from the fork server): take the
    caller's environment ``environ``, build each spec under the caller's kernel ``backend``
    (as the runs are), send (error or None, its class's file)."""
    import warnings

    from ..errors import format_warning

    take_environment(environ)

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's
    warnings.formatwarning = format_warning  # one line each, as the CLI's and the workers'
    for name, params in specs:
        source = None
        try:
            cls = registry.strategy_class(name)
            with contextlib.suppress(TypeError):
                source = inspect.getsourcefile(cls)
            with use_backend(backend):
                error = _build(name, params)
        except BaseException as exc:  # noqa: BLE001  (SystemExit, KeyboardInterrupt too)
            error = exc if isinstance(exc, Exception) else StrategyError(
                f"strategy {name!r}: loading it raised {type(exc).__name__}: {exc}")
        send.send((_portable(error), source))


def _portable(error: Exception | None) -> Exception | None:
    """``error`` if it survives pickling, else a StrategyError of its message."""
    import pickle

    if error is None:
        return None
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:  # noqa: BLE001
        return StrategyError(f"{type(error).__name__}: {error}")
    return error.with_traceback(None)
