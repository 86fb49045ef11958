import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
# Each pytest-xdist worker keeps its own numba cache: numba writes its on-disk cache without a
# lock, and two workers compiling the same kernels at once (a fresh clone) can leave cache
# files that crash a process loading them (a caller's code linked against the other's callee).
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault(
        "NUMBA_CACHE_DIR", str(ROOT / ".numba_cache" / os.environ["PYTEST_XDIST_WORKER"])
    )


def load_script(name: str) -> ModuleType:
    """Imports ``scripts/<name>.py`` (the scripts are not a package) as module ``name``."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses resolve their module by name
    spec.loader.exec_module(mod)
    return mod
