"""The experiment configuration: scenarios x policies x seeds, validated before anything runs.

An experiment YAML (``configs/experiments/*.yaml``)::

    name: quick
    scenarios:
      single:                       # name -> env config (path or inline mapping) + overrides
        env: configs/env/paper_single.yaml
        overrides: {max_cycles: 400}
    policies:                       # registry name, "module:attr", or "ppo:<checkpoint>"
      - aco_dwa
      - {spec: dwa, label: dwa_slow, params: {v_max: 1.0}}
    seeds: {count: 5, base: 0}      # or an explicit list [0, 1, 2]; a scenario may set its own
    baseline: aco_dwa               # paired differences are taken against this label
    output: results/quick

Unknown keys are errors and every error names its key. Relative env paths resolve against the
current directory, then against the experiment file's folder and its parents.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, field_validator

from acodwa_env.config import (
    EnvConfig,
    FrozenConfig,
    format_validation_error,
    load_config,
    read_yaml_mapping,
)
from acodwa_env.errors import AcodwaError, CheckpointError, ConfigError
from baselines import registry


class EvaluationError(AcodwaError, RuntimeError):
    """An evaluation run that cannot start or continue (bad output folder, missing backend)."""


class ResultsCorruptError(EvaluationError):
    """A results file whose contents do not match its index (truncated, edited, interrupted)."""


class SeedRange(FrozenConfig):
    """Seeds base, base+1, ..., base+count-1."""

    count: int = Field(ge=1, le=100_000, description="number of seeds")
    base: int = Field(0, ge=0, description="first seed")


class ScenarioSpec(FrozenConfig):
    """One scenario: an env config, overrides on top of it, and optionally its own seeds."""

    env: str | dict[str, Any] = Field(description="env config YAML path or an inline mapping")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="dotted overrides, e.g. {n_robots: 8}"
    )
    seeds: list[int] | SeedRange | None = Field(
        None,
        description="this scenario's seeds (default: the experiment's); with random tasks "
        "each seed is another start-goal pair",
    )


class PolicySpec(FrozenConfig):
    """One policy: how to build it and the label its results carry."""

    spec: str = Field(description="registry name, 'module:attr', or 'ppo:<checkpoint path>'")
    label: str | None = Field(None, description="results label (default: the spec)")
    params: dict[str, Any] = Field(default_factory=dict, description="constructor overrides")

    @property
    def name(self) -> str:
        """The label results are stored under."""
        return self.label or self.spec


class VideoSpec(FrozenConfig):
    """Which episode to render into a video after the sweep."""

    scenario: str | None = Field(None, description="scenario name (default: the last one)")
    policy: str | None = Field(None, description="policy label (default: the baseline)")
    seed: int | None = Field(None, description="seed (default: the first)")
    fps: int = Field(10, ge=1, le=120, description="frames per second")
    max_frames: int = Field(600, ge=1, le=100_000, description="frame limit")
    format: str = Field("gif", pattern="^(gif|mp4)$", description="gif or mp4")


class ExperimentConfig(FrozenConfig):
    """A complete evaluation experiment."""

    name: str = Field("experiment", description="experiment name")
    scenarios: dict[str, ScenarioSpec] = Field(min_length=1, description="name -> scenario")
    policies: list[PolicySpec] = Field(min_length=1, description="policies to compare")
    seeds: list[int] | SeedRange = Field(description="seed list or {count, base}")
    episodes: int | None = Field(None, ge=1, description="use only the first N seeds")
    baseline: str = Field("aco_dwa", description="label that paired differences compare against")
    output: str = Field("results/experiment", description="run folder")
    env_entry_point: str = Field(
        "acodwa_env.env:WarehouseEnv", description="'module:attr' that builds the env"
    )
    workers: int = Field(1, ge=1, le=512, description="parallel episodes (local backend)")
    trajectory_seeds: int = Field(1, ge=0, description="seeds whose poses are kept for plots")
    plots: bool = Field(True, description="draw the plots after the sweep")
    video: VideoSpec | None = Field(None, description="render one episode to a video")

    @field_validator("policies", mode="before")
    @classmethod
    def _strings_are_specs(cls, v: Any) -> Any:
        if isinstance(v, list):
            return [{"spec": p} if isinstance(p, str) else p for p in v]
        return v

    @field_validator("policies")
    @classmethod
    def _unique_labels(cls, v: list[PolicySpec]) -> list[PolicySpec]:
        names = [p.name for p in v]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"policy labels {dup} repeat; give each a distinct 'label'")
        return v

    def seed_list(self, scenario: str | None = None) -> list[int]:
        """The seeds to run, after ``episodes``: ``scenario``'s own if it sets any."""
        seeds_spec = self.seeds
        own = self.scenarios[scenario].seeds if scenario is not None else None
        if own is not None:
            seeds_spec = own
        where = f"scenarios.{scenario}.seeds" if seeds_spec is not self.seeds else "seeds"
        if isinstance(seeds_spec, SeedRange):
            n = self.episodes or seeds_spec.count
            if where != "seeds":  # a scenario's own range is only ever cut
                n = min(n, seeds_spec.count)
            return [seeds_spec.base + i for i in range(n)]
        seeds = list(seeds_spec)
        if self.episodes is not None:
            if self.episodes > len(seeds) and where == "seeds":
                raise ConfigError(
                    f"episodes={self.episodes} but seeds lists only {len(seeds)}; "
                    "list more seeds or use seeds: {count: N}"
                )
            seeds = seeds[: self.episodes]
        if len(set(seeds)) != len(seeds):
            raise ConfigError(f"{where} {seeds} repeat a value; each seed runs once per policy")
        return seeds


