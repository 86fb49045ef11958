"""The layering of docs/architecture.md, enforced over every import statement of the packages.

Function-level (lazy) imports count too: a circle broken only by a lazy import is still a circle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("acodwa_env", "baselines", "agents")
# what each layer may not import (module prefixes)
FORBIDDEN = {
    "acodwa_env": ("baselines", "agents", "torch", "stable_baselines3", "supersuit"),
    # planners predict with acodwa_env.kinematics, never with the simulator's internals
    "baselines": ("agents", "torch", "stable_baselines3", "supersuit", "pymunk", "acodwa_env.sim"),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Absolute names this module imports (``from a import b`` counts as ``a.b`` if a module)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            for alias in node.names:
                sub = f"{mod}.{alias.name}"
                out.add(sub if sub in known else mod)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {n: _imports(n, p, known) for n, p in mods.items()}


def test_layers_import_downwards_only():
    bad = []
    for mod, targets in _graph().items():
        for layer, forbidden in FORBIDDEN.items():
            if mod == layer or mod.startswith(layer + "."):
                bad += [
                    f"{mod} imports {t}"
                    for t in targets
                    if any(t == f or t.startswith(f + ".") for f in forbidden)
                ]
    assert not bad, bad


def _inside(mod: str, target: str) -> bool:
    """``target`` is a package that contains ``mod`` (importing one's own package is no circle)."""
    return mod.startswith(target + ".")


def test_no_import_circles():
    graph = _graph()
    edges = {
        m: {t for t in ts if t in graph and t != m and not _inside(m, t)} for m, ts in graph.items()
    }
    circles: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                circles.append([*stack[stack.index(t) :], t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not circles, circles


def test_the_graph_sees_real_imports():
    """The walker is not vacuous: known edges of the tree are found."""
    graph = _graph()
    assert "acodwa_env.metrics" in graph["baselines.evaluation.recorder"]
    assert "baselines.registry" in graph["baselines.evaluation.experiment"]
    assert "acodwa_env.env.observations" in graph["agents.ppo"]


@pytest.mark.parametrize("lazy", ["cv2", "pygame", "matplotlib", "torch", "baselines", "agents"])
def test_import_acodwa_env_stays_light(lazy):
    code = (
        f"import sys, acodwa_env; env = acodwa_env.parallel_env(); print({lazy!r} in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out
