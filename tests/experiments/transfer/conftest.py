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
