"""Resuming a training run: what may change, which checkpoint to load, and the learning curve.

``--resume`` continues a run folder. Only run-control keys (:data:`FREE_KEYS`: the budget, the
process and thread counts, the device, logging cadence) may differ from the folder's
``config.yaml``. A changed PPO hyper-parameter is refused unless ``--allow-changed-ppo`` asks to
apply it to the loaded model; a changed env, agent, seed, ``n_envs`` or network is always
refused (start a new run). The newest checkpoint that loads is used: a damaged one is skipped
with a warning. Learning-curve rows from after the resume point (written before a kill, by a
model that is now lost) are dropped, so ``eval.csv`` never repeats a timestep.
"""

from __future__ import annotations

import csv
import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from acodwa_env.errors import CheckpointError, ConfigError

FREE_KEYS = frozenset(
    {"total_timesteps", "output", "progress_bar", "num_cpus", "vec_backend", "torch_threads",
     "device", "description", "checkpoint_every", "eval", "name"}
)  # fmt: skip
"""Top-level keys of the training config that a resume may change."""

FIXED_PPO_KEYS = frozenset({"policy_kwargs", "n_steps", "use_sde"})
"""PPO keys that shape the network or the rollout buffer: never changed on resume."""

_CKPT = re.compile(r"ckpt_(\d+)\.zip$")


def _flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, Mapping):
            out |= _flatten(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v
    return out


def changed_keys(saved: Mapping[str, Any], new: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:
    """Dotted keys whose values differ, outside :data:`FREE_KEYS`: key -> (saved, new)."""
    a, b = _flatten(saved), _flatten(new)
    return {
        k: (a.get(k), b.get(k))
        for k in sorted(set(a) | set(b))
        if k.split(".")[0] not in FREE_KEYS and a.get(k) != b.get(k)
    }


def check_resume_changes(
    saved: Mapping[str, Any], new: Mapping[str, Any], *, allow_ppo: bool
) -> dict[str, Any]:
    """Refuses a resume that changes the run; returns the PPO values to apply to the model.

    Args:
        saved: the folder's ``config.yaml``.
        new: the config of this invocation.
        allow_ppo: apply changed PPO hyper-parameters (``--allow-changed-ppo``).

    Returns:
        PPO keyword arguments to set on the loaded model (empty unless ``allow_ppo``).

    Raises:
        ConfigError: naming every changed key with its old and new value.
    """
    changed = changed_keys(saved, new)
    if not changed:
        return {}
    tunable = {
        k: v for k, v in changed.items() if k.startswith("ppo.") and k.split(".")[1] not in
        FIXED_PPO_KEYS
    }  # fmt: skip
    fixed = {k: v for k, v in changed.items() if k not in tunable}
    listing = "; ".join(f"{k}: {old!r} -> {cur!r}" for k, (old, cur) in changed.items())
    if fixed:
        raise ConfigError(
            f"--resume: the run was trained with other settings ({listing}); "
            f"{', '.join(fixed)} cannot change in a run: start a new run (another --output)"
        )
    if not allow_ppo:
        raise ConfigError(
            f"--resume: PPO hyper-parameters differ from the run's config.yaml ({listing}); "
            "pass --allow-changed-ppo to continue with the new values, or drop the overrides"
        )
    return {k.split(".", 1)[1]: cur for k, (_, cur) in tunable.items()}


def checkpoints_newest_first(folder: Path, preferred: str | None) -> list[Path]:
    """The run's checkpoints, ``preferred`` (state.json's) first, then by step, newest first."""
    found = sorted(
        (p for p in (folder / "checkpoints").glob("ckpt_*.zip") if _CKPT.search(p.name)),
        key=lambda p: int(_CKPT.search(p.name).group(1)),  # type: ignore[union-attr]
        reverse=True,
    )
    if preferred is not None:
        first = folder / preferred
        found = [first] + [p for p in found if p != first]
    return found


def load_latest_intact(folder: Path, preferred: str | None, load: Any) -> tuple[Any, Path]:
    """Loads the newest checkpoint that loads; warns about each damaged one skipped.

    Args:
        folder: the run folder.
        preferred: state.json's ``last_checkpoint`` (relative to ``folder``), tried first.
        load: ``path -> model`` (``PPO.load`` with the run's device and changes).

    Returns:
        The model and the checkpoint it came from.

    Raises:
        CheckpointError: when no checkpoint loads.
    """
    tried = []
    for path in checkpoints_newest_first(folder, preferred):
        try:
            model = load(path)
        except Exception as exc:  # any damage: SB3 raises zip, pickle and torch errors
            tried.append(f"{path.name} ({type(exc).__name__}: {exc})")
            warnings.warn(
                f"--resume: checkpoint {path} cannot be loaded ({type(exc).__name__}: {exc}); "
                "trying the previous one",
                stacklevel=2,
            )
            continue
        return model, path
    raise CheckpointError(
        f"--resume: no checkpoint in {folder / 'checkpoints'} can be loaded"
        + (f" ({'; '.join(tried)})" if tried else " (none saved yet)")
        + "; pass --overwrite to start over"
    )


def trim_learning_curve(folder: Path, timesteps: int) -> int:
    """Drops ``eval.csv`` rows after ``timesteps`` (atomically); returns how many."""
    path = folder / "eval.csv"
    if not path.is_file():
        return 0
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        fields = reader.fieldnames or []
        rows = list(reader)
    try:
        keep = [r for r in rows if int(r["timesteps"]) <= timesteps]
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"{path} is damaged ({exc}); delete it to start a new learning curve"
        ) from None
    if len(keep) == len(rows):
        return 0
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(keep)
    os.replace(tmp, path)
    return len(rows) - len(keep)
