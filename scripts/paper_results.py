"""Writes docs/results.md from a run of configs/experiments/paper.yaml, beside the paper's figures.

Usage::

    python scripts/paper_results.py results/paper [--out docs/results.md] [--allow-stale]
        [--generalization results/generalization]

Every number comes from the run folder's ``results.csv`` (through
:func:`baselines.evaluation.report.episode_means`); the paper's figures are quoted from its
results section (docs/algorithms.md §0). The verdicts are generated from paired tests with Holm's
correction over every comparison the report makes (:mod:`baselines.evaluation.statistics`);
nothing is typed in by hand.

The run must have been made by the code of this checkout: the source digests of ``acodwa_env``,
``baselines`` and ``agents`` recorded in its ``metadata.json`` are compared with the current
ones, and a mismatch is refused (exit status 2) unless ``--allow-stale`` is given, which marks
the title.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acodwa_env.metrics import turn_definition
from baselines.evaluation import report as rep
from baselines.evaluation import statistics as st
from baselines.evaluation.experiment import EvaluationError
from baselines.evaluation.recorder import read_csv_rows

PAPER = {
    "aco_dwa": {"path_length": "42 m", "plan_turns": "10", "convergence_iter": "413"},
    "aco": {"plan_turns": "9", "convergence_iter": "726"},
    "ga": {"plan_turns": "16", "convergence_iter": "755"},
}
POLICIES = ("aco_dwa", "aco_dwa_fixed", "aco", "ga", "dwa", "astar_dwa", "random")
SINGLE = ("corner", "random")
HANDLING = ("handling4", "handling8", "handling16")


@dataclass(frozen=True)
class Claim:
    """A statement the report tests, with the comparisons that decide it.

    Attributes:
        text: the statement (the paper's claim, or a question the paper leaves open).
        comparisons: the paired comparisons; their ``direction`` is what the statement expects.
    """

    text: str
    comparisons: tuple[st.Comparison, ...]


def _family(
    metrics: Sequence[str], policy: str, refs: Sequence[str], scenarios: Sequence[str], sign: int
) -> tuple[st.Comparison, ...]:
    return tuple(
        st.Comparison(m, policy, ref, (sc,), sign)
        for m in metrics
        for ref in refs
        for sc in scenarios
    )


CLAIMS = (
    Claim(
        "ACO-DWA has fewer robot-robot collisions than ACO and GA (the paper: significantly)",
        _family(
            ("collisions_robot", "robot_events_per_task"), "aco_dwa", ("aco", "ga"), HANDLING, -1
        ),
    ),
    Claim(
        "the adapted weights cause the improvement: ACO-DWA has fewer contacts than the same "
        "stack with fixed weights",
        _family(
            ("collisions_total", "events_per_task"), "aco_dwa", ("aco_dwa_fixed",), HANDLING, -1
        ),
    ),
    Claim(
        "ACO-DWA makes fewer turns than GA (the paper: 10 against 16)",
        _family(("turns", "plan_turns"), "aco_dwa", ("ga",), SINGLE, -1),
    ),
    Claim(
        "(not in the paper) the paper's additions beat plain A* + DWA on robot-robot contacts",
        _family(
            ("collisions_robot", "robot_events_per_task"), "aco_dwa", ("astar_dwa",), HANDLING, -1
        ),
    ),
    Claim(
        "(not in the paper) learned weights (ppo_dwa) have fewer contacts than fixed ones",
        _family(
            ("collisions_total", "events_per_task"), "ppo_dwa", ("aco_dwa_fixed",), HANDLING, -1
        ),
    ),
    Claim(
        "(not in the paper) a PPO local controller on the ACO path (aco_ppo) has fewer "
        "contact events per task than ACO-DWA and completes more tasks (16 robots)",
        _family(("events_per_task",), "aco_ppo", ("aco_dwa",), ("handling16",), -1)
        + _family(("tasks_completed",), "aco_ppo", ("aco_dwa",), ("handling16",), 1),
    ),
)
TURN_METRICS = {"turns", "plan_turns", "in_place_rotations", "heading_change"}


def _values(means: Mapping, scenario: str, policy: str, metric: str) -> list[float]:
    vals = means.get((scenario, policy), {}).get(metric, {}).values()
    return [v for v in vals if np.isfinite(v)]


def _med_iqr(v: list[float]) -> str:
    if not v:
        return "-"
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return f"{med:.3g} [{q1:.3g}, {q3:.3g}]"


def _mean_ci(v: list[float]) -> str:
    return st.stratified_bootstrap([v]).text().replace("–", "-")


def _iqm_ci(v: list[float]) -> str:
    return st.stratified_bootstrap([v], "iqm").text().replace("–", "-")


def evaluate_claims(
    means: Mapping, claims: Sequence[Claim] = CLAIMS, **kwargs: Any
) -> list[tuple[Claim, list[st.ComparisonResult]]]:
    """Tests every comparison of every claim as one family (Holm over all of them).

    Args:
        means: ``report.episode_means`` of the results rows.
        claims: the claims.
        **kwargs: passed to :func:`baselines.evaluation.statistics.compare_family`.

    Returns:
        Each claim with the results of its comparisons. Comparisons whose scenarios or policies
        the run lacks are left out of the family.
    """

    def in_run(x: st.Comparison) -> bool:
        return all((sc, p) in means for sc in x.scenarios for p in (x.policy, x.reference))

    kept = [(c, [x for x in c.comparisons if in_run(x)]) for c in claims]
    flat = [x for _, comps in kept for x in comps]
    results = iter(st.compare_family(means, flat, **kwargs))
    return [(c, [next(results) for _ in comps]) for c, comps in kept if comps]


def claim_verdict(results: Sequence[st.ComparisonResult]) -> str:
    """The verdict of a claim, from the corrected tests of its comparisons."""
    tested = [r for r in results if r.difference.n]
    if not tested:
        return "**not tested** (no paired episodes)"
    k = tested[0].family_size
    by = {v: [r for r in tested if r.verdict == v] for v in ("supported", "contradicted")}
    n_sup, n_con, n = len(by["supported"]), len(by["contradicted"]), len(tested)
    where = f"significant after Holm over {k} comparisons at alpha = {tested[0].alpha}"
    if n_con:
        return f"**contradicted** in {n_con} of {n} comparisons ({where}); supported in {n_sup}"
    if n_sup == n:
        return f"**supported** in all {n} comparisons ({where})"
    if n_sup:
        return f"**partly supported**: {n_sup} of {n} comparisons ({where}); the rest not"
    return f"**not shown**: none of {n} comparisons {where}"


def _comparison_line(r: st.ComparisonResult) -> str:
    c = r.comparison
    line = f"  - {c.metric}, {', '.join(c.scenarios)}: {r.text()}"
    return line + (" ‡" if c.metric in TURN_METRICS else "")


def single_table(
    means: Mapping, s: str, policies: Sequence[str], title: str, paper: Mapping = {}
) -> list[str]:
    """The markdown table of a one-robot scenario (with the paper's figures where given)."""
    out = [
        "", f"## {title}", "",
        "| policy | success | SPL | BARN score | path length, m (paper) | L / L* | "
        "plan grid turns ‡ (paper) | trajectory turns ‡ | convergence iteration of 800 "
        "(paper) | time to goal, s | shelf/wall events | deadlock time, s | global plan ms | "
        "local step ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for p in policies:
        if (s, p) not in means:
            continue
        ref_of = paper.get(p, {})

        def cell(metric: str, how=_med_iqr, p: str = p, ref_of=ref_of) -> str:
            txt = how(_values(means, s, p, metric))
            ref = ref_of.get(metric)
            return f"{txt} ({ref})" if ref else txt

        out.append(
            f"| {p} | {cell('success', _mean_ci)} | {cell('spl', _mean_ci)} | "
            f"{cell('barn_score', _mean_ci)} | {cell('path_length')} | "
            f"{cell('path_ratio')} | {cell('plan_turns')} | {cell('turns')} | "
            f"{cell('convergence_iter')} | {cell('time_to_goal')} | "
            f"{cell('collisions_static', _mean_ci)} | "
            f"{cell('deadlock_time', _mean_ci)} | {cell('plan_time_ms')} | "
            f"{cell('step_time_mean_ms')} |"
        )
    return out


def fleet_table(means: Mapping, scen: str, policies: Sequence[str], title: str) -> list[str]:
    """The markdown table of a multi-robot scenario: raw and normalised contact rates."""
    out = [
        "", f"## {title}", "",
        "| policy | contact events per robot (robot-robot / shelf / worker) | "
        "events per task completed | robot-robot events per task | events per 100 m | "
        "events per robot-hour | deadlock time, s | collision-free success | "
        "tasks per robot, mean; IQM | fleet tasks/min | local step ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for p in policies:
        if (scen, p) not in means:
            continue
        v = lambda m, p=p: _values(means, scen, p, m)  # noqa: E731
        out.append(
            f"| {p} | {_mean_ci(v('collisions_total'))} ({_mean_ci(v('collisions_robot'))} / "
            f"{_mean_ci(v('collisions_static'))} / {_mean_ci(v('collisions_obstacle'))}) | "
            f"{_mean_ci(v('events_per_task'))} | {_mean_ci(v('robot_events_per_task'))} | "
            f"{_mean_ci(v('events_per_100m'))} | {_mean_ci(v('events_per_robot_hour'))} | "
            f"{_mean_ci(v('deadlock_time'))} | {_mean_ci(v('collision_free_success'))} | "
            f"{_mean_ci(v('tasks_completed'))}; {_iqm_ci(v('tasks_completed'))} | "
            f"{_mean_ci(v('throughput_per_min'))} | {_mean_ci(v('step_time_mean_ms'))} |"
        )
    return out


def suite_time(meta: Mapping[str, Any]) -> str:
    """How long the run took: the sum of its (resumed) runs' wall times, with their workers."""
    runs = meta.get("runs", [])
    wall = sum(float(r.get("wall_s", 0.0)) for r in runs)
    workers = sorted({r.get("workers") for r in runs if r.get("workers")})
    cpus = meta.get("machine", {}).get("cpu_count", "?")
    n = sum(int(r.get("episodes_run", 0)) for r in runs)
    return (
        f"Suite wall time: {wall / 60:.1f} min for {n} episodes in {len(runs)} run(s) with "
        f"{'/'.join(map(str, workers)) or '?'} workers on {cpus} CPUs."
    )


def provenance(folder: Path, meta: Mapping[str, Any]) -> tuple[str, list[str]]:
    """The provenance line of the report and the packages whose code differs from HEAD."""
    head = rep.git_state(Path(__file__).resolve().parent)
    changed = rep.code_changes(meta, rep.source_digest())
    dirty = " (uncommitted changes)" if head.get("dirty") else ""
    line = f"{rep.provenance_line(meta)} This checkout: commit {head.get('commit')}{dirty}; " + (
        f"its code differs in {', '.join(changed)}." if changed else "same source digest."
    )
    return line, changed


def load_run(
    folder: Path, *, allow_stale: bool = False
) -> tuple[dict[str, Any], str, list[str], dict]:
    """A run folder's metadata, provenance line, changed packages and episode means.

    Raises:
        EvaluationError: when the folder lacks its results or metadata, or when the run's code
            differs from this checkout's and ``allow_stale`` is not given.
    """
    for name in ("metadata.json", "results.csv"):
        if not (folder / name).is_file():
            raise EvaluationError(f"{folder / name} is missing; is {folder} a run folder?")
    meta = json.loads((folder / "metadata.json").read_text())
    prov, changed = provenance(folder, meta)
    if changed and not allow_stale:
        raise EvaluationError(
            f"{folder} was made by code that differs from this checkout "
            f"({', '.join(changed)}); rerun the experiment at HEAD, or pass --allow-stale to "
            "write a report marked as stale"
        )
    return meta, prov, changed, rep.episode_means(read_csv_rows(folder / "results.csv"))


def ordered_policies(means: Mapping) -> list[str]:
    """The run's policies: the paper's stacks in their order, then the others sorted."""
    policies = [p for p in POLICIES if any(p == q for _, q in means)]
    return policies + sorted({q for _, q in means} - set(policies))


def build(folder: Path, *, allow_stale: bool = False) -> str:
    """The generated part of docs/results.md.

    Raises:
        EvaluationError: when the folder lacks its results or metadata, or when the run's code
            differs from this checkout's and ``allow_stale`` is not given.
    """
    meta, prov, changed, means = load_run(folder, allow_stale=allow_stale)
    scenarios = sorted(
        {s for s, _ in means},
        key=lambda s: (s not in SINGLE, SINGLE.index(s) if s in SINGLE else 0,
                       int(re.sub(r"\D", "", s) or 0), s),
    )  # fmt: skip
    policies = ordered_policies(means)
    n_eps = {k: len(v.get("success", {})) for k, v in means.items()}
    stale = f" (STALE: made by other code in {', '.join(changed)})" if changed else ""
    experiment = meta.get("config", {}).get("experiment_file") or "configs/experiments/paper.yaml"
    out = [
        f"# Results: our measurements beside the paper's{stale}",
        "",
        f"Generated by `python scripts/paper_results.py {folder}` from a run of `{experiment}` "
        f"({meta.get('machine', {}).get('cpu_count', '?')} CPUs). "
        f"Episodes per policy and scenario: {min(n_eps.values())}-{max(n_eps.values())}. "
        + suite_time(meta),
        "",
        prov,
        "",
        "Cells are median [IQR], or mean [95 % CI] and IQM [95 % CI] over episodes (each "
        "episode's robots averaged; stratified bootstrap, "
        f"{st.N_RESAMPLES} resamples). Contact rates are per episode, ratios of sums over its "
        "robots.",
    ]
    turn_note = f"‡ {turn_definition()}"
    for s in [x for x in scenarios if x in SINGLE]:
        title = {
            "corner": "Single robot, corner to corner (the paper's Fig. 3 task)",
            "random": "Single robot, random start-goal pairs on the paper site",
        }[s]
        out += single_table(means, s, policies, title, paper=PAPER if s == "corner" else {})
        out += ["", turn_note]
    for scen in [x for x in scenarios if x not in SINGLE]:
        out += fleet_table(
            means, scen, policies, f"{scen}: multi-robot handling with moving workers"
        )
    tested = evaluate_claims(means)
    if tested:
        k = tested[0][1][0].family_size
        out += [
            "", "## Claims, tested", "",
            f"Each claim is decided by paired differences (policy − reference on the same seeds, "
            f"mean [95 % CI]) with a two-sided paired sign-flip permutation test; Holm's "
            f"correction runs over all {k} comparisons of this report (family-wise error rate "
            f"{st.ALPHA}). The verdicts below are generated from these tests.", "",
        ]  # fmt: skip
        for claim, results in tested:
            out += [f"- {claim.text}: {claim_verdict(results)}"]
            out += [_comparison_line(r) for r in results]
        if any(r.comparison.metric in TURN_METRICS for _, rs in tested for r in rs):
            out += ["", turn_note]
    return "\n".join(out) + "\n"


def generalization_claims(scenarios: Sequence[str]) -> tuple[Claim, ...]:
    """The claims the generalization section tests, pooled over its one-robot and fleet rows."""
    single = tuple(sc for sc in scenarios if sc.endswith("_single"))
    fleets = tuple(sc for sc in scenarios if not sc.endswith("_single"))
    refs = ("aco", "ga", "astar_dwa")
    claims = []
    if fleets:
        claims.append(Claim(
            "away from the paper's site, ACO-DWA has fewer robot-robot contacts per task than "
            "the other stacks (pooled over the fleet scenarios)",
            tuple(st.Comparison(m, "aco_dwa", r, fleets, -1)
                  for m in ("robot_events_per_task", "events_per_task") for r in refs),
        ))  # fmt: skip
    if single:
        claims.append(Claim(
            "away from the paper's site, ACO-DWA reaches the goal more often than the other "
            "stacks (pooled over the one-robot scenarios)",
            tuple(st.Comparison("success", "aco_dwa", r, single, 1) for r in refs),
        ))  # fmt: skip
    return tuple(claims)


def build_generalization(folder: Path, *, allow_stale: bool = False) -> str:
    """The generated generalization section of docs/results.md (a run of generalization.yaml).

    Raises:
        EvaluationError: as :func:`build`.
    """
    meta, prov, changed, means = load_run(folder, allow_stale=allow_stale)
    scenarios = sorted({s for s, _ in means}, key=lambda s: (not s.endswith("_single"), s))
    policies = ordered_policies(means)
    n_eps = {k: len(v.get("success", {})) for k, v in means.items()}
    stale = f" (STALE: made by other code in {', '.join(changed)})" if changed else ""
    out = [
        f"# Generalization: maps nobody tuned on{stale}",
        "",
        f"Generated by `python scripts/paper_results.py ... --generalization {folder}` from a "
        "run of `configs/experiments/generalization.yaml` (evaluation layout and episode seeds "
        f"only). Episodes per policy and scenario: {min(n_eps.values())}-{max(n_eps.values())}. "
        + suite_time(meta),
        "",
        prov,
    ]
    for sc in scenarios:
        if sc.endswith("_single"):
            out += single_table(means, sc, policies, f"{sc}: one robot, random pairs")
        else:
            out += fleet_table(means, sc, policies, f"{sc}: handling fleet with workers")
    tested = evaluate_claims(means, generalization_claims(scenarios))
    if tested:
        k = tested[0][1][0].family_size
        out += [
            "", "## Claims on unseen maps, tested", "",
            f"Paired differences pooled over the scenarios named (stratified by scenario); "
            f"Holm's correction over the {k} comparisons of this section (family-wise error "
            f"rate {st.ALPHA}).", "",
        ]  # fmt: skip
        for claim, results in tested:
            out += [f"- {claim.text}: {claim_verdict(results)}"]
            out += [_comparison_line(r) for r in results]
    out += ["", f"‡ {turn_definition()}"]
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write here (default: print)")
    ap.add_argument(
        "--allow-stale",
        action="store_true",
        help="report a run made by code that differs from this checkout (marked in the title)",
    )
    ap.add_argument(
        "--generalization",
        type=Path,
        default=None,
        metavar="FOLDER",
        help="also report a run of configs/experiments/generalization.yaml from FOLDER",
    )
    args = ap.parse_args(argv)
    try:
        text = build(args.folder, allow_stale=args.allow_stale)
        if args.generalization:
            text += "\n" + build_generalization(args.generalization, allow_stale=args.allow_stale)
    except EvaluationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        marker = "<!-- generated tables end -->"
        tail = ""
        if args.out.exists() and marker in args.out.read_text():
            tail = args.out.read_text().split(marker, 1)[1]
        args.out.write_text(text + "\n" + marker + tail)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
