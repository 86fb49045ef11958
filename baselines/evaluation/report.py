"""Run-folder metadata and the summary: mean and IQM with 95 % CIs, paired differences.

Statistics are over episodes (seeds): each metric is first averaged over the robots of an
episode (the normalised contact rates are ratios of sums over them), then the episode values give
the mean and the IQM with stratified bootstrap 95 % CIs, the median and the IQR
(:mod:`baselines.evaluation.statistics`). Paired differences subtract the baseline policy's
episode value on the same seed; each gets a permutation test, Holm-corrected over the summary.
Everything is recomputed from ``results.csv``, so the summary can always be rebuilt.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import math
import os
import platform
import subprocess
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock, Timeout

from acodwa_env.metrics import turn_definition
from baselines.evaluation import statistics as st
from baselines.evaluation.experiment import EvaluationError, digest
from baselines.evaluation.recorder import (
    KEY_COLUMNS,
    TIMING_COLUMNS,
    ResultsStore,
    read_csv_rows,
)

#: (summary name, CSV column, successes only, description)
SUMMARY_METRICS: tuple[tuple[str, str, bool, str], ...] = (
    ("success", "success", False, "success rate"),
    ("collision_free_success", "collision_free_success", False, "collision-free success rate"),
    ("timeout", "timeout", False, "timeout rate"),
    ("collisions_total", "collisions_total", False, "contact events per robot, all kinds"),
    ("collisions_robot", "collisions_robot", False, "robot-robot events per robot"),
    ("collisions_static", "collisions_static", False, "robot-shelf/wall events per robot"),
    ("collisions_obstacle", "collisions_obstacle", False, "robot-worker/cart events per robot"),
    ("contact_time", "contact_time", False, "contact time, s"),
    ("deadlock_time", "deadlock_time", False, "deadlock time (< 0.2 m progress in 5 s), s"),
    ("near_misses", "near_misses", False, "near misses per robot"),
    ("path_length", "path_length", True, "executed path length (successes), m"),
    ("path_ratio", "path_ratio", True, "L / L* (successes)"),
    ("spl", "spl", False, "SPL, success x L* / max(L, L*)"),
    ("barn_score", "barn_score", False, "BARN score, success x OT / clip(T, 2 OT, 8 OT)"),
    ("turns", "turns", True, "trajectory turns (successes)"),
    ("in_place_rotations", "in_place_rotations", True, "in-place rotations (successes)"),
    ("heading_change", "heading_change", True, "total heading change (successes), rad"),
    ("heading_reversals", "heading_reversals", True, "heading reversals (successes)"),
    ("plan_length", "plan_length", False, "global plan length, m"),
    ("plan_turns", "plan_turns", False, "global plan grid turns"),
    ("time_to_goal", "time_to_goal", False, "time to goal, failures censored at T_max, s"),
    ("time_to_goal_success", "time_to_goal", True, "time to goal over successes, s"),
    ("tasks_completed", "tasks_completed", False, "tasks completed per robot"),
    ("throughput_per_min", "fleet_throughput_per_min", False, "fleet throughput, tasks/min"),
    ("convergence_iter", "convergence_iter", False, "convergence iteration"),
    ("stagnation_iter", "stagnation_iter", False, "stagnation iteration (W = 50)"),
    ("n_replans", "n_replans", False, "global replans per robot"),
    ("plan_time_ms", "plan_time_ms", False, "global planning time, ms"),
    ("step_time_mean_ms", "step_time_mean_ms", False, "local step time mean, ms"),
    ("step_time_p95_ms", "step_time_p95_ms", False, "local step time p95, ms"),
)

#: Normalised contact rates, per episode as a ratio of sums over its robots:
#: (summary name, numerator column, exposure column, unit, description).
SUMMARY_RATIOS: tuple[tuple[str, str, str, float, str], ...] = (
    ("events_per_task", "collisions_total", "tasks_completed", 1.0,
     "contact events per task completed"),
    ("robot_events_per_task", "collisions_robot", "tasks_completed", 1.0,
     "robot-robot events per task completed"),
    ("events_per_100m", "collisions_total", "path_length_total", 100.0,
     "contact events per 100 m driven"),
    ("events_per_robot_hour", "collisions_total", "robot_time", 3600.0,
     "contact events per robot-hour"),
)  # fmt: skip


def metric_names() -> list[str]:
    """Every summary metric, in display order (the ratios after the contact counts)."""
    names = [n for n, *_ in SUMMARY_METRICS]
    at = names.index("contact_time")
    return names[:at] + [n for n, *_ in SUMMARY_RATIOS] + names[at:]


def _num(s: str | None) -> float:
    if s is None or s == "":
        return math.nan
    try:
        return float(s)
    except ValueError:
        return math.nan


def canonical_rows(rows: Iterable[Mapping[str, str]]) -> list[tuple[tuple[str, str], ...]]:
    """Rows sorted by key without the wall-clock columns: equal for equal results."""
    keep = [
        sorted((k, v) for k, v in r.items() if k not in TIMING_COLUMNS and k != "error")
        for r in rows
    ]

    def sort_key(r: list[tuple[str, str]]) -> tuple[Any, ...]:
        d = dict(r)
        return tuple(int(d[k]) if k == "seed" else d[k] for k in KEY_COLUMNS)

    return [tuple(r) for r in sorted(keep, key=sort_key)]


def describe(
    values: Sequence[float], rng: np.random.Generator | int | None = 0
) -> dict[str, float]:
    """Mean and IQM with stratified bootstrap 95 % CIs, median, IQR and n of the finite values.

    Keys: ``mean``, ``mean_low``, ``mean_high``, ``iqm``, ``iqm_low``, ``iqm_high``, ``median``,
    ``iqr``, ``n`` (:mod:`baselines.evaluation.statistics`; one stratum).
    """
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
    mean = st.stratified_bootstrap([v], "mean", rng=rng)
    mid = st.stratified_bootstrap([v], "iqm", rng=rng)
    q1, med, q3 = np.percentile(v, [25, 50, 75]) if v.size else (math.nan,) * 3
    return {
        "mean": mean.point, "mean_low": mean.low, "mean_high": mean.high,
        "iqm": mid.point, "iqm_low": mid.low, "iqm_high": mid.high,
        "median": float(med), "iqr": float(q3 - q1), "n": int(v.size),
    }  # fmt: skip


def episode_means(rows: Iterable[Mapping[str, str]]) -> dict[tuple[str, str], dict[str, dict]]:
    """(scenario, policy) -> metric -> seed -> mean over the episode's robots.

    The normalised rates (:data:`SUMMARY_RATIOS`) are ratios of sums over the episode's robots
    (Σ events / Σ tasks, ...), NaN when the exposure sums to zero.
    """
    acc: dict[tuple[str, str], dict[str, dict[int, list[Any]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    for r in rows:
        group = acc[(r["scenario"], r["policy"])]
        seed = int(r["seed"])
        ok = _num(r.get("success")) == 1.0
        for name, col, only_success, _ in SUMMARY_METRICS:
            if only_success and not ok:
                continue
            group[name][seed].append(_num(r.get(col)))
        group["_errors"][seed].append(1.0 if r.get("status") == "error" else 0.0)
        for name, num, den, _, _ in SUMMARY_RATIOS:
            pair = (_num(r.get(num)), _num(r.get(den)))
            if all(math.isfinite(x) for x in pair):
                group[name][seed].append(pair)
    ratios = {name: unit for name, _, _, unit, _ in SUMMARY_RATIOS}
    out: dict[tuple[str, str], dict[str, dict]] = {}
    for g, metrics in acc.items():
        out[g] = {}
        for name, per_seed in metrics.items():
            means: dict[int, float] = {}
            for seed, vals in per_seed.items():
                if name in ratios:
                    total, exposure = (
                        (float(sum(x)) for x in zip(*vals, strict=True)) if vals else (0.0, 0.0)
                    )
                    means[seed] = total * ratios[name] / exposure if exposure > 0 else math.nan
                    continue
                finite = [x for x in vals if math.isfinite(x)]
                means[seed] = float(np.mean(finite)) if finite else math.nan
            out[g][name] = means
    return out


def _ordered(keys: Iterable[tuple[str, str]], scenarios: Sequence[str], policies: Sequence[str]):
    def rank(name: str, order: Sequence[str]) -> tuple[int, str]:
        return (order.index(name) if name in order else len(order), name)

    return sorted(keys, key=lambda k: (rank(k[0], scenarios), rank(k[1], policies)))


def summarize(
    rows: Sequence[Mapping[str, str]],
    baseline: str,
    scenarios: Sequence[str] = (),
    policies: Sequence[str] = (),
) -> dict[str, Any]:
    """The summary numbers of a results table (see the module docstring).

    Args:
        rows: the CSV rows.
        baseline: the policy label of the paired differences.
        scenarios: display order of the scenarios (others follow alphabetically).
        policies: display order of the policies (the baseline first by default).

    Returns:
        ``{"baseline", "table": {scenario: {policy: {metric: stats}}}, "paired": {scenario:
        {policy: {metric: difference}}}, "family_size"}``. A difference holds the mean paired
        difference with its bootstrap CI (``mean``, ``low``, ``high``, ``n``), the permutation
        p-value ``p`` and ``p_holm``, Holm-adjusted over every paired difference of the summary.
    """
    means = episode_means(rows)
    policies = list(policies) or [baseline]
    order = _ordered(means, scenarios, policies)
    names = metric_names()
    table: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for sc, pol in order:
        metrics = means[(sc, pol)]
        entry: dict[str, Any] = {n: describe(list(metrics.get(n, {}).values())) for n in names}
        entry["episodes"] = len(metrics["_errors"])
        entry["errors"] = int(sum(v > 0 for v in metrics["_errors"].values()))
        table[sc][pol] = entry
    family = [
        st.Comparison(n, pol, baseline, (sc,))
        for sc, pol in order
        if pol != baseline and (sc, baseline) in means
        for n in names
    ]
    paired: dict[str, dict[str, dict[str, Any]]] = defaultdict(lambda: defaultdict(dict))
    results = st.compare_family(means, family)
    for res in results:
        c, d = res.comparison, res.difference
        paired[c.scenarios[0]][c.policy][c.metric] = {
            "mean": d.point, "low": d.low, "high": d.high, "n": d.n,
            "p": res.p_value, "p_holm": res.p_holm,
        }  # fmt: skip
    return {
        "baseline": baseline,
        "table": dict(table),
        "paired": {sc: dict(v) for sc, v in paired.items()},
        "family_size": results[0].family_size if results else 0,
    }


def _cell(d: Mapping[str, float], key: str = "mean") -> str:
    est = st.Estimate(d[key], d[f"{key}_low"], d[f"{key}_high"], int(d["n"]))
    return est.text()


def _paired_cell(d: Mapping[str, float]) -> str:
    text = st.Estimate(d["mean"], d["low"], d["high"], int(d["n"])).text(signed=True)
    significant = math.isfinite(d["p_holm"]) and d["p_holm"] <= st.ALPHA
    return f"**{text}**" if significant else text


def metric_description(name: str) -> str:
    """The summary's description of a metric name."""
    rows = [(n, desc) for n, *_, desc in SUMMARY_METRICS + SUMMARY_RATIOS]
    return next(desc for n, desc in rows if n == name)


