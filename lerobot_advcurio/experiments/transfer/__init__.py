"""Evaluation: prediction metrics (and, later, exploration statistics, control and the report)."""
