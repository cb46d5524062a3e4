"""Runs the transfer tests share, each made once per test session."""

import pytest

from lerobot_advcurio.experiments.transfer.experiment import ExperimentConfig


@pytest.fixture(scope="session")
def decisive_tiny(tmp_path_factory):
    """The tiny decisive run, seeds 0 and 1 (``reference_metrics``' ``tiny_decisive``)."""
    from lerobot_advcurio.experiments.transfer.decisive import DecisiveExperiment

    out = tmp_path_factory.mktemp("decisive") / "run"
    cfg = ExperimentConfig(preset="tiny", design="decisive", seeds=[0, 1], output_dir=str(out), progress=False)
    DecisiveExperiment(cfg).run()
    return cfg, out


@pytest.fixture(scope="session")
def tiny_four_arm(tmp_path_factory):
    """The tiny four-arm run, uninterrupted (``reference_metrics``' ``tiny``), with the bytes of its
    metrics.json as it finished: tests that read the folder must leave them so (the reference test
    checks)."""
    import reference_metrics as ref

    out = tmp_path_factory.mktemp("four_arm") / "tiny"
    ref.run("tiny", out)
    return out, (out / "metrics.json").read_bytes()
