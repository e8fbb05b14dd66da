"""The layering of the numerical code: what each layer may import, no import cycles, and a light
``import hqp_compare`` (numba and the solvers load when first used).

The rules are read from the sources (every import statement, function-level ones included):
``kernels/`` imports only numpy, the standard library, :mod:`hqp_compare.errors` and itself, and
numba inside functions only (the ones run when a kernel is first compiled);
``qp/`` (the solver layer) nothing of the strategies or above; no import cycle anywhere in the
package.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from conftest import ROOT

PACKAGE = ROOT / "hqp_compare"
#: Imported on first use only: ``import hqp_compare`` must not load them.
HEAVY = ("numba", "qpsolvers", "daqp", "proxsuite", "osqp", "quadprog", "clarabel", "piqp",
         "highspy", "scs", "cvxpy", "matplotlib", "pinocchio", "example_robot_data", "dask",
         "distributed")  # fmt: skip
#: The layers checked for import cycles: the whole package.
CHECKED = tuple(sorted(p.name for p in PACKAGE.iterdir()
                       if p.suffix == ".py" or (p / "__init__.py").exists()))  # fmt: skip


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def imports(path: Path, in_functions: bool | None = None) -> set[str]:
    """Absolute names of everything ``path`` imports (``from a import b``: ``a.b`` if that is a
    module of the package, else ``a``), leaving out ``if TYPE_CHECKING:`` blocks (never run);
    ``in_functions`` True: only the imports inside a function's body, False: only the others."""
    name = module_name(path)
    package = (name if path.name == "__init__.py" else name.rpartition(".")[0]).split(".")
    found: set[str] = set()
    tree = ast.parse(path.read_text())
    typing_only = {id(inner) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
                   for stmt in node.body for inner in ast.walk(stmt)}  # fmt: skip
    nested = {id(inner) for node in ast.walk(tree)
              if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
              for inner in ast.walk(node)}  # fmt: skip
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if in_functions is not None and (id(node) in nested) != in_functions:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            target = ".".join([*base, node.module] if node.module else base)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if is_module(sub) else target)
    return found


def modules_under(sub: str) -> list[Path]:
    path = PACKAGE / sub
    return [path] if path.is_file() else sorted(path.rglob("*.py"))


def test_kernels_import_only_numpy_errors_and_themselves():
    stdlib = set(sys.stdlib_module_names)
    for path in modules_under("kernels"):
        eager = imports(path, in_functions=False)
        for name in imports(path):
            top = name.split(".")[0]
            allowed = (
                top in stdlib
                or top == "numpy"
                or name == "hqp_compare.errors"
                or name.startswith("hqp_compare.kernels")
                or (top == "numba" and name not in eager)
            )
            assert allowed, f"{module_name(path)} imports {name}"


def test_the_solver_layer_knows_nothing_of_strategies():
    for path in modules_under("qp"):
        for name in imports(path):
            if name.startswith("hqp_compare."):
                layer = name.split(".")[1]
                # linalg: the package's numpy linear-algebra leaf (no strategy, no state)
                assert layer in ("errors", "kernels", "linalg", "qp"), (
                    f"{module_name(path)} imports {name}"
                )


def test_no_import_cycles():
    paths = [p for sub in CHECKED for p in modules_under(sub)]
    graph = {module_name(p): imports(p) for p in paths}
    done: set[str] = set()

    def visit(name: str, trail: list[str]) -> None:
        if name in trail:
            raise AssertionError(
                "import cycle: " + " -> ".join([*trail[trail.index(name) :], name])
            )
        if name in done or name not in graph:
            return
        for dep in graph[name]:
            visit(dep, [*trail, name])
        done.add(name)

    for name in graph:
        visit(name, [])


def test_importing_the_package_loads_neither_numba_nor_a_solver():
    code = ("import sys, hqp_compare, hqp_compare.strategies; "
            "print(' '.join({m.partition('.')[0] for m in sys.modules}))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)  # fmt: skip
    loaded = set(out.stdout.split()) & set(HEAVY)
    assert not loaded, f"import hqp_compare loads {sorted(loaded)}"
