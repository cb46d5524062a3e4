"""``AdvCurioConfig``: the ``advcurio`` policy type (video predictor + discriminator + curiosity CEM)."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

import torch
from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig

from lerobot_advcurio.planning.cem import CEMConfig
from lerobot_advcurio.planning.objectives import OBJECTIVES
from lerobot_advcurio.sim.spec import (
    ACTION_NAMES,
    AUTOGRASP_Z,
    LEGACY_ACTION_NAMES,
    STATE_NAMES,
    XYZ_PER_UNIT,
    YAW_PER_UNIT,
)
from lerobot_advcurio.threads import claimed_threads

logger = logging.getLogger(__name__)

POLICY_PRESETS = ("tiny", "small", "paper")
# (samples, iterations, elites) per preset: a replan of tiny takes well under a second on 2 CPU
# cores, of small a few seconds; paper is visual_foresight's 200 x 3 with 10 elites
CEM_PRESETS = {"tiny": (16, 2, 4), "small": (64, 2, 8), "paper": (200, 3, 10)}
GAN_LOSSES = ("log", "lsgan")
ACTION_MODES = ("delta", "absolute", "none")

# What the bin-arm sim's actions mean (``sim.spec``): the planner's defaults for data with the sim's
# feature names. Other data get no workspace projection and no autograsp unless declared.
SIM_SEMANTICS = {
    "action_mode": "delta",
    "position_features": tuple(STATE_NAMES[:4]),
    "motion_per_action": (XYZ_PER_UNIT, XYZ_PER_UNIT, XYZ_PER_UNIT, YAW_PER_UNIT),
    "gripper_index": 4,
    "gripper_range": (-1.0, 1.0),
    "autograsp_z": AUTOGRASP_Z,
}
# the sim's feature names, for a policy made without a dataset (benchmarks, synthetic tests)
SIM_NAMES = {"state_names": tuple(STATE_NAMES), "action_names": tuple(ACTION_NAMES)}


# "1" / "0": what cem_bf16=None (auto) means on a CPU, whatever the CPU has (e.g. to run the bf16
# planning path, and its tests, on a CPU without native bf16, or fp32 on one with it)
CPU_BF16_ENV = "ADVCURIO_CEM_BF16"


def auto_cpu_bf16() -> bool:
    """What ``cem_bf16=None`` picks on a CPU: ``ADVCURIO_CEM_BF16`` where set, else :func:`native_cpu_bf16`."""
    forced = os.environ.get(CPU_BF16_ENV, "").strip().lower()
    if forced in ("1", "true", "on"):
        return True
    if forced in ("0", "false", "off"):
        return False
    if forced:
        raise ValueError(f"{CPU_BF16_ENV}={forced!r}: set it to 1 (bf16 planning on a CPU) or 0 (fp32), or unset it")
    return native_cpu_bf16()


def native_cpu_bf16() -> bool:
    """True when this CPU computes bf16 natively (AVX512-BF16 or AMX), where oneDNN's bf16 convs
    are faster than fp32; elsewhere bf16 is emulated and slower."""
    try:
        return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    except (AttributeError, RuntimeError):  # private helpers: absent in other torch versions
        return False


def _flat_names(names) -> tuple[str, ...] | None:
    """A feature's names as a tuple: LeRobot lists them, older datasets as a dict of lists
    (``{"motors": [...]}``), read in order."""
    if not names:
        return None
    if isinstance(names, dict):
        return tuple(
            str(n) for group in names.values() for n in (group if isinstance(group, list | tuple) else [group])
        )
    return tuple(str(n) for n in names)


def semantics_example(state_names, action_names) -> str:
    """An example of the semantics flags for a dataset with these names: absolute targets where every
    action name is a ``.pos``, else delta motion; a gripper flag only where an action name says grip."""
    names = list(state_names or ())[:3] or ["state_0", "state_1"]
    actions = list(action_names or ())
    absolute = bool(actions) and all(str(a).endswith(".pos") for a in actions)
    parts = [
        f"--policy.action_mode={'absolute' if absolute else 'delta'}",
        f"--policy.position_features='[{','.join(names)}]'",
    ]
    if not absolute:
        parts.append(f"--policy.motion_per_action='[{','.join(['0.01'] * len(names))}]'")
    grip = next((i for i, a in enumerate(actions) if "grip" in str(a).lower()), None)
    if grip is not None and grip >= len(names):
        parts += [f"--policy.gripper_index={grip}", "--policy.gripper_range='[1,0]'"]
    return " ".join(parts)


@PreTrainedConfig.register_subclass("advcurio")
@dataclass
class AdvCurioConfig(PreTrainedConfig):
    """Configuration of :class:`AdvCurioPolicy`.

    The policy holds an action-conditioned flow video predictor M and a trajectory discriminator D,
    trained jointly by ``lerobot-train`` (one loss: D's GAN loss on detached predictions + M's
    ``l1_weight`` * L1 + ``adv_weight`` * adversarial loss through a parameter-detached D). Acting,
    it runs CEM over action sequences and executes the one whose predicted future D finds least
    realistic (adversarial curiosity).

    Fields a user usually changes: ``preset`` (model size), ``horizon``, ``l1_weight`` /
    ``adv_weight``, the learning rates, and the CEM budget (``cem_samples``, ``cem_iterations``).
    Input/output features come from the dataset (one camera, optional ``observation.state``,
    ``action``).

    Args:
        preset: model size of M and D: ``tiny`` (tests, CPU seconds), ``small`` (CPU hours),
            ``paper`` (RoboNet base scale, for a GPU).
        context_frames: C, ground-truth frames the predictor conditions on (RoboNet: 2).
        horizon: H, future frames predicted and scored (RoboNet training clips: 15 = 2 + 13; here 10).
        num_flows: flow fields per step (``None``: the preset's).
        predictor_widths: channel widths of the predictor's three levels (``None``: the preset's).
        discriminator_ndf: base width of D (``None``: the preset's; SAVP uses 32).
        ensemble_size: number of predictors K (differently initialised, trained on the same batches);
            K >= 2 enables the ``disagreement`` objective (the video analogue of MAX).
        l1_weight: weight of M's L1 reconstruction loss (SAVP: 100).
        adv_weight: weight of M's adversarial loss (SAVP: 0.1); 0 trains M with L1 only.
        discriminator_weight: weight of D's GAN loss; 0 stops training D.
        gan_loss: ``log`` (the paper's GAN objective, with logits) or ``lsgan``.
        d_label_smoothing: one-sided label smoothing of D's loss: real clips' target is
            1 - this (0: none).
        d_instance_noise: std of Gaussian noise added to every frame D sees in training (real and
            predicted, pixel units in [0, 1]; 0: none), so real and predicted clips overlap and D's
            gradients stay informative.
        scheduled_sampling_k: inverse-sigmoid decay constant of the probability of feeding
            ground-truth frames during training (RoboNet: 900 steps); 0 disables scheduled sampling.
        predictor_lr / predictor_betas: Adam settings of M's parameter group.
        discriminator_lr / discriminator_betas: Adam settings of D's group (SAVP: 2e-4, (0.5, 0.999)).
        grad_clip_norm: gradient clipping over all parameters (lerobot-train applies it).
        planning_objective: what ``select_action`` minimises: ``curiosity`` (D's realism of M's
            prediction, the paper), ``disagreement`` (minus the ensemble's variance), ``goal_distance``
            (pixel distance to the image set with ``policy.set_goal``) or ``random``.
        cem_samples: candidate action sequences per CEM iteration (``None``: the preset's, see
            ``CEM_PRESETS``: ``tiny`` 16, ``small`` 64, ``paper`` 200 as visual_foresight).
        cem_iterations: CEM refits (``None``: the preset's; ``paper`` 3 as visual_foresight).
        cem_elites: candidates kept to refit mean and std (``None``: the preset's; ``paper`` 10).
        cem_init_std: initial std of the sampling distribution, in normalised action units ([-1, 1]);
            1.0 is about the random collection policy's spread (visual_foresight starts CEM from the
            random-collection distribution), so curiosity chooses among random-like candidates.
        cem_min_std: floor of the std after each refit.
        cem_execute: ``best`` executes the best-scoring candidate of the last iteration
            (visual_foresight); ``mean`` the last refitted mean of the elites.
        cem_noise_correlation: AR(1) correlation of the sampling noise across action blocks
            (0 = independent; visual_foresight's correlated noise for smoother sequences).
        action_repeat: each sampled action is held this many steps (H must be a multiple).
        replan_interval: actions executed from each plan before replanning.
        cem_chunk_size: candidates scored per forward pass (bounds memory; same result as one batch).
            The default keeps a CPU chunk's activations in cache; raise it on a GPU
            (docs/benchmarks.md has the measurements).
        cem_workers: threads that score the candidates, each its own share with one torch thread
            (whole rollouts per core scale better on a CPU than splitting every small op across
            cores; same scores). 0 = one per CPU core this process claimed when it started (all free
            cores; fewer beside other jobs: ``lerobot_advcurio.threads``), 1 on a GPU.
        cem_bf16: score candidates under bf16 autocast. None (default) = where the hardware computes
            bf16 natively: a GPU with bf16, a CPU with AVX512-BF16 / AMX (speed-ups and how often
            bf16 and fp32 pick the same elites: docs/benchmarks.md). Only the convolutions run in
            bf16 (not the first, 3-channel ones); the rest stays fp32. ``false`` for exact fp32 scoring.
            On a CPU, the environment variable ``ADVCURIO_CEM_BF16=1`` / ``0`` decides what None means.
        normalization_mapping: LeRobot's own (un)normaliser steps: identities, because
            ``lerobot-train --policy.path`` replaces their stats with the fine-tuning data's.
        pinned_normalization_mapping: what the ``advcurio_pinned_(un)normalizer`` steps do, with the
            stats of the data the model was first trained on, kept through every fine-tune
            (state MEAN_STD; action MIN_MAX, so the planner works in [-1, 1] action units).
        action_mode: what the robot does with an action (the planner keeps candidates to what the
            robot will do). ``delta``: the first k action dims move the k ``position_features`` by
            ``motion_per_action`` state units per action unit, and the robot clips its target to the
            workspace after every step; ``absolute``: the first k action dims are targets of the
            ``position_features``, clipped to the workspace; ``none``: candidates are only bounded to
            the training data's action range. None (default): from the dataset's feature names when
            training starts: the sim's names give the sim's semantics (``SIM_SEMANTICS``: delta,
            x/y/z/yaw, 3 cm and 0.1 rad per unit, autograsp), other names ``none`` with one log line
            saying how to declare them. Declaring ``action_mode`` declares everything: no field is
            then filled from the sim.
        position_features: names of the ``observation.state`` entries the motion dims control, in
            action order (e.g. ``[ee_x.pos,ee_y.pos,ee_z.pos]``, or a joint arm's joint names).
        motion_per_action: ``delta`` mode: state units one action unit moves each position feature.
        workspace_low / workspace_high: the workspace of the position features (None: the training
            data's ``observation.state`` min / max, pinned at pretraining; a warning when that range
            is narrower than a few steps of motion).
        gripper_index: the action dim of the gripper (None: no gripper).
        gripper_range: the gripper action's (open, closed) values, which also give its polarity:
            the sim's is (-1, 1); an SO-101's absolute gripper with 0 = closed is (1, 0).
        autograsp_z: with RoboNet's autograsp primitive the robot sets the gripper itself: closed
            while the target height (the third position feature) is below this, open above it unless
            it is holding something (closed above the height already). The planner then samples
            only the other action dims and derives the gripper per step from each candidate's
            target height (visual_foresight's autograsp sampler). Only in ``delta`` mode with a
            declared gripper; None: the gripper is sampled like the rest.
        image_key: the camera the policy predicts (``observation.images.<name>``; None: the
            dataset's only camera, an error naming them when it has several).
        image_size: (height, width) of the frames M and D work on, multiples of 8 (None: the
            camera's size rounded down to them, e.g. 84x84 -> 80x80). Frames of any other size, in
            training, evaluation and rollout, are resized to cover it and centre-cropped, so a model
            trained at one size plans on frames of another.
        state_names / action_names: the dataset's names of the ``observation.state`` and ``action``
            entries, recorded when training starts (a fine-tune on data with other names is refused).
        channels_last: layout of the predictor's convolutions when planning. None (default) = auto:
            on a CPU scoring in fp32, the decoder's and the two lower conv-LSTMs' convolutions run
            channels-last (``"mixed"`` in ``FastFlowPredictor.set_planning_layout``; faster there),
            elsewhere the default layout. True = every convolution channels-last; false = the
            default layout. Same plans up to float rounding (measurements: docs/benchmarks.md).
    """

    # Inputs / normalisation
    n_obs_steps: int = 1
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )
    pinned_normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    # Models
    preset: str = "small"
    context_frames: int = 2
    horizon: int = 10
    num_flows: int | None = None
    predictor_widths: tuple[int, int, int] | None = None
    discriminator_ndf: int | None = None
    ensemble_size: int = 1

    # Losses
    l1_weight: float = 100.0
    adv_weight: float = 0.1
    discriminator_weight: float = 1.0
    gan_loss: str = "log"
    d_label_smoothing: float = 0.0
    d_instance_noise: float = 0.0
    scheduled_sampling_k: float = 900.0

    # Optimisation (two parameter groups)
    predictor_lr: float = 1e-3
    predictor_betas: tuple[float, float] = (0.9, 0.999)
    discriminator_lr: float = 2e-4
    discriminator_betas: tuple[float, float] = (0.5, 0.999)
    grad_clip_norm: float = 10.0

    # Curiosity planning (CEM)
    planning_objective: str = "curiosity"
    cem_samples: int | None = None
    cem_iterations: int | None = None
    cem_elites: int | None = None
    cem_init_std: float = CEMConfig.init_std
    cem_min_std: float = 0.05
    cem_execute: str = CEMConfig.execute
    cem_noise_correlation: float = 0.0
    action_repeat: int = 2
    replan_interval: int = 2
    cem_chunk_size: int = 64
    cem_workers: int = 0
    cem_bf16: bool | None = None
    channels_last: bool | None = None

    # The camera and frame size (None: the only camera; its size rounded down to multiples of 8).
    # Frames of another size are resized (and centre-cropped where the aspect differs) to image_size.
    image_key: str | None = None
    image_size: tuple[int, int] | None = None

    # What the robot will do: candidates inside the workspace, the gripper by the autograsp rule
    # (None everywhere: from the dataset's feature names when training starts, see the doc above)
    action_mode: str | None = None
    position_features: tuple[str, ...] | None = None
    motion_per_action: tuple[float, ...] | None = None
    workspace_low: tuple[float, ...] | None = None
    workspace_high: tuple[float, ...] | None = None
    gripper_index: int | None = None
    gripper_range: tuple[float, float] | None = None
    autograsp_z: float | None = None
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None

    def __post_init__(self):
        super().__post_init__()
        try:
            self._check()
        except ValueError as e:  # under lerobot-train & co. draccus would hide the reason
            from lerobot_advcurio.stock_cli import refuse

            refuse(e)

    def _check(self) -> None:
        if self.preset not in POLICY_PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}: valid presets are {', '.join(POLICY_PRESETS)}")
        # the CEM budget follows the model's size unless set: seconds per replan on 2 CPU cores for
        # tiny and small, the paper's budget for paper
        samples, iterations, elites = CEM_PRESETS[self.preset]
        if self.cem_elites is None:  # the preset's share of the samples
            self.cem_elites = min(elites, self.cem_samples or samples)
        self.cem_samples = samples if self.cem_samples is None else self.cem_samples
        self.cem_iterations = iterations if self.cem_iterations is None else self.cem_iterations
        if self.gan_loss not in GAN_LOSSES:
            raise ValueError(f"unknown gan_loss {self.gan_loss!r}: valid are {', '.join(GAN_LOSSES)}")
        if self.planning_objective not in OBJECTIVES:
            raise ValueError(
                f"unknown planning_objective {self.planning_objective!r}: valid are {', '.join(OBJECTIVES)}"
            )
        if self.ensemble_size < 1:
            raise ValueError(f"ensemble_size must be >= 1, got {self.ensemble_size}")
        if self.planning_objective == "disagreement" and self.ensemble_size < 2:
            raise ValueError("planning_objective=disagreement needs ensemble_size >= 2")
        if self.context_frames < 1 or self.horizon < 1:
            raise ValueError(f"context_frames and horizon must be >= 1, got {self.context_frames} and {self.horizon}")
        if self.action_repeat < 1 or self.horizon % self.action_repeat:
            raise ValueError(f"horizon ({self.horizon}) must be a multiple of action_repeat ({self.action_repeat})")
        if not 1 <= self.replan_interval <= self.horizon:
            raise ValueError(f"replan_interval must be in [1, horizon={self.horizon}], got {self.replan_interval}")
        if self.cem_workers < 0:
            raise ValueError(f"cem_workers must be >= 0 (0 = one per CPU thread), got {self.cem_workers}")
        self.cem_config()  # the planner validates its own settings
        if self.action_mode is not None or self.motion_per_action is not None:
            self.check_semantics()
        if not 0.0 <= self.d_label_smoothing < 0.5:
            raise ValueError(f"d_label_smoothing must be in [0, 0.5), got {self.d_label_smoothing}")
        for name in ("l1_weight", "adv_weight", "discriminator_weight", "d_instance_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    # ------------------------------------------------------------------ action semantics
    def resolve_semantics(self, state_names=None, action_names=None, check_action_dims: bool = True) -> None:
        try:
            self._resolve_semantics(state_names, action_names, check_action_dims)
        except ValueError as e:  # lerobot-train's traceback would bury the reason
            from lerobot_advcurio.stock_cli import refuse

            refuse(e)

    def _resolve_semantics(self, state_names, action_names, check_action_dims: bool) -> None:
        """Fill the action semantics left at None from the dataset's feature names (see
        ``action_mode``), record the names, and check the result (ValueError, one line each).

        Called when a policy is made with the training data's metadata (``lerobot-train``); a
        checkpoint's config holds the resolved fields, so a fine-tune or an evaluation keeps them.
        """
        state_names, action_names = _flat_names(state_names), _flat_names(action_names)
        if self.state_names is not None and state_names is not None and state_names != tuple(self.state_names):
            raise ValueError(
                f"the dataset's observation.state names {list(state_names)} differ from the ones this "
                f"policy was trained on {list(self.state_names)}: fine-tune on data of the same robot"
            )
        if self.action_names is not None and action_names is not None and action_names != tuple(self.action_names):
            sim = {tuple(ACTION_NAMES), tuple(LEGACY_ACTION_NAMES)}
            if not {action_names, tuple(self.action_names)} <= sim:  # the sim's names before and after a rename
                raise ValueError(
                    f"the dataset's action names {list(action_names)} differ from the ones this policy "
                    f"was trained on {list(self.action_names)}: fine-tune on data of the same robot"
                )
        self.state_names = self.state_names or state_names
        self.action_names = self.action_names or action_names
        if self.action_mode is None and self.motion_per_action is not None:
            # a checkpoint from before the semantics were declared: delta motion of state dims 0..k-1
            # (the sim's), gripper last
            self.action_mode = "delta"
            if self.autograsp_z is not None and self.gripper_index is None:
                self.gripper_index, self.gripper_range = self.action_dim - 1, (-1.0, 1.0)
        elif self.action_mode is None:
            names = self.state_names or ()
            sim_names = tuple(names[:5]) == tuple(STATE_NAMES) and (
                self.action_names is None
                or tuple(self.action_names) in {tuple(ACTION_NAMES), tuple(LEGACY_ACTION_NAMES)}
            )
            if sim_names:
                for key, value in SIM_SEMANTICS.items():
                    if getattr(self, key) is None:
                        setattr(self, key, value)
            else:
                self.action_mode = "none"
                logger.warning(
                    "advcurio: the dataset's state/action names are not the sim's, so planned actions are "
                    "only bounded to the data's action range; declare them to keep targets in a workspace, "
                    "e.g. %s (with your robot's values)",
                    semantics_example(self.state_names, self.action_names),
                )
        self.check_semantics(check_action_dims)

    def check_semantics(self, check_action_dims: bool = True) -> None:
        """ValueError (one line, naming the fix) where the declared action semantics do not fit."""
        mode = self.action_mode
        if mode is None:
            mode = "delta" if self.motion_per_action is not None else None
        if mode is not None and mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {mode!r}: valid are {', '.join(ACTION_MODES)}")
        k = self.position_dims()
        if mode == "delta":
            if self.motion_per_action is None:
                raise ValueError("action_mode=delta needs --policy.motion_per_action (state units per action unit)")
            if any(not v > 0 for v in self.motion_per_action) or not self.motion_per_action:
                raise ValueError(
                    f"motion_per_action must be positive state units per action unit, got {self.motion_per_action}"
                )
            if self.position_features is not None and len(self.position_features) != len(self.motion_per_action):
                raise ValueError(
                    f"motion_per_action has {len(self.motion_per_action)} values for "
                    f"{len(self.position_features)} position_features: give one per feature"
                )
        if mode == "absolute" and not self.position_features:
            raise ValueError("action_mode=absolute needs --policy.position_features (the state names the targets set)")
        if mode in ("delta", "absolute"):
            for name in ("workspace_low", "workspace_high"):
                value = getattr(self, name)
                if value is not None and len(value) != k:
                    raise ValueError(f"{name} needs {k} values (one per position feature), got {list(value)}")
            lows, highs = self.workspace_low, self.workspace_high
            if lows is not None and highs is not None and any(lo >= hi for lo, hi in zip(lows, highs, strict=True)):
                raise ValueError(f"workspace_low {list(lows)} must be below workspace_high {list(highs)} in every dim")
        if self.gripper_range is not None and (
            len(self.gripper_range) != 2 or self.gripper_range[0] == self.gripper_range[1]
        ):
            raise ValueError(f"gripper_range is (open, closed), two different values, got {self.gripper_range}")
        if self.gripper_index is not None and self.gripper_range is None:
            raise ValueError("gripper_index needs --policy.gripper_range='[open,closed]' (its polarity)")
        if self.autograsp_z is not None:
            if mode != "delta" or k < 3:
                raise ValueError(
                    "autograsp_z needs action_mode=delta with x, y, z position features (the rule follows the "
                    "target height, the third one)"
                )
            if self.gripper_index is None and self.action_mode is not None:  # None: an older config, gripper last
                raise ValueError("autograsp_z needs --policy.gripper_index and --policy.gripper_range")
        # (loading a checkpoint names an action-size mismatch itself, more plainly)
        if check_action_dims and self.output_features and self.action_feature is not None:
            a = self.action_dim
            if mode in ("delta", "absolute") and k > a:
                raise ValueError(f"{k} position features for {a}-D actions: the first {k} action dims must move them")
            if self.gripper_index is not None:
                if not 0 <= self.gripper_index < a:
                    raise ValueError(f"gripper_index {self.gripper_index} is outside the {a}-D action")
                if mode in ("delta", "absolute") and self.gripper_index < k:
                    raise ValueError(
                        f"gripper_index {self.gripper_index} is one of the {k} motion dims (0..{k - 1}): "
                        "the first action dims move the position features"
                    )
        if self.position_features is not None and self.state_names is not None:
            missing = [n for n in self.position_features if n not in self.state_names]
            if missing:
                raise ValueError(
                    f"position_features {missing} are not in the dataset's observation.state names "
                    f"{list(self.state_names)}"
                )

    def position_dims(self) -> int:
        """How many state entries the motion dims control (0 without projection)."""
        if self.position_features is not None:
            return len(self.position_features)
        return len(self.motion_per_action) if self.motion_per_action is not None else 0

    def position_indices(self) -> list[int] | None:
        """The ``observation.state`` indices of the position features (None: no projection).

        Without recorded state names (a checkpoint from before they were recorded), state dims
        0..k-1, as such checkpoints were planned.
        """
        if self.action_mode not in ("delta", "absolute") and not (
            self.action_mode is None and self.motion_per_action is not None
        ):
            return None
        k = self.position_dims()
        if self.position_features is not None and self.state_names is not None:
            return [list(self.state_names).index(n) for n in self.position_features]
        if self.position_features is not None and self.state_dim:
            raise ValueError(
                "position_features are names, and this policy has no observation.state names recorded: "
                "train it from a LeRobot dataset (lerobot-train) or set state_names"
            )
        return list(range(k))

    def cem_workers_for(self, device: torch.device | str | None = None) -> int:
        """Scoring threads: ``cem_workers``, or for 0 one per core this process claimed (1 on a GPU;
        ``lerobot_advcurio.threads``)."""
        if self.cem_workers > 0:
            return self.cem_workers
        if device is not None and torch.device(device).type != "cpu":
            return 1
        return claimed_threads()

    def planning_bf16(self, device: torch.device | str) -> bool:
        """Whether planning scores under bf16 autocast on ``device`` (``cem_bf16``, None = auto)."""
        device = torch.device(device)
        if device.type not in ("cpu", "cuda"):
            return False
        if self.cem_bf16 is not None:
            return bool(self.cem_bf16)
        if device.type == "cuda":
            return torch.cuda.is_bf16_supported()
        # on CPUs without native bf16 it is emulated and slower than fp32
        return auto_cpu_bf16()

    def planning_layout(self, device: torch.device | str) -> str:
        """The predictor's convolution layout for planning on ``device`` (see ``channels_last``)."""
        if self.channels_last is not None:
            return "channels_last" if self.channels_last else "default"
        device = torch.device(device)
        return "mixed" if device.type == "cpu" and not self.planning_bf16(device) else "default"

    def cem_config(self, device: torch.device | str | None = None) -> CEMConfig:
        """The planner's settings (raises ValueError on inconsistent ``cem_*`` fields)."""
        return CEMConfig(
            # random scores cost nothing to parallelise, and drawn in one thread they follow the
            # torch seed (threads would draw from the global generator in a racy order)
            workers=1 if self.planning_objective == "random" else self.cem_workers_for(device),
            samples=self.cem_samples,
            iterations=self.cem_iterations,
            elites=self.cem_elites,
            init_std=self.cem_init_std,
            min_std=self.cem_min_std,
            repeat=self.action_repeat,
            chunk_size=self.cem_chunk_size,
            noise_correlation=self.cem_noise_correlation,
            execute=self.cem_execute,
        )

    # ------------------------------------------------------------------ features
    def validate_features(self) -> None:
        """Check the dataset's features and fix the camera and frame size (ValueError, one line)."""
        images = self.image_features
        if not images:
            raise ValueError(
                "the advcurio policy needs a camera feature (observation.images.*) in the dataset, found none; "
                "collect with advcurio-collect or record with a camera"
            )
        if self.image_key is None:
            if len(images) > 1:
                raise ValueError(
                    f"the dataset has {len(images)} cameras ({', '.join(images)}): the advcurio policy predicts "
                    f"one, pick it with --policy.image_key={next(iter(images))}"
                )
            self.image_key = next(iter(images))
        elif self.image_key not in images:
            raise ValueError(
                f"--policy.image_key={self.image_key} is not a camera of the dataset; its cameras: {', '.join(images)}"
            )
        # the other cameras are not inputs (the policy reads one; LeRobot accepts a subset)
        self.input_features = {
            k: v for k, v in self.input_features.items() if v.type is not FeatureType.VISUAL or k == self.image_key
        }
        shape = images[self.image_key].shape
        if len(shape) != 3 or shape[0] != 3:
            raise ValueError(f"the camera feature must be an RGB image (3, H, W), got shape {tuple(shape)}")
        if self.image_size is None:  # the camera's size, rounded down to what the predictor takes
            self.image_size = (max(8, int(shape[1]) // 8 * 8), max(8, int(shape[2]) // 8 * 8))
        self.image_size = tuple(int(v) for v in self.image_size)
        h, w = self.image_size
        if len(self.image_size) != 2 or h < 8 or w < 8 or h % 8 or w % 8:
            near = ",".join(str(max(8, round(v / 8) * 8)) for v in self.image_size)
            raise ValueError(
                f"image_size {list(self.image_size)} cannot be used by the predictor: both sides must be "
                f"multiples of 8 (it halves a frame three times); e.g. --policy.image_size=[{near}]"
            )
        if self.action_feature is None:
            raise ValueError("the dataset has no 'action' feature; the advcurio policy is action-conditioned")
        for key, ft in (self.input_features or {}).items():
            if ft.type is FeatureType.STATE and key != "observation.state":
                raise ValueError(f"unsupported state feature {key!r}: only 'observation.state' is used")

    @property
    def action_dim(self) -> int:
        return int(self.action_feature.shape[0])

    @property
    def state_dim(self) -> int:
        ft = self.robot_state_feature
        return int(ft.shape[0]) if ft is not None else 0

    # ------------------------------------------------------------------ LeRobot hooks
    @property
    def observation_delta_indices(self) -> list[int]:
        # context frames t-(C-1) .. t, then the H future frames t+1 .. t+H
        return list(range(-(self.context_frames - 1), self.horizon + 1))

    @property
    def action_delta_indices(self) -> list[int]:
        # action i drives frame i -> i+1: C-1 context transitions + H future ones
        return list(range(-(self.context_frames - 1), self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        # The per-group lr/betas come from get_optim_params(); this sets the defaults and clipping.
        return AdamConfig(lr=self.predictor_lr, betas=self.predictor_betas, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None
