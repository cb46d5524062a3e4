"""The transfer experiment's results: ``metrics.json`` (schema 2), the figures and ``report.md``.

By what each module renders: ``stats`` (the verdict rule and paired comparisons), ``sections``
(metrics.json's sections from the stages' files), ``results`` (metrics.json, figures and report.md
of a four-arm run), ``markdown`` (report.md), ``readme`` (the README / docs block) and ``decisive``
(the decisive design's metrics, report and block). The names below are the package's interface.

Nothing here is typed in by hand: every number comes from the files the stages wrote, at the paths
of :mod:`.layout`. The experiment's report stage (``Experiment.report``) reads its datasets and checkpoints (the
exploration columns, the example predictions) and hands plain data to :func:`write_results`,
which does the rest and is what the tests drive with a synthetic output folder.

Each claim compares a planning arm with ``random`` and gets a verdict by :func:`verdict`: "yes"
where the difference exceeds 2 standard errors, "no" where it exceeds 2 SE the other way,
"inconclusive" otherwise, "n/a" where the metric does not exist (e.g. no object pixels). The
standard error is across seeds (of the per-seed paired differences) when there are two seeds or
more; with one seed it is over the paired per-window differences of the held-out set (per task
for control, per episode for exploration fractions), and each row says which.
"""

from lerobot_advcurio.experiments.transfer.report.markdown import render_markdown
from lerobot_advcurio.experiments.transfer.report.readme import README_END, README_START, readme_results, update_readme
from lerobot_advcurio.experiments.transfer.report.results import build_metrics, reproduce_command, write_results
from lerobot_advcurio.experiments.transfer.report.sections import (
    budget_mismatches,
    budgets_equal,
    recorded_budget,
    recorded_budgets,
)
from lerobot_advcurio.experiments.transfer.report.stats import SCHEMA, improvement, load_json, verdict

__all__ = [
    "README_END",
    "README_START",
    "SCHEMA",
    "budget_mismatches",
    "budgets_equal",
    "build_metrics",
    "improvement",
    "load_json",
    "recorded_budget",
    "recorded_budgets",
    "render_markdown",
    "readme_results",
    "reproduce_command",
    "update_readme",
    "verdict",
    "write_results",
]
