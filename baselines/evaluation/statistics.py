"""Interval estimates and paired tests of the evaluation reports.

* **Estimates.** The mean and the interquartile mean (IQM: the mean of the middle 50 % of the
  values, ``scipy.stats.trim_mean(x, 0.25)``) with percentile 95 % confidence intervals from a
  *stratified* bootstrap: each stratum (a scenario, a map) is resampled with replacement at its
  own size, the resamples are pooled, and the statistic is taken over the pool (Agarwal et al.
  2021, the protocol of ``rliable``). All resamples are drawn at once as an index matrix, so an
  estimate costs one vectorised reduction.
* **Paired differences.** ``policy − reference`` on the same (scenario, seed) keys: the same
  seed gives both policies the same start, goals and workers. The mean difference gets a
  stratified bootstrap CI and a two-sided paired sign-flip permutation test (all 2^n sign
  patterns up to n = 12 pairs, else Monte Carlo with the (b + 1) / (m + 1) correction, which
  keeps the test valid).
* **Multiplicity.** A report makes a family of comparisons; Holm's step-down correction over the
  family bounds the probability of any false "significant" at ``alpha``. Every verdict states
  the correction and the family size.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats as sps

#: Bootstrap resamples, permutation draws, confidence level and family-wise error rate.
N_RESAMPLES = 2000
N_PERMUTATIONS = 10_000
CONFIDENCE = 0.95
ALPHA = 0.05
#: Paired sets up to this size are tested by exact enumeration of the 2^n sign flips.
EXACT_PAIRS = 12


def iqm(values: ArrayLike, axis: int = -1) -> NDArray[np.float64] | float:
    """Interquartile mean: the mean after trimming 25 % of the values at each end."""
    return sps.trim_mean(np.asarray(values, dtype=np.float64), 0.25, axis=axis)


def _mean(values: ArrayLike, axis: int = -1) -> NDArray[np.float64] | float:
    return np.mean(np.asarray(values, dtype=np.float64), axis=axis)


STATISTICS: dict[str, Callable[..., NDArray[np.float64] | float]] = {"mean": _mean, "iqm": iqm}


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its bootstrap confidence interval.

    Attributes:
        point: the statistic over all values.
        low: lower end of the interval (NaN with fewer than two values).
        high: upper end of the interval.
        n: number of finite values.
    """

    point: float
    low: float
    high: float
    n: int

    def text(self, signed: bool = False) -> str:
        """``"1.23 [0.9, 1.5]"`` (``"+1.23 ..."`` when ``signed``), ``"–"`` without values."""
        if self.n == 0:
            return "–"
        fmt = "+.3g" if signed else ".3g"
        if not math.isfinite(self.low):
            return f"{self.point:{fmt}}"
        return f"{self.point:{fmt}} [{self.low:{fmt}}, {self.high:{fmt}}]"

    def as_dict(self) -> dict[str, float]:
        """JSON-ready form."""
        return {"point": self.point, "low": self.low, "high": self.high, "n": self.n}


def _finite(values: ArrayLike) -> NDArray[np.float64]:
    v = np.asarray(values, dtype=np.float64).ravel()
    return v[np.isfinite(v)]


