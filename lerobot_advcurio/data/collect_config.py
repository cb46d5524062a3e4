"""What ``advcurio-collect`` takes: the collection's settings as one dataclass (every field a flag),
parsed by the command with draccus and read by the collection code."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.envs.configs import EnvConfig


@dataclass
class CollectConfig:
    """Collection settings (every field is a ``--flag``; ``--config_path=FILE.json`` loads a recipe).

    Args:
        env: collect from this LeRobot env instead of the sim (``--env.type=<type>`` and its
            ``--env.*`` fields; any registered type, plugin envs included): ``random`` (uniform in
            the env's action bounds) or ``curious``, one env, the dataset's features from the env's
            observation and action spaces (``data.env_collect``). The sim-only flags (``domain``,
            ``image_size``, ``autograsp``, scripted, annotations, online refit, ``num_envs``) do not apply.
        domain: sim domain, ``A`` (Sawyer-like) or ``B`` (Baxter-like).
        policy: ``random`` (RoboNet's Gaussian deltas + autograsp), ``curious`` (the advcurio
            policy's adversarial-curiosity CEM; needs ``policy_path``) or ``scripted`` (reach,
            grasp and lift, or push objects across the bin and along its walls, reading the object
            poses from the sim: ``data.scripted_policy``; needs ``autograsp``).
        policy_path: pretrained advcurio checkpoint folder (``.../checkpoints/last/pretrained_model``).
        cem_samples / cem_iterations: override the checkpoint's CEM budget (curious only).
        device: torch device of the curious policy.
        episodes: total episodes the dataset should hold (with ``resume`` the missing ones are added).
        repo_id: LeRobot dataset id, ``user/name``; default ``local/advcurio_<domain>_<policy>``
            (``local/advcurio_<env type>_<policy>`` with ``env``).
        root: dataset folder; default ``outputs/datasets/<name>`` (the repo id after its slash).
        seed: episode ``i`` is seeded with ``seed + i`` (env and policy): same seed, same data; >= 0.
        video: store the camera as MP4 video (``false``: PNG images).
        image_size: camera image ``H,W`` (RoboNet: 48,64; also ``48x64`` or ``[48,64]``), multiples of 8 from 8 to
            1024 pixels per side (the predictor halves a frame three times).
        episode_length: steps (= frames) per episode (RoboNet: 30); an env may end one earlier.
        autograsp: RoboNet's autograsp primitive drives the gripper.
        push_to_hub: upload with ``LeRobotDataset.push_to_hub`` after the local dataset is complete.
        resume: continue an interrupted collection, or extend a finished dataset to ``episodes``.
        progress: show tqdm progress bars.
        num_envs: envs (in this process) that run episodes side by side; the curious policy plans
            all their contexts in one CEM call per replan. The data do not depend on it (episode
            ``i`` is the same whatever env runs it and whatever runs next to it), so a resume may
            use another value. With ``online_update_every``, an episode starts only when the
            episodes its refit trains on are done (the refits happen at the same episode counts).
        online_update_every: curious only: refit M and D on the episodes collected so far every
            this many episodes (the paper's loop; None: collect with the pretrained model). Each
            refit's checkpoint goes to ``<root>.refits/refit_<episodes>``; resumable.
        online_update_steps: training steps per refit.
        online_batch_size: windows per refit step.
        online_pretrain_share: share of each refit batch drawn from the pretraining dataset (the
            one the checkpoint's ``train_config.json`` names), so M and D keep domain A (0: none).
        heldout_annotations: also store each frame's object mask (MuJoCo segmentation) and finger
            contact flag, for the held-out metrics: ``meta/advcurio_annotations.npz`` inside the
            dataset (``data.annotations``), not a LeRobot feature, so no policy reads it. Costs one
            segmentation render per frame. On in the held-out recipes.
        tags: extra tags of the dataset card (besides `lerobot`, `advcurio`, `curiosity` for curious
            data and the env); the card (`README.md` beside the dataset) is written with every
            collection and pushed with it.
        private: with ``push_to_hub``, create the Hub repository private (none: the Hub's default).
        task: the task text every frame records (LeRobot's ``task``, which language-conditioned
            policies read); default: the env's own task description, or the sim domain's.
        shard: ``I/N``: collect only shard I (from 0) of N of this collection, the contiguous block
            of its ``episodes`` with their own episode seeds, into its own ``--root``.
        merge_shards: the ``--root`` folders of all N shards: join them (LeRobot's
            ``aggregate_datasets``) into the dataset at ``--root``, equal to one collection.
    """

    env: EnvConfig | None = None
    domain: str = "A"
    policy: str = "random"
    policy_path: str | None = None
    cem_samples: int | None = None
    cem_iterations: int | None = None
    device: str = "cpu"
    episodes: int = 10
    repo_id: str | None = None
    root: str | None = None
    seed: int = 0
    video: bool = True
    image_size: tuple[int, int] = (48, 64)
    episode_length: int = 30
    autograsp: bool = True
    push_to_hub: bool = False
    resume: bool = False
    progress: bool = True
    num_envs: int = 1
    online_update_every: int | None = None
    online_update_steps: int = 50
    online_batch_size: int = 8
    online_pretrain_share: float = 0.0
    heldout_annotations: bool = False
    tags: list[str] = field(default_factory=list)
    private: bool | None = None
    task: str | None = None
    shard: str | None = None
    merge_shards: list[str] | None = None
    _shard: dict | None = field(default=None, init=False, repr=False)  # set by --shard: recorded

    def resolved(self) -> tuple[str, Path]:
        source = self.env.type if self.env is not None else self.domain.lower()
        repo_id = self.repo_id or f"local/advcurio_{source}_{self.policy}"
        from lerobot_advcurio.data.lerobot_io import default_root

        root = Path(self.root) if self.root else default_root(repo_id)
        return repo_id, root