def load_experiment(
    source: str | Path | Mapping[str, Any], overrides: Mapping[str, Any] | None = None
) -> tuple[ExperimentConfig, Path | None]:
    """Loads and validates an experiment.

    Args:
        source: a YAML path or a mapping.
        overrides: top-level keys replaced after loading (``{"episodes": 2}``).

    Returns:
        The config and the file it came from (None for a mapping).

    Raises:
        ConfigError: for a missing file, bad YAML or an invalid key (named in the message).
    """
    path: Path | None = None
    where = ""
    if isinstance(source, Mapping):
        data = dict(source)
    else:
        path = Path(source)
        where = f" {path}"
        data = read_yaml_mapping(path, "experiment file")
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    try:
        return ExperimentConfig.model_validate(data), path
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, where, "experiment")) from None


def resolve_env_path(env: str, experiment_file: Path | None) -> Path:
    """Finds an env YAML: as given, then beside the experiment file and in its parents."""
    p = Path(env)
    candidates = [p]
    if experiment_file is not None and not p.is_absolute():
        base = experiment_file.resolve().parent
        candidates += [d / p for d in (base, *base.parents)]
    for c in candidates:
        if c.is_file():
            return c
    raise ConfigError(
        f"scenario env config {env!r} not found (looked in {[str(c) for c in candidates[:4]]})"
    )


def scenario_configs(
    exp: ExperimentConfig, experiment_file: Path | None = None
) -> dict[str, EnvConfig]:
    """Loads every scenario's env config (errors name the scenario)."""
    out: dict[str, EnvConfig] = {}
    for name, sc in exp.scenarios.items():
        src: Any = sc.env if isinstance(sc.env, dict) else resolve_env_path(sc.env, experiment_file)
        try:
            out[name] = load_config(src, sc.overrides)
        except ConfigError as exc:
            raise ConfigError(f"scenarios.{name}: {exc}") from None
    return out


def digest(obj: Any) -> str:
    """Stable SHA-256 of a JSON-serialisable object (sorted keys)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------- policy specs
def _build_checkpoint(scheme: str, path: str, params: Mapping[str, Any]) -> Any:
    if not (os.path.isfile(path) and os.access(path, os.R_OK)):
        raise CheckpointError(f"{scheme.upper()} checkpoint {path!r} is missing or unreadable")
    cls = registry.resolve(registry.CHECKPOINT_SCHEMES[scheme])
    if hasattr(cls, "load"):
        return cls.load(path, **params)
    return cls(path, **params)


def build_policy(spec: str, params: Mapping[str, Any] | None = None) -> Any:
    """Builds one policy from a spec.

    Args:
        spec: a ``baselines.registry`` name, a ``"module:attr"`` callable, or
            ``"<scheme>:<checkpoint path>"`` for a scheme of ``registry.CHECKPOINT_SCHEMES``
            (``"ppo:agents/checkpoints/ppo_small.zip"`` loads ``agents.ppo:PPOPolicy``).
        params: keyword overrides passed to the constructor.

    Returns:
        An object with ``reset`` and ``act``.

    Raises:
        ConfigError: for an unknown name or a spec that does not build a policy.
        CheckpointError: for a missing or unreadable checkpoint.
    """
    params = dict(params or {})
    scheme, _, rest = spec.partition(":")
    if rest and scheme in registry.CHECKPOINT_SCHEMES:
        policy = _build_checkpoint(scheme, rest, params)
    elif ":" in spec:
        factory = registry.resolve(spec)
        if not callable(factory):
            raise ConfigError(f"policy entry point {spec!r} is not callable")
        policy = factory(**params)
    else:
        try:
            policy = registry.make_policy(spec, **params)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"policy {spec!r} with params {params}: {exc}") from exc
    if not (callable(getattr(policy, "reset", None)) and callable(getattr(policy, "act", None))):
        raise ConfigError(f"policy spec {spec!r} built {type(policy).__name__}, not a Policy")
    return policy


def policy_factory(spec: PolicySpec) -> Callable[[], Any]:
    """A zero-argument callable that builds a fresh instance of ``spec``."""
    return lambda: build_policy(spec.spec, spec.params)


def parse_policy_list(items: Sequence[str], exp: ExperimentConfig) -> list[PolicySpec]:
    """Selects policies by label, or adds new specs (``--policies aco,ppo:run/model.zip``)."""
    by_label = {p.name: p for p in exp.policies}
    return [by_label.get(s) or PolicySpec(spec=s) for s in items]
