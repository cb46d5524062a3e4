"""The experiment's figures (matplotlib, headless): the paper's Figs. 6-8 and example predictions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sim.domains import WORKSPACE_HIGH, WORKSPACE_LOW


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    tmp.replace(path)
    return path


def coverage_heatmaps(visits: dict[str, np.ndarray], path: Path) -> Path:
    """End-effector xy visit counts per arm (log colour scale shared by the panels)."""
    plt = _pyplot()
    from matplotlib.colors import LogNorm

    names = list(visits)
    vmax = max(1, max(int(np.max(v)) for v in visits.values()))
    fig, axes = plt.subplots(1, len(names), figsize=(4.4 * len(names) + 1.0, 3.8), squeeze=False,
                             constrained_layout=True)
    extent = (WORKSPACE_LOW[0], WORKSPACE_HIGH[0], WORKSPACE_LOW[1], WORKSPACE_HIGH[1])
    for ax, name in zip(axes[0], names, strict=True):
        v = np.asarray(visits[name], dtype=float)
        im = ax.imshow(np.where(v > 0, v, np.nan), origin="lower", extent=extent, cmap="viridis",
                       norm=LogNorm(vmin=1, vmax=vmax))
        ax.set_title(f"{name}: {int((v > 0).sum())}/{v.size} cells visited")
        ax.set_xlabel("end-effector x (m)")
        ax.set_ylabel("end-effector y (m)")
    fig.colorbar(im, ax=list(axes[0]), label="visits (frames)")
    return _save(fig, path)


def gripper_force_hist(forces: dict[str, np.ndarray], path: Path) -> Path:
    """Histogram of the non-zero gripper contact forces per arm."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    nonzero = {k: np.asarray(v)[np.asarray(v) > 1e-3] for k, v in forces.items()}
    top = max([float(v.max()) for v in nonzero.values() if len(v)] or [1.0])
    bins = np.linspace(0, top, 25)
    for name, v in nonzero.items():
        ax.hist(v, bins=bins, alpha=0.6, label=f"{name} ({len(v)} frames)")
    ax.set_xlabel("gripper contact force (N), non-zero frames")
    ax.set_ylabel("frames")
    ax.legend()
    return _save(fig, path)


def l2_improvement(sample_counts: list[int], mean: list[float], se: list[float], path: Path) -> Path:
    """% L2 improvement of curious over random data vs the number of fine-tuning episodes."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.errorbar(sample_counts, mean, yerr=se, marker="o", capsize=4)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xlabel("domain-B episodes used for fine-tuning (N)")
    ax.set_ylabel("L2 improvement of curious over random (%)")
    ax.set_xticks(sample_counts)
    return _save(fig, path)


def prediction_grid(rows: dict[str, np.ndarray], path: Path) -> Path:
    """Rows of frames (H, h, w, 3) in [0, 1]: ground truth first, then each model's prediction."""
    plt = _pyplot()
    names = list(rows)
    horizon = len(next(iter(rows.values())))
    fig, axes = plt.subplots(len(names), horizon, figsize=(1.1 * horizon, 1.0 * len(names) + 0.3), squeeze=False)
    for r, name in enumerate(names):
        for t in range(horizon):
            ax = axes[r][t]
            ax.imshow(np.clip(rows[name][t], 0, 1))
            ax.set_xticks([])
            ax.set_yticks([])
            if t == 0:
                ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=8)
            if r == 0:
                ax.set_title(f"t+{t + 1}", fontsize=8)
    return _save(fig, path)


__all__ = ["coverage_heatmaps", "gripper_force_hist", "l2_improvement", "prediction_grid"]
