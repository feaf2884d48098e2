"""The package's shape, recomputed from the source: every import (also inside functions) of
every module of ``cobot_envs``, ``agents`` and ``baselines``, parsed with :mod:`ast`.

* no import cycle among package modules (Tarjan's strongly connected components);
* layers point down only: ``baselines -> agents -> cobot_envs``;
* no ``_private`` name imported from another module (``from m import _x`` or ``m._x``);
* only ``cobot_envs/world/`` imports pybullet;
* no non-test file over 450 lines.

The same functions print the figures: ``python tests/test_layers.py``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cobot_envs", "agents", "baselines")
LAYER = {"cobot_envs": 0, "agents": 1, "baselines": 2}
MAX_LINES = 450


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the three packages."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = module_files()


def _resolve(name: str) -> str | None:
    """The package module ``name`` lands in (its longest prefix that is a module)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def _base(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    pkg = module.split(".") if MODULES[module].name == "__init__.py" else module.split(".")[:-1]
    pkg = pkg[:len(pkg) - node.level + 1]
    return ".".join(pkg + ([node.module] if node.module else []))


def imports(module: str) -> list[tuple[str, int]]:
    """``(imported name, line)`` of every import statement of ``module``, at any depth.

    ``import a.b`` gives ``a.b``; ``from a import b`` gives ``a.b`` (the caller resolves it
    to the submodule ``a.b`` if there is one, else to ``a``).
    """
    tree = ast.parse(MODULES[module].read_text(), str(MODULES[module]))
    out: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _base(module, node)
            out += [(f"{base}.{a.name}" if base else a.name, node.lineno) for a in node.names]
    return out


def graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (self-imports of a package's own names dropped)."""
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for m in MODULES:
        for name, _ in imports(m):
            target = _resolve(name)
            if target is not None and target != m:
                edges[m].add(target)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    comp.append(top)
                    if top == node:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def upward_imports(edges: dict[str, set[str]]) -> list[str]:
    """``a -> b`` where ``b``'s package is a higher layer than ``a``'s."""
    return sorted(f"{a} -> {b}" for a, targets in edges.items() for b in targets
                  if LAYER[b.split(".")[0]] > LAYER[a.split(".")[0]])


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_imports() -> list[str]:
    """``_private`` names a module takes from another: ``from m import _x`` and ``m._x``
    (``m`` a name bound to an imported package module)."""
    bad: list[str] = []
    for m, path in MODULES.items():
        tree = ast.parse(path.read_text())
        bound: set[str] = set()  # local names of imported package modules
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                base = _base(m, node)
                for a in node.names:
                    full = f"{base}.{a.name}" if base else a.name
                    if full in MODULES:
                        bound.add(a.asname or a.name)
                    elif _private(a.name) and _resolve(base) not in (None, m):
                        bad.append(f"{m}:{node.lineno} imports {a.name} from {base}")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in MODULES and a.asname:
                        bound.add(a.asname)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in bound and _private(node.attr)):
                bad.append(f"{m}:{node.lineno} reads {node.value.id}.{node.attr}")
    return sorted(set(bad))


def pybullet_importers() -> list[str]:
    """Modules outside ``cobot_envs.world`` that import pybullet (or pybullet_data ...)."""
    return sorted({m for m in MODULES for name, _ in imports(m)
                   if name.split(".")[0].startswith("pybullet")
                   and not (m == "cobot_envs.world" or m.startswith("cobot_envs.world."))})


def long_files() -> list[str]:
    """Package files over MAX_LINES lines."""
    out = []
    for path in MODULES.values():
        n = len(path.read_text().splitlines())
        if n > MAX_LINES:
            out.append(f"{path.relative_to(ROOT)} ({n} lines)")
    return sorted(out)


def test_the_parser_sees_function_level_imports() -> None:
    # registry's env_class imports the parallel env inside a function
    assert "cobot_envs.envs.parallel.CobotParallelEnv" in [n for n, _ in imports("cobot_envs.registry")]
    assert "cobot_envs.envs.parallel" in graph()["cobot_envs.registry"]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles() -> None:
    assert cycles(graph()) == []


def test_layers_point_down() -> None:
    assert upward_imports(graph()) == []


def test_no_private_names_across_modules() -> None:
    assert private_imports() == []


def test_only_the_world_imports_pybullet() -> None:
    assert pybullet_importers() == []


def test_no_file_over_450_lines() -> None:
    assert long_files() == []


if __name__ == "__main__":
    g = graph()
    report = {"modules": len(MODULES), "import edges": sum(map(len, g.values())),
              "cycles": cycles(g), "upward imports": upward_imports(g),
              "private imports": private_imports(), "pybullet outside world": pybullet_importers(),
              f"files over {MAX_LINES} lines": long_files()}
    for key, val in report.items():
        print(f"{key}: {len(val) if isinstance(val, list) else val}")
        if isinstance(val, list):
            for v in val:
                print(f"    {v}")
    sys.exit(0)
