"""Online refit during curious collection: the paper's loop (its Fig. 1) updates M and D with the
data just collected, so what was novel stops looking fake.

:class:`OnlineRefit` is handed to ``data.collect.collect`` as its ``refit`` hook. Every ``every``
episodes it trains the policy's M and D jointly for ``steps`` steps, in this process, with the
policy's own loss (``forward``), optimizer groups and gradient clipping (lerobot-train's pieces:
``get_optimizer_preset().build(get_optim_params())``), on random context + horizon windows of
all episodes collected so far, normalised by the policy's pinned preprocessor; with
``pretrain_share`` that share of every batch comes from the pretraining dataset instead (so M
and D do not forget domain A). The optimizer
starts fresh at each refit. Each refit's checkpoint is saved under ``<root>.refits/`` (policy
files, loadable with ``--policy.path``); a resumed collection loads the last one it reached, so a
killed run continues with the model it had, and ends with the same episodes and checkpoints.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm


def pretrain_dataset(policy_path: str | Path) -> tuple[str, Path]:
    """The dataset the checkpoint at ``policy_path`` was trained on, from its ``train_config.json``."""
    from lerobot_advcurio.data.collect import CollectionError, is_dataset

    path = Path(policy_path) / "train_config.json"
    try:
        dataset = json.loads(path.read_text())["dataset"]
        repo_id, root = dataset["repo_id"], Path(dataset["root"])
    except (OSError, KeyError, TypeError, json.JSONDecodeError):
        raise CollectionError(
            f"--online_pretrain_share needs the pretraining dataset, but {path} does not name "
            "one (dataset.repo_id and dataset.root)"
        ) from None
    if not is_dataset(root):
        raise CollectionError(
            f"--online_pretrain_share: the pretraining dataset {root} (from {path}) is not "
            "there; run from the folder it was trained in or copy it back"
        )
    return repo_id, root


class OnlineRefit:
    """Refit schedule and state for one collection (see the module docstring)."""

    def __init__(
        self,
        env_policy,
        every: int,
        steps: int,
        batch_size: int = 8,
        seed: int = 0,
        source: str | Path | None = None,
        progress: bool = True,
        pretrain_share: float = 0.0,
        pretrain_dataset: tuple[str, Path] | None = None,
    ):
        if every < 1 or steps < 1 or batch_size < 1:
            raise ValueError(f"online refit needs every, steps and batch_size >= 1, got {every}, {steps}, {batch_size}")
        if not 0.0 <= pretrain_share < 1.0 or (pretrain_share > 0 and pretrain_dataset is None):
            raise ValueError(f"pretrain_share must be in [0, 1) and needs pretrain_dataset, got {pretrain_share}")
        # windows of each refit batch drawn from the pretraining data instead of the new episodes
        self.pretrain_share, self.pretrain_dataset = pretrain_share, pretrain_dataset
        self._pretrain = None
        self.env_policy = env_policy
        self.policy = env_policy.policy
        self.pre = env_policy.pre
        self.every, self.steps, self.batch_size, self.seed = every, steps, batch_size, seed
        self.progress = progress
        self.source = Path(source) if source is not None else None  # processor files to copy into refits
        self.folder: Path | None = None
        self.current = 0  # episodes the loaded model has been refitted on
        self.log: list[dict] = []

    def bind(self, root: Path) -> None:
        """Use ``<root>.refits/`` for the checkpoints (made and marked ours if missing; one that is
        not ours is refused, since a killed refit's half-written checkpoint in it gets deleted)."""
        from lerobot_advcurio.data.collect import CollectionError
        from lerobot_advcurio.data.folders import FolderError, check_owned, make_owned

        self.folder = root.with_name(root.name + ".refits")
        try:
            check_owned(self.folder, "online refit checkpoints")
        except FolderError as e:
            raise CollectionError(str(e)) from None
        if not self.folder.exists():
            make_owned(self.folder, "refits")

    def _pretrain_windows(self):
        """The pretraining LeRobotDataset (with the policy's delta timestamps) and its complete windows."""
        if self._pretrain is None:
            from lerobot_advcurio.data.frames import dataset_windows

            repo_id, root = self.pretrain_dataset
            ds, windows = dataset_windows(self.policy.config, repo_id, root)  # frames decoded once
            self._pretrain = (ds, np.asarray(windows, dtype=np.int64))
        return self._pretrain

    def checkpoint(self, count: int) -> Path:
        return self.folder / f"refit_{count:06d}"

    def prepare(self, episode: int, staged: Path) -> None:
        """Bring the model to what it was when episode ``episode`` was collected: load or run every
        refit due before it (refits after ``k * every`` episodes), in order."""
        for count in range(self.every, episode + 1, self.every):
            if count <= self.current:
                continue
            saved = self.checkpoint(count)
            if (saved / "model.safetensors").is_file():
                self._load(saved)
                self.current = count
                continue
            self._refit(count, staged)

    def _load(self, path: Path) -> None:
        from safetensors.torch import load_file

        state = load_file(path / "model.safetensors", device=str(next(self.policy.parameters()).device))
        self.policy.load_state_dict(state, strict=True)

    def _windows(self, count: int, staged: Path) -> list[tuple[dict, int]]:
        c, h = self.policy.config.context_frames, self.policy.config.horizon
        out = []
        for i in range(count):
            with np.load(staged / f"ep_{i:06d}.npz") as ep:
                arrays = {k: ep[k] for k in ("images", "state", "action")}
            out += [(arrays, t) for t in range(c - 1, len(arrays["action"]) - h)]
        if not out:
            raise ValueError(f"episodes are too short for a {c}+{h}-frame training window")
        return out

    def _batch(self, windows, picks, pretrain_picks=()) -> dict[str, torch.Tensor]:
        cfg = self.policy.config
        c, h = cfg.context_frames, cfg.horizon
        frames, states, actions = [], [], []
        if pretrain_picks:
            ds, complete = self._pretrain_windows()
            for k in pretrain_picks:
                item = ds[int(complete[k])]
                frames.append(item[cfg.image_key].float())
                states.append(item["observation.state"].float())
                actions.append(item["action"].float())
        for k in picks:
            arrays, t = windows[k]
            sl = slice(t - (c - 1), t + h + 1)
            frames.append(torch.from_numpy(arrays["images"][sl]).permute(0, 3, 1, 2).float() / 255.0)
            states.append(torch.from_numpy(arrays["state"][sl]))
            actions.append(torch.from_numpy(arrays["action"][t - (c - 1) : t + h]))
        return self.pre(
            {
                cfg.image_key: torch.stack(frames),
                "observation.state": torch.stack(states),
                "action": torch.stack(actions),
            }
        )

    def _refit(self, count: int, staged: Path) -> None:
        policy, cfg = self.policy, self.policy.config
        windows = self._windows(count, staged)
        generator = torch.Generator().manual_seed(self.seed * 1_000_003 + count)
        torch.manual_seed(self.seed * 1_000_003 + count)  # scheduled sampling draws
        optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
        params = [p for g in optimizer.param_groups for p in g["params"]]
        start = time.perf_counter()
        policy.train()
        losses = []
        n_pre = round(self.pretrain_share * self.batch_size)
        n_pool = len(self._pretrain_windows()[1]) if n_pre else 0
        for _ in tqdm(
            range(self.steps), desc=f"refit after {count} ep", unit="step", disable=not self.progress, leave=False
        ):
            picks = torch.randint(len(windows), (self.batch_size - n_pre,), generator=generator).tolist()
            pre_picks = torch.randint(n_pool, (n_pre,), generator=generator).tolist() if n_pre else []
            loss, info = policy.forward(self._batch(windows, picks, pre_picks))
            optimizer.zero_grad()
            loss.backward()
            if cfg.grad_clip_norm > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip_norm)
            optimizer.step()
            losses.append(info)
        policy.eval()
        seconds = time.perf_counter() - start
        entry = {
            "episodes": count,
            "steps": self.steps,
            "batch_size": self.batch_size,
            "windows": len(windows),
            "pretrain_windows_per_batch": n_pre,
            "seconds": seconds,
            "last_l1": losses[-1]["l1"],
            "last_d_loss": losses[-1]["d_loss"],
        }
        self._save(count, entry)
        self.current = count
        self.log.append(entry)
        print(
            f"[online refit] after {count} episodes: {self.steps} steps x batch {self.batch_size} on "
            f"{len(windows)} windows in {seconds:.1f} s (l1 {entry['last_l1']:.4f}, d_loss "
            f"{entry['last_d_loss']:.3f})",
            flush=True,
        )

    def _save(self, count: int, entry: dict) -> None:
        final = self.checkpoint(count)
        tmp = final.with_name(final.name + ".tmp")
        if tmp.exists():
            shutil.rmtree(tmp)  # our own half-written checkpoint from a killed run
        self.policy.save_pretrained(tmp)
        if self.source is not None:  # the pinned processors, so a refit loads like the pretrained model
            for f in self.source.glob("policy_*processor*"):
                shutil.copy2(f, tmp / f.name)
        (tmp / "refit.json").write_text(json.dumps(entry, indent=2))
        os.replace(tmp, final)

    def summary(self) -> dict:
        done = sorted(self.folder.glob("refit_*/refit.json")) if self.folder else []
        entries = [json.loads(p.read_text()) for p in done if not p.parent.name.endswith(".tmp")]
        return {
            "refits": len(entries),
            "refit_steps": sum(e["steps"] for e in entries),
            "refit_seconds": sum(e["seconds"] for e in entries),
            "refits_folder": str(self.folder),
        }
