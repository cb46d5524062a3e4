"""The decision rules of the experiments: a t-based confidence interval over seeds, Holm's
correction for a family of secondary claims, and the seed count from a power calculation.

Plain math on lists of per-seed values (no SciPy: the Student-t tail comes from the regularised
incomplete beta function, evaluated by its continued fraction).

- :func:`decide`: per-seed paired differences -> mean, SE, the two-sided 95 % t interval (quantile
  at n - 1 degrees of freedom) and a verdict: ``yes`` when the lower bound is above 0, ``no`` when
  the upper bound is below ``margin`` (a pre-registered "no useful gain" bound), else
  ``inconclusive``; fewer than two seeds or no spread at all is ``inconclusive`` (a zero SE says
  the seeds could not differ, not that the effect is certain).
- :func:`two_se_sign`: the exploratory rule of the non-pre-registered tables: the sign of a mean
  beyond two standard errors of it, else ``inconclusive``.
- :func:`holm`: Holm's step-down adjusted p-values for a family of tests.
- :func:`seeds_for_power`: seeds for a paired difference with SD ``sd`` to detect ``effect`` at 80 %
  power, two-sided 5 %: ((1.96 + 0.84) sd / effect)^2 + 2, rounded up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Z_975, Z_80 = 1.959964, 0.841621


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, eps = 1e-300, 1e-15
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        for num in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < eps:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta I_x(a, b) for 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(log_front) * _betacf(b, a, 1.0 - x) / b


def t_sf(t: float, df: int) -> float:
    """P(T > t) for Student's t with ``df`` degrees of freedom."""
    tail = 0.5 * _betainc(df / 2.0, 0.5, df / (df + t * t))
    return tail if t >= 0 else 1.0 - tail


def t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t with ``df`` degrees of freedom (bisection on :func:`t_sf`)."""
    if not 0.0 < p < 1.0 or df < 1:
        raise ValueError(f"t_quantile needs 0 < p < 1 and df >= 1, got p={p}, df={df}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_sf(hi, df) > 1.0 - p:
        hi *= 2.0
    for _ in range(200):
        mid = (lo + hi) / 2.0
        if t_sf(mid, df) > 1.0 - p:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2.0


def decide(values: Sequence[float], margin: float = 0.0, level: float = 0.95) -> dict:
    """The pre-registered rule on per-seed values (e.g. paired % differences, positive = better).

    Returns n, mean, sd, se, the t quantile, the interval ``[low, high]``, the two-sided p-value of
    mean = 0 and the verdict (see the module docstring)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    n = len(v)
    out: dict = {"n": n, "margin": margin, "level": level}
    if n == 0:
        return {
            **out,
            "mean": None,
            "sd": None,
            "se": None,
            "t": None,
            "low": None,
            "high": None,
            "p": None,
            "verdict": "n/a",
        }
    mean = sum(v) / n
    if n < 2:
        return {
            **out,
            "mean": mean,
            "sd": None,
            "se": None,
            "t": None,
            "low": None,
            "high": None,
            "p": None,
            "verdict": "inconclusive",
        }
    sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (n - 1))
    se = sd / math.sqrt(n)
    q = t_quantile(0.5 + level / 2.0, n - 1)
    out.update(mean=mean, sd=sd, se=se, t=q)
    if se == 0.0:  # no spread at all: nothing says how far the mean could be off
        return {**out, "low": None, "high": None, "p": None, "verdict": "inconclusive"}
    low, high = mean - q * se, mean + q * se
    p = min(1.0, 2.0 * t_sf(abs(mean) / se, n - 1))
    verdict = "yes" if low > 0 else "no" if high < margin else "inconclusive"
    return {**out, "low": low, "high": high, "p": p, "verdict": verdict}


def two_se_sign(mean: float | None, se: float | None) -> str:
    """``positive`` if ``mean`` > 2 ``se``, ``negative`` if ``mean`` < -2 ``se``, else ``inconclusive``
    (also without a standard error or with a zero one, e.g. one seed: nothing then says how far the
    mean could be off); ``n/a`` without a finite mean."""
    if mean is None or not math.isfinite(mean):
        return "n/a"
    if se is None or not math.isfinite(se) or se <= 0:
        return "inconclusive"
    if mean > 2 * se:
        return "positive"
    if mean < -2 * se:
        return "negative"
    return "inconclusive"


def holm(pvalues: dict[str, float | None]) -> dict[str, float | None]:
    """Holm's step-down adjusted p-values of a family (None stays None and does not count)."""
    ranked = sorted(((p, k) for k, p in pvalues.items() if p is not None), key=lambda pk: pk[0])
    m = len(ranked)
    adjusted: dict[str, float | None] = {k: None for k, p in pvalues.items() if p is None}
    running = 0.0
    for i, (p, k) in enumerate(ranked):
        running = max(running, min(1.0, (m - i) * p))
        adjusted[k] = running
    return adjusted


def seeds_for_power(sd: float, effect: float, z_alpha: float = Z_975, z_power: float = Z_80) -> int:
    """Seeds for a paired difference of SD ``sd`` to show ``effect`` (same units) at 80 % power."""
    if not sd > 0 or not effect > 0:
        raise ValueError(f"seeds_for_power needs sd > 0 and effect > 0, got sd={sd}, effect={effect}")
    return math.ceil(((z_alpha + z_power) * sd / effect) ** 2 + 2)