def provenance_line(meta: Mapping[str, Any] | None) -> str:
    """Which code made a run: commit, dirty flag and source digest (from its metadata)."""
    if not meta:
        return "Code: unknown (no metadata.json)."
    git = meta.get("git", {})
    commit = git.get("commit") or "unknown"
    dirty = {True: ", uncommitted changes", False: "", None: ", dirty state unknown"}
    digest = meta.get("code", {}).get("digest", "unknown")
    return f"Code: commit {commit}{dirty[git.get('dirty')]}; source digest {digest}."


def summary_markdown(
    summary: Mapping[str, Any], title: str, meta: Mapping[str, Any] | None = None
) -> str:
    """Markdown tables: per scenario, metrics x policies, then paired differences."""
    lines = [
        f"# {title}", "", provenance_line(meta), "",
        "Cells: mean [95 % CI]; IQM [95 % CI], over episodes (robots averaged per episode; "
        "percentile intervals of a stratified bootstrap, "
        f"{st.N_RESAMPLES} resamples).", "", turn_definition(), "",
    ]  # fmt: skip
    names = metric_names()
    for sc, pols in summary["table"].items():
        pnames = list(pols)
        lines += [f"## {sc}", "", "| metric | " + " | ".join(pnames) + " |"]
        lines.append("|---" * (len(pnames) + 1) + "|")
        lines.append("| episodes (errors) | " + " | ".join(
            f"{pols[p]['episodes']} ({pols[p]['errors']})" for p in pnames) + " |")  # fmt: skip
        for name in names:
            if all(pols[p][name]["n"] == 0 for p in pnames):
                continue
            cells = " | ".join(
                f"{_cell(pols[p][name])}; {_cell(pols[p][name], 'iqm')}" for p in pnames
            )
            lines.append(f"| {metric_description(name)} | {cells} |")
        lines.append("")
        conv = [p for p in pnames if pols[p]["convergence_iter"]["n"]]
        if conv:
            lines += ["Convergence iteration, median [IQR]: " + ", ".join(
                f"{p} {pols[p]['convergence_iter']['median']:.0f} "
                f"[{pols[p]['convergence_iter']['iqr']:.0f}]" for p in conv), ""]  # fmt: skip
        pair = summary["paired"].get(sc)
        if pair:
            others = list(pair)
            lines += [
                f"Paired differences against {summary['baseline']} (same seeds), mean "
                "[95 % CI]; **bold**: significant (paired sign-flip permutation test) after Holm "
                f"over all {summary['family_size']} paired differences of this summary at "
                f"alpha = {st.ALPHA}.", "",
            ]  # fmt: skip
            lines.append(
                "| metric | " + " | ".join(f"{p} − {summary['baseline']}" for p in others) + " |"
            )
            lines.append("|---" * (len(others) + 1) + "|")
            for name in names:
                if all(pair[p][name]["n"] == 0 for p in others):
                    continue
                lines.append(f"| {metric_description(name)} | " + " | ".join(
                    _paired_cell(pair[p][name]) for p in others) + " |")  # fmt: skip
            lines.append("")
    return "\n".join(lines)


