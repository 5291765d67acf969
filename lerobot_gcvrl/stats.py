"""The statistics every result uses, defined once: the Wilson score interval of a success rate over episodes (policy
cards, the README), the Student-t mean and 95 % CI over seeds (Fig. 3, learning curves, tables) and the chi-square
survival function (the dispersion test of a run's evals). Plain numpy and math: scipy is not a dependency."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054  # two-sided 95 % normal quantile

# Two-sided 95 % Student-t critical values by degrees of freedom (n seeds - 1); the normal 1.96 beyond 30.
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        15: 2.131, 20: 2.086, 30: 2.042}


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score 95 % interval of a binomial proportion (what the README's results use)."""
    if n <= 0:
        raise ValueError("n must be >= 1")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def t95(dof: int) -> float:
    if dof < 1:
        return float("nan")
    keys = [k for k in sorted(_T95) if k <= dof]
    return _T95[keys[-1]] if dof <= 30 else 1.96


def half_width95(values: np.ndarray) -> np.ndarray:
    """Student-t 95 % confidence half-width of the mean over axis 0 (the seeds; at least two)."""
    n = len(values)
    return t95(n - 1) * values.std(0, ddof=1) / np.sqrt(n)


def mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and Student-t 95 % half-width over seeds (nan half-width for one seed)."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return float(v.mean()), float("nan")
    return float(v.mean()), float(half_width95(v))


def mean_ci95(curves: list[dict[int, float]]) -> tuple[list[int], list[float], list[float]]:
    """Mean and 95 % confidence half-width (Student t over seeds) at the steps every seed evaluated."""
    steps = sorted(set.intersection(*(set(c) for c in curves)))
    values = np.array([[c[s] for s in steps] for c in curves], dtype=float)  # (seeds, steps)
    mean = values.mean(0)
    half = half_width95(values) if len(curves) > 1 else np.zeros_like(mean)
    return steps, mean.tolist(), half.tolist()


def chi2_sf(x: float, dof: int) -> float:
    """P(X >= x) for a chi-square with dof degrees of freedom: the regularized upper incomplete gamma Q(dof/2, x/2)
    (series below a + 1, continued fraction above; Numerical Recipes' gammq)."""
    a, x = dof / 2.0, x / 2.0
    if x <= 0:
        return 1.0
    gln = math.lgamma(a)
    if x < a + 1:
        term = total = 1.0 / a
        for n in range(1, 500):
            term *= x / (a + n)
            total += term
            if abs(term) < abs(total) * 1e-12:
                break
        return max(0.0, 1.0 - total * math.exp(-x + a * math.log(x) - gln))
    b, c, d = x + 1 - a, 1e300, 1 / (x + 1 - a)
    h = d
    for i in range(1, 500):
        an = -i * (i - a)
        b += 2
        d = an * d + b
        d = 1e-300 if abs(d) < 1e-300 else d
        c = b + an / c
        c = 1e-300 if abs(c) < 1e-300 else c
        d = 1 / d
        h *= d * c
        if abs(d * c - 1) < 1e-12:
            break
    return math.exp(-x + a * math.log(x) - gln) * h
