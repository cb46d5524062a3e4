"""The experiment's figures (matplotlib, headless): the paper's Figs. 6-8 per held-out set and arm,
and example predictions with their error maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW

ARM_COLOURS = {"random": "tab:grey", "curious": "tab:blue", "curious_online": "tab:green", "disagreement": "tab:orange"}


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
    fig, axes = plt.subplots(
        1, len(names), figsize=(4.4 * len(names) + 1.0, 3.8), squeeze=False, constrained_layout=True
    )
    extent = (WORKSPACE_LOW[0], WORKSPACE_HIGH[0], WORKSPACE_LOW[1], WORKSPACE_HIGH[1])
    for ax, name in zip(axes[0], names, strict=True):
        v = np.asarray(visits[name], dtype=float)
        im = ax.imshow(
            np.where(v > 0, v, np.nan), origin="lower", extent=extent, cmap="viridis", norm=LogNorm(vmin=1, vmax=vmax)
        )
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
        if len(v):
            ax.hist(
                v, bins=bins, histtype="step", lw=1.6, color=ARM_COLOURS.get(name), label=f"{name} ({len(v)} frames)"
            )
        else:  # an empty histogram draws nothing useful (and a negative y range): say it instead
            ax.plot([], [], color=ARM_COLOURS.get(name), lw=1.6, label=f"{name} (no contact)")
    if not any(len(v) for v in nonzero.values()):
        ax.text(0.5, 0.5, "no gripper contact in any arm's data", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlim(0, top)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("gripper contact force (N), non-zero frames")
    ax.set_ylabel("frames")
    ax.legend()
    return _save(fig, path)


def l2_improvement_by_set(sample_counts: list[int], curves: dict[str, dict[str, dict]], path: Path) -> Path:
    """% L2 improvement over random vs N, one panel per held-out set, one line per planning arm.

    ``curves[set][arm]`` = ``{"mean": [...], "se": [...]}`` aligned with ``sample_counts`` (None
    entries: no value, or no error bar).
    """
    plt = _pyplot()
    sets = list(curves)
    fig, axes = plt.subplots(
        1, len(sets), figsize=(4.6 * len(sets), 3.9), squeeze=False, sharey=True, constrained_layout=True
    )
    arms = list(next(iter(curves.values())))
    offsets = np.linspace(-0.06, 0.06, len(arms)) if len(arms) > 1 else [0.0]
    for ax, name in zip(axes[0], sets, strict=True):
        for arm, off in zip(arms, offsets, strict=True):
            c = curves[name][arm]
            pts = [(n, m, s) for n, m, s in zip(sample_counts, c["mean"], c["se"], strict=True) if m is not None]
            if not pts:
                continue
            ns, ms, ss = zip(*pts, strict=True)
            x = np.asarray(ns, dtype=float) * (1.0 + off)  # nudged apart so the error bars stay readable
            ax.errorbar(
                x,
                ms,
                yerr=[s if s is not None else 0.0 for s in ss],
                marker="o",
                capsize=4,
                label=arm,
                color=ARM_COLOURS.get(arm),
            )
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_xscale("log")
        ax.set_xticks(sample_counts)
        ax.set_xticklabels([str(n) for n in sample_counts])
        ax.minorticks_off()
        ax.set_title(f"held-out set: {name}")
        ax.set_xlabel("domain-B episodes used for fine-tuning (N)")
    axes[0][0].set_ylabel("L2 improvement over random (%)")
    axes[0][-1].legend(fontsize=8)
    return _save(fig, path)


def prediction_panel(rows: dict[str, np.ndarray], path: Path, title: str = "") -> Path:
    """One held-out window: the context frames, the true future, then for each model its prediction
    and its error map (|prediction - truth| averaged over the colour channels, one colour scale for
    every map). ``rows``: ``"context"`` (C, h, w, 3), ``"ground truth"`` (H, h, w, 3), then each
    model's prediction (H, h, w, 3), frames in [0, 1] (``prediction.example_predictions(...,
    include_context=True)``)."""
    plt = _pyplot()
    context, truth = np.asarray(rows["context"]), np.asarray(rows["ground truth"])
    models = {k: np.asarray(v) for k, v in rows.items() if k not in ("context", "ground truth")}
    errors = {k: np.abs(v - truth).mean(axis=-1) for k, v in models.items()}
    vmax = max([float(e.max()) for e in errors.values()] + [1e-6])
    cols = max(len(context), len(truth))
    n_rows = 2 + 2 * len(models)
    cell = 1.5  # inches per frame: 48 x 64 frames at 120 dpi are drawn about 3x
    fig, axes = plt.subplots(
        n_rows, cols, figsize=(cell * 1.33 * cols + 2.4, cell * n_rows + 0.6), squeeze=False, constrained_layout=True
    )
    labelled = [
        ("context", context, None, [f"t{t - len(context) + 1}" for t in range(len(context))]),
        ("truth", truth, None, [f"t+{t + 1}" for t in range(len(truth))]),
    ]
    for name, pred in models.items():
        l2 = float(np.square(pred - truth).mean())
        labelled.append((f"{name}\nprediction", pred, None, None))
        labelled.append((f"{name}\n|error|, this window's L2 {l2:.4f}", errors[name], "magma", None))
    im = None
    for r, (label, frames, cmap, titles) in enumerate(labelled):
        for t in range(cols):
            ax = axes[r][t]
            ax.set_xticks([])
            ax.set_yticks([])
            if t >= len(frames):
                ax.axis("off")
                continue
            if cmap is None:
                ax.imshow(np.clip(frames[t], 0, 1))
            else:
                im = ax.imshow(frames[t], cmap=cmap, vmin=0.0, vmax=vmax)
            if titles is not None:
                ax.set_title(titles[t], fontsize=9)
            if t == 0:
                ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=9)
    if im is not None:
        fig.colorbar(im, ax=axes[:, -1].tolist(), shrink=0.6, label="|error| (mean over RGB)")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def domain_pictures(path: Path, image_size: tuple[int, int] = (240, 320), seed: int = 0) -> Path:
    """Domains A and B side by side: the first camera frame of an episode of each, rendered at
    ``image_size`` (the datasets use 48 x 64 of the same camera)."""
    from lerobot_advcurio.sim.domains import get_domain
    from lerobot_advcurio.sim.env import BinArmEnv

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), constrained_layout=True)
    for ax, name in zip(axes, ("A", "B"), strict=True):
        env = BinArmEnv(domain=name, image_size=image_size)
        try:
            obs, _ = env.reset(seed=seed)
        finally:
            env.close()
        ax.imshow(obs["pixels"]["top"])
        ax.set_title(f"domain {name}: {get_domain(name).description.split(':')[0]}", fontsize=10)
        ax.axis("off")
    return _save(fig, path)


__all__ = [
    "ARM_COLOURS",
    "coverage_heatmaps",
    "domain_pictures",
    "gripper_force_hist",
    "l2_improvement_by_set",
    "prediction_panel",
]
