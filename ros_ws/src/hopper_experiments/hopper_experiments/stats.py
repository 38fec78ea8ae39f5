"""Confidence intervals for results over training seeds and test cases.

A learned schedule's test ATR varies for two reasons: the training seed (which data, which K-means
centres) and the test cases (30 starts are a sample of all starts). :func:`bootstrap_ci` resamples both:
each replicate draws seeds with replacement and, independently, test cases with replacement, the same
cases for every method (so differences stay paired), and takes the mean. The 95% interval is the 2.5 and
97.5 percentiles of the replicates. With 5 seeds the seed level is coarse; the intervals say so by being wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Interval:
    mean: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.mean:.1f} [{self.low:.1f}, {self.high:.1f}]"


def replicate_means(values: np.ndarray, n_boot: int = 4000, seed: int = 0) -> np.ndarray:
    """Bootstrap replicates of the mean of ``values`` (seeds x cases): seeds and cases drawn with replacement,
    independently; the same draws for every array of this shape and ``seed`` (so replicates stay paired)."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    n_seeds, n_cases = values.shape
    rng = np.random.default_rng(seed)
    seeds = rng.integers(0, n_seeds, size=(n_boot, n_seeds))
    cases = rng.integers(0, n_cases, size=(n_boot, n_cases))
    return values[seeds[:, :, None], cases[:, None, :]].mean(axis=(1, 2))


def percentile_interval(mean: float, replicates: np.ndarray, level: float = 0.95, method: str = "linear"
                        ) -> Interval:
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(replicates, [tail, 100 - tail], method=method)
    return Interval(float(mean), float(low), float(high))


def bootstrap_ci(values: np.ndarray, n_boot: int = 4000, level: float = 0.95, seed: int = 0) -> Interval:
    """Mean of ``values`` (seeds x cases; one row for a seed-free method) with a two-level bootstrap CI."""
    return percentile_interval(float(np.mean(values)), replicate_means(values, n_boot, seed), level)


def bootstrap_ratio_ci(numerator: np.ndarray, denominator: np.ndarray, n_boot: int = 4000, level: float = 0.95,
                       seed: int = 0) -> Interval:
    """mean(numerator) / mean(denominator) (both seeds x cases, paired) with a two-level bootstrap CI: each
    replicate draws the same seeds and cases for both. A share of a gain (online's gain over the retune's, on the
    same episodes) is a ratio of two noisy means, and its interval says how far a share of 0.8 is resolved. NaN
    for the ratio if the denominator's mean is not above 0, and for the ends if more than one tail's share of
    replicates is not."""
    numerator, denominator = np.atleast_2d(numerator), np.atleast_2d(denominator)
    if numerator.shape != denominator.shape:
        raise ValueError(f"bootstrap_ratio_ci: shapes differ, {numerator.shape} and {denominator.shape}")
    ratio = float(numerator.mean() / denominator.mean()) if denominator.mean() > 0 else float("nan")
    below = replicate_means(denominator, n_boot, seed)
    ratios = replicate_means(numerator, n_boot, seed) / np.where(below > 0, below, np.nan)
    if np.isnan(ratios).mean() > (1 - level) / 2:  # the denominator is not resolved above 0: no interval
        return Interval(ratio, float("nan"), float("nan"))
    ratios = np.where(np.isnan(ratios), -np.inf, ratios)  # a replicate with no gain to share counts as the lowest
    # order statistics, not interpolation (which would mix an infinite replicate into a finite end)
    interval = percentile_interval(ratio, ratios, level, "inverted_cdf")
    if not np.isfinite(interval.low):  # as many unresolved replicates as the tail holds
        return Interval(ratio, float("nan"), float("nan"))
    return interval


@dataclass(frozen=True)
class PairedComparison:
    """Method minus reference on each test case (averaged over seeds first)."""

    difference: Interval  # mean difference of total reward per episode, with its CI
    wins: int  # cases where the method scored higher
    losses: int
    ties: int
    p_value: float  # Wilcoxon signed-rank test on the per-case differences (two-sided)


def paired_comparison(method: np.ndarray, reference: np.ndarray, seed: int = 0) -> PairedComparison:
    """Compare per-case totals (seeds x cases each; a single row broadcasts over seeds)."""
    from scipy.stats import wilcoxon

    method, reference = np.atleast_2d(method), np.atleast_2d(reference)
    diff = method - reference  # broadcasts a seed-free reference over the method's seeds
    per_case = diff.mean(axis=0)
    tol = 1e-9
    wins, losses = int(np.sum(per_case > tol)), int(np.sum(per_case < -tol))
    nonzero = per_case[np.abs(per_case) > tol]
    p = float(wilcoxon(nonzero).pvalue) if len(nonzero) >= 1 else 1.0
    return PairedComparison(bootstrap_ci(diff, seed=seed), wins, losses, len(per_case) - wins - losses, p)
