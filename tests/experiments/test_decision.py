"""The decision rules: t interval over seeds, zero spread, Holm, seeds from a power calculation."""

from __future__ import annotations

import pytest

from lerobot_advcurio.experiments.decision import decide, holm, seeds_for_power, t_quantile


@pytest.mark.parametrize("df, q", [(4, 2.776), (9, 2.262), (19, 2.093), (29, 2.045), (39, 2.023), (1, 12.706)])
def test_t_quantiles_are_the_textbook_ones(df, q):
    assert t_quantile(0.975, df) == pytest.approx(q, abs=5e-4)
    assert t_quantile(0.025, df) == pytest.approx(-q, abs=5e-4)


def test_the_interval_decides_yes_no_and_inconclusive():
    # mean 2, sd 1 over 5 seeds: interval 2 +- 2.776 * 0.447 = [0.76, 3.24] > 0
    assert decide([1, 2, 3, 2, 2], margin=3.0)["verdict"] == "yes"
    r = decide([1.0, 2.0, 3.0, 1.0, 3.0])
    assert r["low"] == pytest.approx(2 - 2.776 * r["se"], abs=1e-3) and r["verdict"] == "yes"
    # an upper bound below the margin: "no useful gain"
    assert decide([-1.0, 0.0, 1.0, -0.5, 0.5, 0.2, -0.2], margin=3.0)["verdict"] == "no"
    # across 0 and above the margin: inconclusive
    assert decide([-5.0, 8.0, 1.0, -3.0, 6.0], margin=3.0)["verdict"] == "inconclusive"
    # t at 4 df, not 2 SE: mean / se = 2.5 is beyond 2 SE but inside the t interval
    values = [2.5 + x for x in (-3.0, 3.0, -2.0, 2.0, 0.0)]
    r = decide(values)
    assert 2.0 < r["mean"] / r["se"] < 2.776 and r["verdict"] == "inconclusive"


def test_zero_spread_or_one_seed_is_inconclusive():
    assert decide([4.0, 4.0, 4.0])["verdict"] == "inconclusive"
    assert decide([4.0])["verdict"] == "inconclusive"
    assert decide([])["verdict"] == "n/a"


def test_holm_adjusts_step_down_and_keeps_order():
    adj = holm({"a": 0.01, "b": 0.04, "c": 0.03, "d": None})
    assert adj["a"] == pytest.approx(0.03) and adj["c"] == pytest.approx(0.06) and adj["b"] == pytest.approx(0.06)
    assert adj["d"] is None
    assert holm({"x": 0.2, "y": 0.6}) == {"x": pytest.approx(0.4), "y": pytest.approx(0.6)}


def test_seeds_for_power_from_the_measured_spread():
    # the committed small run: SD 7.2 % of the paired difference; a 5 % effect needs 19 seeds
    assert seeds_for_power(7.2, 5.0) == 19
    assert seeds_for_power(7.2, 3.0) == 48
    with pytest.raises(ValueError):
        seeds_for_power(0.0, 5.0)


def test_the_reports_give_no_verdict_on_zero_spread():
    """A zero standard error (one seed, or seeds that all agree) is no evidence: inconclusive."""
    from lerobot_advcurio.experiments.state.report import sign_verdict
    from lerobot_advcurio.experiments.transfer.report import verdict

    assert verdict(0.05, 0.0) == "inconclusive" and verdict(-0.05, 0.0) == "inconclusive"
    assert verdict(0.05, 0.01) == "yes" and verdict(-0.05, 0.01) == "no"
    assert sign_verdict(3.0, 0.0) == "inconclusive" and sign_verdict(3.0, 1.0) == "positive"


def test_partial_spearman_removes_what_motion_explains():
    """If both D's unrealism and M's error only follow the commanded motion, their rho is high but the
    rho given motion is ~0; where the error has its own link to unrealism, it stays."""
    import numpy as np

    from lerobot_advcurio.experiments.transfer.oracle import motion_magnitude, partial_spearman, spearman

    rng = np.random.default_rng(0)
    motion = rng.random(400)
    unrealism = motion + 0.1 * rng.normal(size=400)
    error = motion + 0.1 * rng.normal(size=400)
    assert spearman(unrealism, error) > 0.8
    assert abs(partial_spearman(unrealism, error, motion)) < 0.15
    competence = rng.normal(size=400)
    assert partial_spearman(unrealism + competence, error + competence, motion) > 0.5
    acts = np.zeros((2, 3, 5))
    acts[1, :, :2] = 0.6  # 0.85 per step in x, y; the gripper column is left out
    acts[1, :, 4] = 1.0
    assert motion_magnitude(acts) == pytest.approx([0.0, 3 * np.hypot(0.6, 0.6)])
