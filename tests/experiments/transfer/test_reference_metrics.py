"""The experiments give the metrics.json they gave before the code moved: byte for byte apart from
timings on the machine class of the stored copy (``tests/fixtures/metrics``), the same shape on
any other (see ``reference_metrics``)."""

from __future__ import annotations

import json

import pytest
import reference_metrics as ref


def _metrics(tmp_path, **changes):
    m = {"schema": 2, "arms": ["random", "curious"], "l2": {"random": 0.01, "curious": 0.009}, "verdict": "no"}
    m.update(changes)
    out = tmp_path / "run"
    out.mkdir(exist_ok=True)
    (out / "metrics.json").write_text(
        json.dumps({**m, "timings_s": {"pretrain": 1.0}, "command": f"--output_dir={out}"})
    )
    return out


def test_the_comparison_sees_a_changed_number_a_missing_key_and_ignores_timings(tmp_path, monkeypatch):
    monkeypatch.setattr(ref, "STORE", tmp_path / "store")
    monkeypatch.setitem(ref.EXPERIMENTS, "toy", ("tiny", "arms", None))
    ref.store("toy", _metrics(tmp_path))
    assert ref.compare("toy", _metrics(tmp_path)) == ("exact", [])  # same numbers, its own path, other timings
    mode, diffs = ref.compare("toy", _metrics(tmp_path, l2={"random": 0.01, "curious": 0.0090001}))
    assert mode == "exact" and len(diffs) == 1 and "0.0090001" in diffs[0]
    # on another machine class: the shape only
    copy = json.loads((tmp_path / "store" / "toy.json").read_text())
    copy["fingerprint"]["cpu"] = "another CPU"
    (tmp_path / "store" / "toy.json").write_text(json.dumps(copy))
    assert ref.compare("toy", _metrics(tmp_path, l2={"random": 0.02, "curious": 0.001}, verdict="yes")) == ("shape", [])
    mode, diffs = ref.compare("toy", _metrics(tmp_path, arms=["random", "still"]))
    assert mode == "shape" and diffs == ["metrics.arms[1]: 'curious' vs 'still'"]
    mode, diffs = ref.compare("toy", _metrics(tmp_path, l2={"random": 0.01}))
    assert diffs == ["metrics.l2: keys ['curious'] differ"]
    mode, diffs = ref.compare("toy", _metrics(tmp_path, l2={"random": 0.01, "curious": float("nan")}))
    assert diffs == ["metrics.l2.curious: nan where the copy has 0.009"]


@pytest.mark.slow
def test_the_tiny_decisive_run_gives_the_stored_metrics(decisive_tiny):
    mode, diffs = ref.compare("tiny_decisive", decisive_tiny[1])
    assert not diffs, f"{mode} comparison with tests/fixtures/metrics/tiny_decisive.json:\n" + "\n".join(diffs)


@pytest.mark.slow
def test_the_tiny_four_arm_run_gives_the_stored_metrics(tiny_four_arm):
    out, finished = tiny_four_arm
    assert (out / "metrics.json").read_bytes() == finished, "a test sharing the run rewrote its metrics.json"
    mode, diffs = ref.compare("tiny", out)
    assert not diffs, f"{mode} comparison with tests/fixtures/metrics/tiny.json:\n" + "\n".join(diffs)


@pytest.mark.slow
@pytest.mark.reference
def test_the_quick_decisive_run_gives_the_stored_metrics(tmp_path):
    """What ``./run.sh main`` runs (~6 min: only with ``pytest -m reference``; the tiny decisive run
    above goes through the same stages at every test run)."""
    out = tmp_path / "quick"
    ref.run("quick_decisive", out)
    mode, diffs = ref.compare("quick_decisive", out)
    assert not diffs, f"{mode} comparison with tests/fixtures/metrics/quick_decisive.json:\n" + "\n".join(diffs)