def write_summary(
    folder: str | Path,
    baseline: str,
    title: str,
    scenarios: Sequence[str] = (),
    policies: Sequence[str] = (),
) -> dict[str, Any]:
    """Recomputes the summary from ``results.csv`` and writes summary.json and summary.md."""
    folder = Path(folder)
    summary = summarize(read_csv_rows(folder / "results.csv"), baseline, scenarios, policies)
    meta = _read_metadata(folder / "metadata.json", repair=True)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
    (folder / "summary.md").write_text(summary_markdown(summary, title, meta) + "\n")
    record_outputs(folder, folder / "summary.json", folder / "summary.md")
    return summary


# ---------------------------------------------------------------------------- metadata
def package_versions() -> dict[str, str | None]:
    """Versions of the packages that shape results."""
    out: dict[str, str | None] = {}
    for p in ("acodwa_env", "numpy", "scipy", "pymunk", "pettingzoo", "gymnasium", "pydantic",
              "numba", "matplotlib", "torch", "stable-baselines3", "ray"):  # fmt: skip
        try:
            out[p] = importlib_metadata.version(p)
        except importlib_metadata.PackageNotFoundError:
            out[p] = None
    return out


def git_state(cwd: str | Path | None = None) -> dict[str, Any]:
    """Commit hash and dirty flag of the working tree (None outside git)."""

    def run(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    status = run("status", "--porcelain")
    return {
        "commit": run("rev-parse", "HEAD"),
        "dirty": bool(status) if status is not None else None,
    }


#: The packages whose source decides results: a run records their digest (``metadata.code``).
CODE_PACKAGES = ("acodwa_env", "baselines", "agents")
_CACHE_SUFFIXES = (".pyc", ".nbi", ".nbc")


def source_digest(packages: Sequence[str] = CODE_PACKAGES) -> dict[str, Any]:
    """SHA-256 digests of the files of the packages that shape results.

    Every file under each package's folder counts (path and bytes; ``__pycache__`` and numba
    caches skipped), so an edit, a new module or a new checkpoint changes the digest whether or
    not it is committed.

    Returns:
        ``{"digest": <all packages>, "packages": {name: <digest or "missing">}}``.
    """
    out: dict[str, str] = {}
    for name in packages:
        spec = importlib.util.find_spec(name)
        roots = list(spec.submodule_search_locations or []) if spec else []
        if not roots:
            out[name] = "missing"
            continue
        root = Path(roots[0])
        h = hashlib.sha256()
        files = sorted(
            f for f in root.rglob("*")
            if f.is_file() and "__pycache__" not in f.parts and f.suffix not in _CACHE_SUFFIXES
        )  # fmt: skip
        for f in files:
            h.update(f.relative_to(root).as_posix().encode() + b"\0")
            h.update(hashlib.sha256(f.read_bytes()).digest())
        out[name] = h.hexdigest()[:16]
    return {"digest": digest(out), "packages": out}


def code_changes(meta: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """Packages whose source differs between a run folder's runs and ``current``.

    Every run of the folder is checked (``metadata.code`` and each ``runs[i].code``); a folder
    made before digests were recorded reports ``"unknown (no source digest)"``.
    """
    found = [meta.get("code")] + [r.get("code") for r in meta.get("runs", [])]
    recorded: list[Mapping[str, Any]] = [c for c in found if c is not None]
    if not recorded:
        return ["unknown (no source digest)"]
    changed = {
        name
        for code in recorded
        for name, h in current["packages"].items()
        if code.get("packages", {}).get(name) != h
    }
    return [n for n in current["packages"] if n in changed]


def machine_info() -> dict[str, Any]:
    """Hardware and interpreter (docs/algorithms.md §4.6 asks to record the hardware)."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "hostname": platform.node(),
    }


def new_metadata(
    snapshot: Mapping[str, Any],
    definitions: Mapping[str, Any],
    code: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The metadata of a run folder: config snapshot, definitions hashes, code, environment."""
    return {
        "config": snapshot,
        "definitions": definitions,
        "versions": package_versions(),
        "git": git_state(Path(__file__).resolve().parent),
        "code": dict(code) if code is not None else source_digest(),
        "machine": machine_info(),
        "runs": [],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def definition_conflicts(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Names whose scenario or policy definitions differ between two metadata definitions."""
    bad = []
    if old.get("env_entry_point") != new.get("env_entry_point"):
        bad.append(
            f"env_entry_point ({old.get('env_entry_point')} vs {new.get('env_entry_point')})"
        )
    for kind in ("scenarios", "policies"):
        for name, h in new.get(kind, {}).items():
            if name in old.get(kind, {}) and old[kind][name] != h:
                bad.append(f"{kind}.{name}")
    return bad


# ---------------------------------------------------------------------------- run folders
RESULT_FILES = ("results.csv", "results.index.jsonl", "metadata.json")
SUMMARY_FILES = ("summary.json", "summary.md")
OUTPUT_FILES = (*RESULT_FILES, *SUMMARY_FILES)
OUTPUT_DIRS = ("trajectories", "plots", "video")
MANIFEST = "outputs.manifest"
"""Files this tool wrote in a run folder, one relative path a line (what --overwrite deletes)."""
LOCK_FILE = ".acodwa-evaluate.lock"


@contextlib.contextmanager
def locked_run_folder(folder: Path) -> Iterator[None]:
    """Holds an OS lock on the run folder (``filelock``) while a run writes to it.

    Raises:
        EvaluationError: when another run holds the lock, or the folder cannot be written.
    """
    lock = FileLock(folder / LOCK_FILE, timeout=0)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock.acquire()
    except Timeout:
        raise EvaluationError(
            f"{folder} is in use by another run (it holds {folder / LOCK_FILE}); wait for it "
            "to finish or choose another --output"
        ) from None
    except OSError as exc:
        raise EvaluationError(
            f"output folder {folder} cannot be written ({exc.strerror or exc}); choose another "
            "--output or fix its permissions"
        ) from None
    try:
        yield
    finally:
        lock.release()


def recorded_outputs(folder: Path) -> set[str]:
    """The relative paths in the folder's manifest."""
    path = folder / MANIFEST
    if not path.is_file():
        return set()
    return {line for line in path.read_text(encoding="utf-8").splitlines() if line}


def record_outputs(folder: Path, *paths: Path) -> None:
    """Adds files this tool wrote to the folder's manifest."""
    known = recorded_outputs(folder)
    new = [os.path.relpath(p, folder) for p in paths]
    new = [r for r in dict.fromkeys(new) if r not in known]
    if new:
        with open(folder / MANIFEST, "a", encoding="utf-8") as f:
            f.write("".join(r + "\n" for r in new))


def _adopt_legacy_summaries(folder: Path) -> None:
    # a run folder from before the manifest: its summaries were written by this tool
    if not (folder / MANIFEST).exists() and (folder / "metadata.json").exists():
        record_outputs(folder, *(folder / n for n in SUMMARY_FILES if (folder / n).exists()))


def clear_outputs(folder: Path) -> None:
    """Deletes the results and every file of the manifest (nothing a user put there)."""
    _adopt_legacy_summaries(folder)
    for name in RESULT_FILES:
        (folder / name).unlink(missing_ok=True)
    for rel in recorded_outputs(folder):
        path = folder / rel
        if ".." not in Path(rel).parts and not Path(rel).is_absolute():
            path.unlink(missing_ok=True)
    for name in OUTPUT_DIRS:
        with contextlib.suppress(OSError):  # kept when a user's file is still in it
            (folder / name).rmdir()
    (folder / MANIFEST).unlink(missing_ok=True)


def check_foreign_summaries(folder: Path) -> None:
    """Refuses a run that would replace a summary this tool did not write."""
    _adopt_legacy_summaries(folder)
    known = recorded_outputs(folder)
    for name in SUMMARY_FILES:
        if (folder / name).exists() and name not in known:
            raise EvaluationError(
                f"{folder / name} was not written by this tool and a run would replace it; "
                "move it away or choose another --output"
            )


def write_json_atomic(path: Path, obj: Any) -> None:
    """Writes JSON through a temporary file and ``os.replace``: a kill leaves old or new, whole."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(json.dumps(obj, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _read_metadata(path: Path, *, repair: bool = False) -> dict[str, Any] | None:
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        if repair:
            # The results carry their own checksums (results.index.jsonl); a damaged metadata
            # file is rebuilt from the experiment as given now.
            return None
        raise EvaluationError(
            f"{path} is not valid JSON ({exc}); pass --resume --repair to rebuild it from the "
            "experiment, or --overwrite to start over"
        ) from None


def open_run_folder(
    store: ResultsStore,
    definitions: Mapping[str, Any],
    snapshot: Mapping[str, Any],
    *,
    resume: bool,
    overwrite: bool,
    repair: bool,
    code: Mapping[str, Any] | None = None,
    allow_code_change: bool = False,
) -> tuple[dict[str, Any], set[tuple[str, str, int]]]:
    """Checks a run folder before any episode runs and writes its metadata.

    Args:
        store: the folder's results file.
        definitions: env entry point and per-scenario / per-policy definition hashes.
        snapshot: the experiment as run (stored under ``config``).
        resume: continue existing results.
        overwrite: delete this tool's outputs first.
        repair: cut a damaged results file back to its last verified episode.
        code: the current :func:`source_digest` (computed when None).
        allow_code_change: resume results that other code made (their rows would mix code).

    Returns:
        The metadata and the keys already done.

    Raises:
        EvaluationError: for results of a different config, results made by other code
            (without ``allow_code_change``), or existing results without ``resume``;
            ResultsCorruptError for a damaged results file.
    """
    code = source_digest() if code is None else code
    folder = store.folder
    if overwrite:
        clear_outputs(folder)
    check_foreign_summaries(folder)
    meta_path = folder / "metadata.json"
    meta = _read_metadata(meta_path, repair=repair and resume)
    rebuilt = meta is None and meta_path.exists()
    if meta is not None:
        conflicts = definition_conflicts(meta.get("definitions", {}), definitions)
        if conflicts:
            raise EvaluationError(
                f"{folder} holds results of a different config (changed: {', '.join(conflicts)}); "
                "choose another --output or pass --overwrite"
            )
    elif store.exists() and not rebuilt:
        raise EvaluationError(f"{folder} holds results without metadata.json; pass --overwrite")
    if store.exists():
        if not resume:
            raise EvaluationError(
                f"{folder} already holds results; pass --resume to continue them "
                "or --overwrite to start over"
            )
        entries = store.verify(repair=repair)
        changed = code_changes(meta, code) if meta is not None else []
        if any(e.get("code") != code["digest"] for e in entries) and not changed:
            changed = ["the source digest of stored episodes"]
        if changed and not allow_code_change:
            raise EvaluationError(
                f"{folder} holds results made by other code (changed: {', '.join(changed)}); "
                "a resumed run would mix rows of two code versions. Pass --allow-code-change "
                "to continue anyway (the metadata records both), or --overwrite to start over"
            )
        done = store.done_keys(entries)
    else:
        store.reset()
        record_outputs(folder, store.csv_path, store.index_path)
        done = set()
    if meta is None:
        meta = new_metadata(snapshot, definitions, code)
    else:
        for kind in ("scenarios", "policies"):
            meta["definitions"].setdefault(kind, {}).update(definitions[kind])
        meta["config"] = dict(snapshot)
    write_json_atomic(meta_path, meta)
    record_outputs(folder, meta_path)
    return meta, done