def stratified_bootstrap(
    strata: Sequence[ArrayLike],
    statistic: str = "mean",
    *,
    n_resamples: int = N_RESAMPLES,
    confidence: float = CONFIDENCE,
    rng: np.random.Generator | int | None = 0,
) -> Estimate:
    """The statistic of the pooled strata with a stratified percentile bootstrap interval.

    Args:
        strata: one array of values per stratum (non-finite values are dropped).
        statistic: ``"mean"`` or ``"iqm"``.
        n_resamples: bootstrap resamples.
        confidence: interval coverage.
        rng: a generator or a seed (the default makes reports reproducible).

    Returns:
        The :class:`Estimate`.

    Raises:
        ValueError: for an unknown statistic or a confidence outside (0, 1).
    """
    if statistic not in STATISTICS:
        raise ValueError(f"statistic {statistic!r} is not one of {sorted(STATISTICS)}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    fn = STATISTICS[statistic]
    parts = [a for a in (_finite(s) for s in strata) if a.size]
    n = sum(a.size for a in parts)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    point = float(fn(np.concatenate(parts)))
    if n < 2:
        return Estimate(point, math.nan, math.nan, n)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    pooled = np.concatenate(
        [a[gen.integers(0, a.size, size=(n_resamples, a.size))] for a in parts], axis=1
    )
    q = 50.0 * (1.0 - confidence)
    low, high = np.percentile(fn(pooled, axis=1), [q, 100.0 - q])
    return Estimate(point, float(low), float(high), n)


def paired_permutation_p(
    differences: ArrayLike,
    *,
    n_permutations: int = N_PERMUTATIONS,
    rng: np.random.Generator | int | None = 0,
) -> float:
    """Two-sided p-value of a mean paired difference under random sign flips.

    Under the null hypothesis the two policies' results on a key are exchangeable, so each
    difference is as likely to carry either sign. Up to :data:`EXACT_PAIRS` pairs the 2^n flips
    are enumerated; beyond, ``n_permutations`` random flips give p = (b + 1) / (m + 1).

    Args:
        differences: the paired differences (non-finite ones are dropped).
        n_permutations: Monte Carlo draws for large n.
        rng: a generator or a seed.

    Returns:
        The p-value; NaN without differences, 1 when all are zero.
    """
    d = _finite(differences)
    if d.size == 0:
        return math.nan
    observed = abs(float(d.mean()))
    if observed == 0.0:
        return 1.0
    tol = 1e-12 * max(1.0, observed)
    # elementwise products, not a matrix product: no BLAS threads for a few thousand flips
    if d.size <= EXACT_PAIRS:
        bits = (np.arange(1 << d.size)[:, None] >> np.arange(d.size)) & 1
        signs = 1.0 - 2.0 * bits  # every one of the 2^n sign patterns
        return float(np.mean(np.abs((signs * d).sum(axis=1)) / d.size >= observed - tol))
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    signs = 1.0 - 2.0 * gen.integers(0, 2, size=(n_permutations, d.size))
    hits = int(np.count_nonzero(np.abs((signs * d).sum(axis=1)) / d.size >= observed - tol))
    return (hits + 1) / (n_permutations + 1)


def holm(p_values: ArrayLike) -> NDArray[np.float64]:
    """Holm-Bonferroni adjusted p-values (NaN entries are not part of the family)."""
    p = np.asarray(p_values, dtype=np.float64).ravel()
    out = np.full(p.shape, np.nan)
    idx = np.nonzero(np.isfinite(p))[0]
    m = idx.size
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    adjusted = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out[order] = np.minimum(adjusted, 1.0)
    return out


# ---------------------------------------------------------------------------- comparison families
#: Per-episode values: (scenario, policy) -> metric -> seed -> value (report.episode_means).
EpisodeMeans = Mapping[tuple[str, str], Mapping[str, Mapping[int, float]]]


@dataclass(frozen=True)
class Comparison:
    """One paired comparison a report makes.

    Attributes:
        metric: a summary metric name (``report.metric_names()``).
        policy: the policy label tested.
        reference: the label it is compared with.
        scenarios: the scenarios pooled into it (one stratum each).
        direction: the sign of ``policy − reference`` a claim expects (−1 lower, +1 higher,
            0 no expectation); it decides the verdict, not the (two-sided) test.
    """

    metric: str
    policy: str
    reference: str
    scenarios: tuple[str, ...]
    direction: int = 0


@dataclass(frozen=True)
class ComparisonResult:
    """A tested comparison within its family.

    Attributes:
        comparison: what was compared.
        difference: the mean paired difference with its stratified bootstrap CI.
        p_value: the unadjusted two-sided permutation p-value.
        p_holm: the Holm-adjusted p-value over the family.
        family_size: the number of comparisons in the family.
        alpha: the family-wise error rate.
    """

    comparison: Comparison
    difference: Estimate
    p_value: float
    p_holm: float
    family_size: int
    alpha: float = ALPHA

    @property
    def significant(self) -> bool:
        """Whether the difference is significant after Holm's correction."""
        return math.isfinite(self.p_holm) and self.p_holm <= self.alpha

    @property
    def verdict(self) -> str:
        """``supported``, ``contradicted`` (significant the other way) or ``not significant``."""
        if not self.significant:
            return "not significant"
        if self.comparison.direction == 0:
            return "significant"
        sign = 1 if self.difference.point > 0 else -1
        return "supported" if sign == self.comparison.direction else "contradicted"

    def text(self) -> str:
        """The difference and the test, with the correction stated."""
        c = self.comparison
        head = (
            f"{c.policy} − {c.reference} = {self.difference.text(signed=True)} "
            f"(n = {self.difference.n} pairs)"
        )
        if not math.isfinite(self.p_value):
            return f"{head}; not tested (no paired episodes)"
        where = f"after Holm over {self.family_size} comparisons"
        word = "significant" if self.significant else "not significant"
        return f"{head}; {word} {where}, p = {self.p_holm:.2g} (unadjusted {self.p_value:.2g})"


def paired_differences(means: EpisodeMeans, comparison: Comparison) -> list[NDArray[np.float64]]:
    """One array of ``policy − reference`` per scenario, over the seeds both have finite."""
    out = []
    for sc in comparison.scenarios:
        a = means.get((sc, comparison.policy), {}).get(comparison.metric, {})
        b = means.get((sc, comparison.reference), {}).get(comparison.metric, {})
        keys = sorted(k for k in set(a) & set(b) if math.isfinite(a[k]) and math.isfinite(b[k]))
        out.append(np.asarray([a[k] - b[k] for k in keys], dtype=np.float64))
    return out


def compare_family(
    means: EpisodeMeans,
    comparisons: Sequence[Comparison],
    *,
    alpha: float = ALPHA,
    n_resamples: int = N_RESAMPLES,
    n_permutations: int = N_PERMUTATIONS,
    seed: int = 0,
) -> list[ComparisonResult]:
    """Tests every comparison of a report and corrects over the family (Holm).

    Args:
        means: per-episode values (``report.episode_means`` of the results rows).
        comparisons: the family, in report order.
        alpha: family-wise error rate.
        n_resamples: bootstrap resamples per interval.
        n_permutations: Monte Carlo sign flips per test (beyond exact enumeration).
        seed: seed of the resampling (a report is reproducible).

    Returns:
        One :class:`ComparisonResult` per comparison, in order. Comparisons without paired
        episodes get a NaN p-value and do not count in the family.
    """
    rng = np.random.default_rng(seed)
    estimates, p_values = [], []
    for c in comparisons:
        strata = paired_differences(means, c)
        estimates.append(stratified_bootstrap(strata, n_resamples=n_resamples, rng=rng))
        p_values.append(
            paired_permutation_p(np.concatenate(strata), n_permutations=n_permutations, rng=rng)
        )
    adjusted = holm(p_values)
    k = int(np.count_nonzero(np.isfinite(p_values)))
    return [
        ComparisonResult(c, e, float(p), float(q), k, alpha)
        for c, e, p, q in zip(comparisons, estimates, p_values, adjusted, strict=True)
    ]
