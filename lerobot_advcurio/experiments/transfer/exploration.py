"""What a collected dataset explored: workspace coverage and object interaction.

Read straight from a LeRobotDataset's tabular columns (no video decoding):

- coverage: visits of the end effector (``observation.state[:, :2]`` = measured x, y) in a
  ``cells x cells`` grid over the arm's workspace, as the paper's coverage heat maps (its Fig. 6);
- interaction: the fraction of frames with a grasp and the non-zero gripper contact forces (its
  Fig. 7: curious data touch and hold objects more often);
- walls: the share of commanded motion the workspace clipped away (``action`` vs
  ``applied_action``) and the share of frames near the workspace's side walls;
- spread: the normalised entropy of the visits on a finer grid, which, unlike the count of
  visited cells, does not saturate once every cell has been visited;
- objects: the net displacement per episode of the objects the gripper came near (how far the arm
  moved things),
  where the dataset records object positions (an ``object_positions`` column, (3 K,) per frame:
  x, y, z of each of K objects). The collection does not record them today, so it is None.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW

CELLS = 10  # per axis over the workspace: 2.6 cm cells
ENTROPY_CELLS = 20  # the visit entropy's finer grid (1.3 cm cells)
NONZERO_FORCE_N = 1e-3


def dataset_columns(repo_id: str, root: str | Path) -> dict[str, np.ndarray]:
    """``state`` (N, S), ``gripper_force`` (N,), ``grasped`` (N,), ``episode_index`` (N,)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_advcurio.data.lerobot_io import video_backend

    table = LeRobotDataset(repo_id, root=root, video_backend=video_backend()).hf_dataset.with_format("numpy")
    columns = {
        "state": np.stack(table["observation.state"]).astype(np.float64),
        "gripper_force": np.asarray(table["gripper_force"], dtype=np.float64).reshape(-1),
        "grasped": np.asarray(table["grasped"], dtype=bool).reshape(-1),
        "episode_index": np.asarray(table["episode_index"]).reshape(-1),
        "action": np.stack(table["action"]).astype(np.float64),
    }
    if "applied_action" in table.column_names:  # datasets from before it was recorded lack it
        columns["applied_action"] = np.stack(table["applied_action"]).astype(np.float64)
    if "object_positions" in table.column_names:
        columns["object_positions"] = np.stack(table["object_positions"]).astype(np.float64)
    return columns


REACH_M = 0.04  # an object counts as moved by the arm only if the gripper came this close (xy)


def object_displacement(columns: dict[str, np.ndarray], reach: float = REACH_M) -> list[float] | None:
    """Per episode (in episode order): how far the arm moved things, the summed xy distance from the
    episode's first frame to its last of the centres of the objects the gripper came within
    ``reach`` metres of (xy, from the state's ee_x, ee_y); None when the columns hold no
    ``object_positions``.

    Some resting objects of the sim rock or roll in place without ever settling (up to ~2 cm a
    frame, back and forth, with the arm far away): summed as a path, a still arm's episode scored
    up to 0.26 m, about what every arm of the committed run scored, and even from first to last
    frame up to 2.8 cm. Objects the gripper never approached cannot have been moved by it."""
    pos = columns.get("object_positions")
    if pos is None:
        return None
    pos = np.asarray(pos, dtype=np.float64)
    xy = pos.reshape(len(pos), -1, 3)[:, :, :2]
    ee = np.asarray(columns["state"], dtype=np.float64)[:, :2] if "state" in columns else None
    episodes = np.asarray(columns["episode_index"])
    out = []
    for e in np.unique(episodes):
        sel = episodes == e
        ep = xy[sel]
        if len(ep) < 2:
            out.append(0.0)
            continue
        net = np.linalg.norm(ep[-1] - ep[0], axis=-1)  # (K,)
        if ee is not None:
            near = (np.linalg.norm(ep - ee[sel][:, None, :], axis=-1) < reach).any(axis=0)
            net = np.where(near, net, 0.0)
        out.append(float(net.sum()))
    return out


def wall_stats(state: np.ndarray, action: np.ndarray, applied: np.ndarray, margin: float = 0.02) -> dict:
    """How much a dataset pushed into the walls.

    ``lost_motion``: the share of the commanded x, y, z motion (L1, in action units) that the
    workspace clipped away; ``near_wall``: the share of frames whose measured x or y lies within
    ``margin`` metres of a side wall.
    """
    commanded = np.abs(action[:, :3]).sum()
    lost = np.abs(action[:, :3] - applied[:, :3]).sum()
    xy = state[:, :2]
    low, high = np.asarray(WORKSPACE_LOW[:2]), np.asarray(WORKSPACE_HIGH[:2])
    near = ((xy - low < margin) | (high - xy < margin)).any(axis=1)
    return {
        "lost_motion": float(lost / commanded) if commanded > 0 else 0.0,
        "near_wall": float(near.mean()),
        "frames": int(len(state)),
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


def visit_entropy(visits: np.ndarray) -> float:
    """Normalised entropy of a visit-count grid: 1 when every cell is visited equally often, 0 when
    one cell holds every visit. Unlike the count of visited cells it keeps growing as visits spread
    out evenly, long after every cell has been visited once."""
    counts = np.asarray(visits, dtype=np.float64).ravel()
    total = counts.sum()
    if total == 0 or counts.size < 2:
        return 0.0
    p = counts[counts > 0] / total
    return float(-(p * np.log(p)).sum() / np.log(counts.size))


def exploration_stats(columns: dict[str, np.ndarray], cells: int = CELLS) -> dict:
    """Coverage and interaction numbers of one dataset (see the module docstring)."""
    visits = visit_counts(columns["state"][:, :2], cells)
    force = columns["gripper_force"]
    nonzero = force[force > NONZERO_FORCE_N]
    walls = {}
    if columns.get("applied_action") is not None and columns.get("action") is not None:
        walls = wall_stats(columns["state"], columns["action"], columns["applied_action"])
        walls.pop("frames")
    displacement = object_displacement(columns)
    return {
        "frames": int(len(force)),
        "cells_visited": int((visits > 0).sum()),
        "cells_total": cells * cells,
        "visit_entropy": visit_entropy(visit_counts(columns["state"][:, :2], ENTROPY_CELLS)),
        **walls,
        "grasp_fraction": float(columns["grasped"].mean()) if len(force) else 0.0,
        "contact_fraction": float(len(nonzero) / max(len(force), 1)),
        "mean_nonzero_force": float(nonzero.mean()) if len(nonzero) else 0.0,
        "object_displacement": None if displacement is None else float(np.mean(displacement)),
        "visits": visits.tolist(),
    }


__all__ = [
    "CELLS",
    "ENTROPY_CELLS",
    "dataset_columns",
    "exploration_stats",
    "object_displacement",
    "visit_counts",
    "visit_entropy",
    "wall_stats",
]
