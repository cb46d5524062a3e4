"""What a collected dataset explored: workspace coverage and object interaction.

Read straight from a LeRobotDataset's tabular columns (no video decoding):

- coverage: visits of the end effector (``observation.state[:, :2]`` = measured x, y) in a
  ``cells x cells`` grid over the arm's workspace, as the paper's coverage heat maps (its Fig. 6);
- interaction: the fraction of frames with a grasp and the non-zero gripper contact forces (its
  Fig. 7: curious data touch and hold objects more often).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sim.domains import WORKSPACE_HIGH, WORKSPACE_LOW

CELLS = 10  # per axis over the workspace: 2.6 cm cells
NONZERO_FORCE_N = 1e-3


def dataset_columns(repo_id: str, root: str | Path) -> dict[str, np.ndarray]:
    """``state`` (N, S), ``gripper_force`` (N,), ``grasped`` (N,), ``episode_index`` (N,)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from ..data.lerobot_io import video_backend

    table = LeRobotDataset(repo_id, root=root, video_backend=video_backend()).hf_dataset.with_format("numpy")
    return {
        "state": np.stack(table["observation.state"]).astype(np.float64),
        "gripper_force": np.asarray(table["gripper_force"], dtype=np.float64).reshape(-1),
        "grasped": np.asarray(table["grasped"], dtype=bool).reshape(-1),
        "episode_index": np.asarray(table["episode_index"]).reshape(-1),
    }


def visit_counts(xy: np.ndarray, cells: int = CELLS) -> np.ndarray:
    """(cells, cells) visit counts of the xy points; row = y bin, column = x bin."""
    edges_x = np.linspace(WORKSPACE_LOW[0], WORKSPACE_HIGH[0], cells + 1)
    edges_y = np.linspace(WORKSPACE_LOW[1], WORKSPACE_HIGH[1], cells + 1)
    # points on or just past the workspace border count in the border cells
    x = np.clip(xy[:, 0], edges_x[0], edges_x[-1] - 1e-9)
    y = np.clip(xy[:, 1], edges_y[0], edges_y[-1] - 1e-9)
    counts, _, _ = np.histogram2d(y, x, bins=(edges_y, edges_x))
    return counts.astype(np.int64)


def exploration_stats(columns: dict[str, np.ndarray], cells: int = CELLS) -> dict:
    """Coverage and interaction numbers of one dataset (see the module docstring)."""
    visits = visit_counts(columns["state"][:, :2], cells)
    force = columns["gripper_force"]
    nonzero = force[force > NONZERO_FORCE_N]
    return {
        "frames": int(len(force)),
        "cells_visited": int((visits > 0).sum()),
        "cells_total": cells * cells,
        "grasp_fraction": float(columns["grasped"].mean()) if len(force) else 0.0,
        "contact_fraction": float(len(nonzero) / max(len(force), 1)),
        "mean_nonzero_force": float(nonzero.mean()) if len(nonzero) else 0.0,
        "visits": visits.tolist(),
    }


__all__ = ["CELLS", "dataset_columns", "exploration_stats", "visit_counts"]
