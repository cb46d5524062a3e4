"""``AdvCurioPolicy``: LeRobot adapter around the pure-torch predictor, discriminator and CEM planner.

Training (``forward``) returns one loss for lerobot-train's single optimizer::

    loss = discriminator_weight * D_loss(real, M(c, a).detach())
         + l1_weight * L1(M(c, a), future) + adv_weight * G_adv(D_detached(c, a, M(c, a)))

where ``D_detached`` is D called with detached parameters (``torch.func.functional_call``), so one
backward gives D exactly the gradient of its own loss and M exactly the gradient of its own loss.

Acting (``select_action``) is adversarial curiosity: CEM over action sequences minimising D's
realism score of M's predicted future, gradient-free (lerobot-eval runs it under inference mode).
Candidates are what the robot will do: each one's cumulative motion is clipped to the workspace
and, with autograsp, the gripper follows the autograsp rule (``planning/feasible.py``). For that
the policy keeps the stats of the data it was first trained on (buffers ``stats_*``, the same
stats as its pinned normaliser), so it can read states and actions in robot units.
"""

from __future__ import annotations

import json
import logging
from collections import deque
from collections.abc import Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import torch
from lerobot.configs import NormalizationMode
from lerobot.policies import ChunkPolicySpec, ExecutionMode
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_advcurio.models import (
    DISCRIMINATOR_PRESETS,
    ContextEncoding,
    DiscriminatorConfig,
    PredictorConfig,
    call_detached,
    discriminator_loss,
    generator_adversarial_loss,
    realism,
    scheduled_sampling_prob,
)
from lerobot_advcurio.models.fast import FastFlowPredictor, FastTrajectoryDiscriminator
from lerobot_advcurio.planning import cem_plan, curiosity, disagreement, goal_distance, random_scores
from lerobot_advcurio.planning.cem import Problem, cem_plan_each
from lerobot_advcurio.planning.feasible import autograsp_grip, project_motion
from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig
from lerobot_advcurio.stock_cli import mismatch_advice, refuse
from lerobot_advcurio.threads import claim as claim_threads

logger = logging.getLogger(__name__)
# set while from_pretrained builds a policy (its weight load checks the action size)
_LOADING: ContextVar[bool] = ContextVar("advcurio_loading", default=False)

STATE_KEY = OBS_STATE  # LeRobot's batch keys
ACTION_KEY = ACTION
# the training data's stats the planner reads states and actions with (pinned at pretraining)
STAT_BUFFERS = {
    "stats_state_mean": (STATE_KEY, "mean"),
    "stats_state_std": (STATE_KEY, "std"),
    "stats_state_min": (STATE_KEY, "min"),
    "stats_state_max": (STATE_KEY, "max"),
    "stats_action_min": (ACTION_KEY, "min"),
    "stats_action_max": (ACTION_KEY, "max"),
}
EPS = 1e-8  # LeRobot's normaliser's
# what reset clears: one episode's frames, states, past actions and queued actions
HISTORY = ("_frames", "_states", "_past_actions", "_queue")


def _with_prefix(feasible, prefix: Tensor, sampled_dims: int, gripper_index: int | None):
    """``feasible`` with every candidate's first d steps set to ``prefix`` (B, d, A): before the
    projection (so the later targets follow from the prefix's) and exactly after it."""
    d, full_dims = prefix.shape[1], prefix.shape[2]
    sampled = prefix
    if sampled_dims < full_dims:  # the gripper is not sampled (autograsp): drop its column
        keep = [i for i in range(full_dims) if i != gripper_index]
        sampled = prefix[..., keep]

    def with_prefix(samples: Tensor, index: Tensor) -> Tensor:
        samples = samples.clone()
        samples[:, :d] = sampled[index].to(samples.dtype)
        out = samples if feasible is None else feasible(samples, index)
        out = out.clone()
        out[:, :d] = prefix[index].to(out.dtype)
        return out

    return with_prefix


def fit_frames(frames: Tensor, size) -> Tensor:
    """Frames (..., 3, h, w) at ``size`` (H, W): unchanged when they have it, else resized (bilinear,
    antialiased) to cover it and centre-cropped, so the aspect ratio is kept."""
    h, w = frames.shape[-2:]
    big_h, big_w = int(size[0]), int(size[1])
    if (h, w) == (big_h, big_w):
        return frames
    scale = max(big_h / h, big_w / w)
    nh, nw = max(big_h, round(h * scale)), max(big_w, round(w * scale))
    flat = frames.reshape(-1, *frames.shape[-3:]).float()
    flat = torch.nn.functional.interpolate(flat, size=(nh, nw), mode="bilinear", antialias=True, align_corners=False)
    top, left = (nh - big_h) // 2, (nw - big_w) // 2
    flat = flat[..., top : top + big_h, left : left + big_w]
    return flat.reshape(*frames.shape[:-2], big_h, big_w).to(frames.dtype)


def _normalise(x: Tensor, mode: NormalizationMode, lo: Tensor, hi: Tensor, inverse: bool = False) -> Tensor:
    """LeRobot's MEAN_STD (``lo, hi`` = mean, std) or MIN_MAX (min, max) scaling, or its inverse."""
    if mode is NormalizationMode.MEAN_STD:
        return x * hi + lo if inverse else (x - lo) / (hi + EPS)
    if mode is NormalizationMode.MIN_MAX:
        span = torch.where(hi - lo == 0, torch.full_like(hi, EPS), hi - lo)
        return (x + 1) / 2 * span + lo if inverse else 2 * (x - lo) / span - 1
    if mode is NormalizationMode.IDENTITY:
        return x
    raise ValueError(f"the planner reads states and actions in MEAN_STD, MIN_MAX or IDENTITY units, not {mode}")


class AdvCurioPolicy(PreTrainedPolicy):
    """M (the action-conditioned video predictor) and D (the trajectory discriminator), trained
    jointly by ``lerobot-train`` (:meth:`forward`: M's L1 + the GAN terms, D's loss), and a CEM
    planner that acts with them (:meth:`select_action`: the action sequence minimising the
    configured ``planning_objective``, curiosity = D's realism of M's predicted future).

    ``pin_stats`` keeps the normalisation of the data M was first trained on through fine-tunes;
    ``set_goal`` sets the goal image of the ``goal_distance`` objective. See :class:`AdvCurioConfig`
    for every setting.
    """

    config_class = AdvCurioConfig
    name = "advcurio"

    def __init__(self, config: AdvCurioConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        # the action semantics left at None follow the dataset's feature names (lerobot-train)
        features = getattr(dataset_meta, "features", None) or {}
        config.resolve_semantics(
            (features.get(STATE_KEY) or {}).get("names"),
            (features.get(ACTION_KEY) or {}).get("names"),
            check_action_dims=not _LOADING.get(),
        )
        self.config = config
        # this process's torch thread count, fixed once from the cores that are free (lerobot-train,
        # -eval and -rollout construct the policy before their first step)
        claim_threads()
        overrides = {}
        if config.num_flows is not None:
            overrides["num_flows"] = config.num_flows
        if config.predictor_widths is not None:
            overrides["widths"] = tuple(config.predictor_widths)
        predictor_cfg = PredictorConfig.from_preset(
            config.preset,
            image_size=config.image_size,
            action_dim=config.action_dim,
            state_dim=config.state_dim,
            context_frames=config.context_frames,
            **overrides,
        )
        # The fast-path subclasses: the reference modules (same parameters and checkpoint keys) whose
        # calls without autograd (planning, evaluation) take the faster code of models/fast/.
        self.predictor = FastFlowPredictor(predictor_cfg)
        # Further ensemble members (differently initialised); empty for ensemble_size=1.
        self.extra_predictors = nn.ModuleList(FastFlowPredictor(predictor_cfg) for _ in range(config.ensemble_size - 1))
        d_kwargs = dict(DISCRIMINATOR_PRESETS[config.preset])
        if config.discriminator_ndf is not None:
            d_kwargs["ndf"] = config.discriminator_ndf
        d_kwargs["loss"] = config.gan_loss
        self.discriminator = FastTrajectoryDiscriminator(
            DiscriminatorConfig(
                image_size=config.image_size,
                action_dim=config.action_dim,
                context_frames=config.context_frames,
                horizon=config.horizon,
                **d_kwargs,
            )
        )
        # Training steps seen (drives scheduled sampling); saved with the weights so resuming continues.
        self.register_buffer("train_steps", torch.zeros((), dtype=torch.long))
        # The stats of the data the model is first trained on; a fine-tune loads the pretrained ones.
        for name, (key, _) in STAT_BUFFERS.items():
            dim = config.state_dim if key == STATE_KEY else config.action_dim
            self.register_buffer(name, torch.full((dim,), float("nan")))
        if dataset_stats is not None:
            self.pin_stats(dataset_stats)
            narrow = self.narrow_workspace() if not config.pretrained_path else []
            if narrow:
                logger.warning(
                    "advcurio: the workspace of %s is the training data's range, narrower than two steps of "
                    "motion; give the robot's with --policy.workspace_low / --policy.workspace_high",
                    ", ".join(narrow),
                )
        self.last_plan_info: dict[str, float] = {}
        self._goal: Tensor | None = None
        self.reset()

    @property
    def ensemble(self) -> list[FastFlowPredictor]:
        return [self.predictor, *self.extra_predictors]

    def set_goal(self, goal_image: Tensor | None) -> None:
        """Goal image (B, 3, H, W) in [0, 1] for ``planning_objective=goal_distance``."""
        self._goal = goal_image

    def pin_stats(self, stats: dict) -> None:
        """Set the stats the planner reads states and actions with (``dataset.meta.stats`` layout).

        Called with the training data's stats when a policy is first made; a fine-tune loads the
        pretrained ones over them. Use the same stats as the pinned normaliser's.
        """
        for name, (key, stat) in STAT_BUFFERS.items():
            if key in stats and stat in stats[key]:
                value = torch.as_tensor(stats[key][stat], dtype=torch.float32).reshape(-1)
                if value.shape == getattr(self, name).shape:
                    getattr(self, name).copy_(value)

    # ------------------------------------------------------------------ LeRobot API
    @classmethod
    def from_pretrained(cls, *args, **kwargs):
        """LeRobot's, with the semantics' action-size checks left to the weight load (which names a
        checkpoint-versus-data mismatch plainly)."""
        token = _LOADING.set(True)
        try:
            return super().from_pretrained(*args, **kwargs)
        finally:
            _LOADING.reset(token)

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """Load weights strictly: a checkpoint that does not fit this policy is a clear error.

        A checkpoint without the ``stats_*`` buffers (made before they existed) loads with them
        unknown: its planner then bounds candidates to [-1, 1] only.
        """
        from safetensors import safe_open
        from safetensors.torch import load_file

        with safe_open(model_file, framework="pt") as f:
            saved = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118
        own = {k: tuple(v.shape) for k, v in model.state_dict().items() if k in saved or k not in STAT_BUFFERS}
        if saved != own:
            ckpt_cfg = Path(model_file).with_name("config.json")
            ckpt_dim = None
            if ckpt_cfg.is_file():
                ckpt_dim = json.loads(ckpt_cfg.read_text()).get("output_features", {}).get(ACTION_KEY, {})
                ckpt_dim = (ckpt_dim.get("shape") or [None])[0]
            if ckpt_dim is not None and ckpt_dim != model.config.action_dim:
                refuse(
                    ValueError(
                        f"action dimension mismatch: the checkpoint {Path(model_file).parent} was trained with "
                        f"{ckpt_dim}-D actions but this env/dataset has {model.config.action_dim}-D actions; "
                        + mismatch_advice(ckpt_dim)
                    )
                )
            diff = sorted(set(saved) ^ set(own)) or [k for k in own if saved[k] != own[k]]
            refuse(
                ValueError(
                    f"checkpoint {model_file} does not fit this policy (preset/image size/widths differ), "
                    f"first mismatching tensors: {diff[:3]}"
                )
            )
        device = "cpu" if map_location in (None, "mps") else map_location
        missing, unexpected = model.load_state_dict(load_file(model_file, device=str(device)), strict=False)
        if unexpected or set(missing) - set(STAT_BUFFERS):
            raise ValueError(
                f"checkpoint {model_file} does not fit this policy: missing {missing}, unexpected {unexpected}"
            )
        return model

    def get_optim_params(self) -> list[dict]:
        c = self.config
        return [
            {
                "params": [p for m in self.ensemble for p in m.parameters()],
                "lr": c.predictor_lr,
                "betas": tuple(c.predictor_betas),
                "name": "predictor",
            },
            {
                "params": list(self.discriminator.parameters()),
                "lr": c.discriminator_lr,
                "betas": tuple(c.discriminator_betas),
                "name": "discriminator",
            },
        ]

    def reset(self) -> None:
        """Clear the frame/state/action history and the action queue (call at episode start)."""
        c = self.config
        self._frames: deque[Tensor] = deque(maxlen=c.context_frames)
        self._states: deque[Tensor] = deque(maxlen=c.context_frames)
        self._past_actions: deque[Tensor] = deque(maxlen=max(c.context_frames - 1, 1))
        self._queue: deque[Tensor] = deque()

    # ------------------------------------------------------------------ training
    def _split(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        c = self.config
        frames = fit_frames(batch[c.image_key], c.image_size)
        n_frames = c.context_frames + c.horizon
        if frames.ndim != 5 or frames.shape[1] != n_frames:
            raise ValueError(
                f"expected {c.image_key} of shape (B, {n_frames}, 3, H, W) (context + horizon frames from "
                f"the policy's delta_timestamps), got {tuple(frames.shape)}"
            )
        actions = batch[ACTION_KEY]
        if actions.shape[-1] != c.action_dim:
            raise ValueError(f"batch actions have dimension {actions.shape[-1]}, the policy expects {c.action_dim}")
        b = frames.shape[0]
        states = batch.get(STATE_KEY)
        if c.state_dim == 0 or states is None:
            states = frames.new_zeros(b, n_frames, 0)
        future_pad = batch.get(f"{c.image_key}_is_pad")
        future_valid = (
            ~future_pad[:, c.context_frames :]
            if future_pad is not None
            else torch.ones(b, c.horizon, dtype=torch.bool, device=frames.device)
        )
        action_pad = batch.get(f"{ACTION_KEY}_is_pad")
        if action_pad is not None:  # a padded action makes the step it drives invalid
            future_valid = future_valid & ~action_pad[:, c.context_frames - 1 :]
        return {
            "context": frames[:, : c.context_frames],
            "future": frames[:, c.context_frames :],
            "actions": actions,
            "states": states[:, : c.context_frames],
            "valid": future_valid,
        }

    def _d_detached(self, frames: Tensor, actions: Tensor) -> Tensor:
        """D's logits with D's parameters detached: gradients reach only the inputs (M's predictions).

        D runs in eval mode here so spectral norm does not take a second power-iteration step
        (it already took one on the real/fake pass of this training step).
        """
        was_training = self.discriminator.training
        self.discriminator.eval()
        try:
            return call_detached(self.discriminator, frames, actions)
        finally:
            self.discriminator.train(was_training)

    def _d_noise(self, frames: Tensor, generator: torch.Generator | None) -> Tensor:
        """Instance noise on D's training inputs (``d_instance_noise``; none in eval mode)."""
        sigma = self.config.d_instance_noise
        if sigma <= 0 or not self.training:
            return frames
        noise = torch.randn(frames.shape, generator=generator, device=frames.device, dtype=frames.dtype)
        return frames + sigma * noise

    def compute_losses(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> dict:
        """All loss terms as tensors (``d_loss`` and ``predictor_loss`` carry the gradients)."""
        c = self.config
        x = self._split(batch)
        step = int(self.train_steps)
        sample_prob = (
            scheduled_sampling_prob(step, c.scheduled_sampling_k)
            if self.training and c.scheduled_sampling_k > 0
            else 0.0
        )
        preds = [
            member(
                x["context"],
                x["actions"],
                x["states"],
                future_frames=x["future"],
                sample_prob=sample_prob,
                generator=generator,
            )
            for member in self.ensemble
        ]
        pred = preds[0]
        valid = x["valid"].to(pred.dtype)  # (B, H)
        per_step = valid[:, :, None, None, None]
        denom = per_step.sum().clamp_min(1.0) * pred[0, 0].numel()
        l1s = [((p - x["future"]).abs() * per_step).sum() / denom for p in preds]
        l1 = torch.stack(l1s).mean()
        mse = ((pred - x["future"]).square() * per_step).sum() / denom
        # D sees whole trajectories only: samples with a padded step are masked out.
        traj_weight = valid.all(dim=1).to(pred.dtype)
        zero = pred.new_zeros(())
        d_loss = g_adv = zero
        d_real = d_fake = float("nan")
        if c.discriminator_weight > 0 or c.adv_weight > 0:
            real_frames = torch.cat([x["context"], x["future"]], dim=1)
            fake_frames = torch.cat([x["context"], pred], dim=1)
            if c.discriminator_weight > 0:
                logits = self.discriminator(
                    self._d_noise(torch.cat([real_frames, fake_frames.detach()]), generator),
                    torch.cat([x["actions"], x["actions"]]),
                )
                real_logits, fake_logits = logits.chunk(2)
                d_loss = discriminator_loss(
                    real_logits,
                    fake_logits,
                    kind=c.gan_loss,
                    real_weight=traj_weight,
                    fake_weight=traj_weight,
                    real_target=1.0 - c.d_label_smoothing,
                )
                with torch.no_grad():
                    d_real = float(realism(real_logits, c.gan_loss).mean())
                    d_fake = float(realism(fake_logits, c.gan_loss).mean())
            if c.adv_weight > 0:  # every ensemble member tries to fool D
                k = len(preds)
                all_fake = torch.cat([torch.cat([x["context"], p], dim=1) for p in preds])
                g_adv = generator_adversarial_loss(
                    self._d_detached(self._d_noise(all_fake, generator), x["actions"].repeat(k, 1, 1)),
                    kind=c.gan_loss,
                    weight=traj_weight.repeat(k),
                )
        # summed over members, so each member gets the gradient it would get alone
        predictor_loss = len(preds) * (c.l1_weight * l1 + c.adv_weight * g_adv)
        return {
            "l1": l1,
            "mse": mse,
            "d_loss": d_loss,
            "g_adv": g_adv,
            "d_real": d_real,
            "d_fake": d_fake,
            "predictor_loss": predictor_loss,
            "sample_prob": sample_prob,
            "pred": pred,
        }

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        losses = self.compute_losses(batch)
        for name in ("l1", "d_loss", "g_adv"):
            value = losses[name]
            if not torch.isfinite(value):
                raise FloatingPointError(
                    f"non-finite {name} loss ({float(value.detach())}) at training step {int(self.train_steps)}; "
                    "check the data for NaNs or lower the learning rates"
                )
        loss = self.config.discriminator_weight * losses["d_loss"] + losses["predictor_loss"]
        if self.training:
            self.train_steps += 1
        info = {
            k: float(torch.as_tensor(losses[k]).detach())
            for k in ("l1", "mse", "d_loss", "g_adv", "d_real", "d_fake", "sample_prob")
        }
        return loss, info

    # ------------------------------------------------------------------ scoring
    def _planning_autocast(self, device: torch.device):
        return torch.autocast(device.type, dtype=torch.bfloat16, enabled=self.config.planning_bf16(device))

    @torch.no_grad()
    def encode_context(self, context: Tensor, past_actions: Tensor, states: Tensor) -> list[ContextEncoding]:
        """Encode the context once per batch element for scoring many candidates from it.

        One encoding per predictor the objective uses (the whole ensemble for ``disagreement``).
        """
        c = self.config
        layout = c.planning_layout(context.device)
        if getattr(self, "_planning_layout", None) != layout:
            for member in self.ensemble:
                member.set_planning_layout(layout)
            self._planning_layout = layout
        if c.planning_objective == "random":
            return []
        members = self.ensemble if c.planning_objective == "disagreement" else [self.predictor]
        with self._planning_autocast(context.device):
            return [m.encode_context(context, past_actions, states) for m in members]

    @torch.no_grad()
    def score_candidates(
        self,
        encodings: list[ContextEncoding],
        context: Tensor,
        past_actions: Tensor,
        candidates: Tensor,
        index: Tensor | None = None,
    ) -> Tensor:
        """The planning objective (lower is better) of each candidate, (N,).

        ``encodings`` come from :meth:`encode_context` on ``context`` (B, C, 3, H, W) and
        ``past_actions`` (B, C - 1, A); ``candidates`` (N, H, A) are future actions and ``index``
        (N,) their batch elements (None: N == B). ``curiosity``: D's realism score of M's
        predictions (lower = less realistic = more curious).
        """
        c = self.config
        if c.planning_objective == "random":
            return random_scores(candidates.shape[0], device=candidates.device)
        with self._planning_autocast(candidates.device):
            if c.planning_objective == "disagreement":
                preds = torch.stack(
                    [m.rollout(e, candidates, index) for m, e in zip(self.ensemble, encodings, strict=True)]
                )
                return disagreement(preds)
            if c.planning_objective == "goal_distance":
                if self._goal is None:
                    raise RuntimeError("planning_objective=goal_distance needs policy.set_goal(goal_image) first")
                goal = self._goal if index is None else self._goal[index]
                return goal_distance(self.predictor.rollout(encodings[0], candidates, index), goal)
            # D's first layer is per frame: the context frames' features are computed for the B
            # contexts, not for each of the N candidates, and each predicted frame's as it comes
            # (no stacked copy of the predictions); same logits as D on the whole clip
            d = self.discriminator
            frames = self.predictor.rollout(encodings[0], candidates, index, stack=False)
            features = d.frame_features([context] + [f.to(context.dtype)[:, None] for f in frames])
            if index is not None and context.shape[0] == 1:  # one context: broadcast views, no copies
                features[0] = features[0].expand(index.shape[0], -1, -1, -1, -1)
                past_actions = past_actions.expand(index.shape[0], -1, -1)
            elif index is not None:
                features[0], past_actions = features[0][index], past_actions[index]
            logits = d.score_features(features, torch.cat([past_actions, candidates], dim=1))
        # ranked by D's fp32 logit (its last layer runs in fp32): realism is monotone in it, and
        # log-loss realism, sigmoid(logit), saturates to ties at the logits a trained D gives
        return curiosity(logits.float())

    @torch.no_grad()
    def score(self, context: Tensor, actions: Tensor, states: Tensor) -> Tensor:
        """The planning objective of N aligned inputs: context (N, C, ...), actions (N, C - 1 + H, A)."""
        past, future = actions[:, : self.config.context_frames - 1], actions[:, self.config.context_frames - 1 :]
        return self.score_candidates(self.encode_context(context, past, states), context, past, future)

    # ------------------------------------------------------------------ acting
    def _observe(self, batch: dict[str, Tensor]) -> None:
        c = self.config
        frame = batch[c.image_key]
        if frame.ndim == 5:  # (B, T, 3, H, W) from a loader: keep the newest
            frame = frame[:, -1]
        # LeRobot's env-observation conversion permutes HWC images to CHW without copying; a
        # permuted (channels-last strided) frame would make every conv of every candidate reorder
        # its input (measured: ~10x slower planning on CPU).
        frame = fit_frames(frame, self.config.image_size).contiguous()
        state = batch.get(STATE_KEY)
        if c.state_dim == 0:
            state = frame.new_zeros(frame.shape[0], 0)
        elif state is None:
            raise ValueError(
                f"the observation has no '{STATE_KEY}' but the policy was trained with a "
                f"{c.state_dim}-D state; got keys {sorted(batch)}"
            )
        elif state.ndim == 3:
            state = state[:, -1]
        if not self._frames:
            for _ in range(c.context_frames):  # start of an episode: repeat the first frame
                self._frames.append(frame)
                self._states.append(state)
            for _ in range(self._past_actions.maxlen):
                self._past_actions.append(frame.new_zeros(frame.shape[0], c.action_dim))
        else:
            self._frames.append(frame)
            self._states.append(state)

    def supports_rtc(self) -> bool:
        """LeRobot's background (RTC) inference may call :meth:`predict_action_chunk` with the
        actions still to execute (``lerobot-rollout --inference.type=rtc``)."""
        return True

    def chunk_inference_spec(self) -> ChunkPolicySpec:
        """What LeRobot's chunk runners (local RTC, ``lerobot-policy-server``) may expect: plans of
        ``horizon`` actions from the current observation alone, ``replan_interval`` of them executed
        per plan. Only the RTC call form is declared: a plain chunk call (no ``inference_delay``)
        plans from the history that :meth:`select_action` keeps, which a runner never updates."""
        c = self.config
        return ChunkPolicySpec(
            prediction_steps=c.horizon, execution_steps=c.replan_interval, modes=(ExecutionMode.RTC_GUIDED,)
        )

    @torch.no_grad()
    def predict_action_chunk(
        self,
        batch: dict[str, Tensor],
        inference_delay: int | None = None,
        prev_chunk_left_over: Tensor | None = None,
        **kwargs,
    ) -> Tensor:
        """Curiosity plan (B, H, A) in normalised action units.

        From :meth:`select_action`: for the current history. From LeRobot's RTC engine (which runs
        this in a background thread while the robot executes the previous chunk): for the newest
        observation alone, with the first ``inference_delay`` actions fixed to
        ``prev_chunk_left_over`` (what the robot executes while this plan is made), so every
        candidate is scored from where those committed actions leave the robot.
        """
        c = self.config
        rtc = inference_delay is not None or prev_chunk_left_over is not None
        if rtc:  # the engine's calls are not one control step apart: a fresh context each time
            for history in (self._frames, self._states, self._past_actions):
                history.clear()
            self._observe(batch)
        elif not self._frames:
            self._observe(batch)
        context = torch.stack(list(self._frames), dim=1)  # (B, C, 3, H, W)
        states = torch.stack(list(self._states), dim=1)  # (B, C, S)
        past = torch.stack(list(self._past_actions), dim=1)[:, : c.context_frames - 1]  # (B, C-1, A)
        prefix = None
        if rtc and prev_chunk_left_over is not None and inference_delay:
            left = prev_chunk_left_over if prev_chunk_left_over.ndim == 3 else prev_chunk_left_over[None]
            d = min(int(inference_delay), left.shape[1], c.horizon)
            if d > 0:
                prefix = left[:, :d].to(context.device, torch.float32).expand(context.shape[0], -1, -1)
        return self.plan(context, states, past, prefix=prefix)

    @torch.no_grad()
    def plan(
        self,
        context: Tensor,
        states: Tensor,
        past: Tensor,
        generators: Sequence[torch.Generator | None] | None = None,
        prefix: Tensor | None = None,
    ) -> Tensor:
        """CEM plan (B, H, A), normalised, from context frames (B, C, 3, H, W), states (B, C, S)
        and the C - 1 actions between the frames (B, C - 1, A); diagnostics in ``last_plan_info``.

        With ``generators`` (one per batch element, e.g. episodes run side by side) every element
        is planned on its own: its context encoded alone and its candidates drawn from its own
        generator and scored in chunks of their own (``cem_plan_each``), so its plan is bit for
        bit the one a batch of that element alone gets with the global generator in that
        generator's state, whatever else is in the batch; the chunks of all elements are scored
        together in the ``cem_workers`` threads.

        ``prefix`` (B, d, A), normalised: the first d actions of every candidate, fixed (actions
        the robot executes anyway); the projection and the score follow them.
        """
        if generators is not None:
            if prefix is not None:
                raise ValueError("plan takes a prefix only without per-element generators")
            return self._plan_each(context, states, past, generators)
        c = self.config
        b = context.shape[0]
        cem = c.cem_config(context.device)

        encodings = self.encode_context(context, past, states)  # once per replan, not per candidate

        def objective(candidates: Tensor, index: Tensor) -> Tensor:
            # candidates (N, H, A) for the batch elements ``index`` (N,)
            return self.score_candidates(encodings, context, past, candidates, index)

        feasible = self.feasible_candidates(states[:, -1], past[:, -1] if past.shape[1] else None)
        sampled_dims = c.action_dim - 1 if feasible is not None and c.autograsp_z is not None else c.action_dim
        if prefix is not None:
            feasible = _with_prefix(feasible, prefix, sampled_dims, c.gripper_index)
        plan, info = cem_plan(
            objective,
            batch_size=b,
            horizon=c.horizon,
            action_dim=sampled_dims,
            config=cem,
            low=-1.0,
            high=1.0,
            device=context.device,
            dtype=context.dtype,
            feasible=feasible,
        )
        self.last_plan_info = info
        return plan

    def _plan_each(
        self, context: Tensor, states: Tensor, past: Tensor, generators: Sequence[torch.Generator | None]
    ) -> Tensor:
        """:meth:`plan` of each batch element alone, all in one ``cem_plan_each`` call."""
        c = self.config
        if len(generators) != context.shape[0]:
            raise ValueError(f"got {len(generators)} generators for {context.shape[0]} contexts")
        if c.planning_objective == "goal_distance" and self._goal is not None and self._goal.shape[0] > 1:
            raise ValueError(
                f"planning each context alone takes one goal image for all of them, got {self._goal.shape[0]}"
            )
        problems, sampled_dims = [], c.action_dim
        for b, generator in enumerate(generators):
            ctx, st, pa = context[b : b + 1], states[b : b + 1], past[b : b + 1]  # a batch of one, as plan gets
            encodings = self.encode_context(ctx, pa, st)

            def objective(
                candidates: Tensor, index: Tensor, encodings=encodings, ctx=ctx, pa=pa, generator=generator
            ) -> Tensor:
                if c.planning_objective == "random":  # alone it draws from the global generator
                    return random_scores(candidates.shape[0], device=candidates.device, generator=generator)
                return self.score_candidates(encodings, ctx, pa, candidates, index)

            feasible = self.feasible_candidates(st[:, -1], pa[:, -1] if pa.shape[1] else None)
            sampled_dims = c.action_dim - 1 if feasible is not None and c.autograsp_z is not None else c.action_dim
            problems.append(Problem(objective, feasible, generator))
        plan, info = cem_plan_each(
            problems,
            horizon=c.horizon,
            action_dim=sampled_dims,
            config=c.cem_config(context.device),
            low=-1.0,
            high=1.0,
            device=context.device,
            dtype=context.dtype,
        )
        self.last_plan_info = info
        return plan

    # ------------------------------------------------------------------ feasible candidates
    def _stats_mode(self, kind: str) -> NormalizationMode:
        mode = self.config.pinned_normalization_mapping.get(kind, NormalizationMode.IDENTITY)
        return NormalizationMode(mode)

    def to_robot_units(self, state: Tensor | None = None, actions: Tensor | None = None) -> tuple:
        """Normalised ``state`` (..., S) and ``actions`` (..., A) in the units of the training data."""
        out = []
        if state is not None:
            mode = self._stats_mode("STATE")
            lo, hi = (
                (self.stats_state_mean, self.stats_state_std)
                if mode is NormalizationMode.MEAN_STD
                else (self.stats_state_min, self.stats_state_max)
            )
            out.append(_normalise(state, mode, lo.to(state), hi.to(state), inverse=True))
        if actions is not None:
            out.append(self._action_units(actions, inverse=True))
        return tuple(out)

    def _action_units(self, actions: Tensor, inverse: bool) -> Tensor:
        mode = self._stats_mode("ACTION")
        if mode is not NormalizationMode.MIN_MAX and mode is not NormalizationMode.IDENTITY:
            raise ValueError(f"the planner needs MIN_MAX or IDENTITY action normalisation, got {mode}")
        lo, hi = self.stats_action_min.to(actions), self.stats_action_max.to(actions)
        return _normalise(actions, mode, lo, hi, inverse=inverse)

    def workspace(self) -> tuple[Tensor, Tensor] | None:
        """The workspace (low, high) of the position features, or None if unknown or undeclared."""
        c = self.config
        index = c.position_indices()
        if index is None or not index or c.state_dim <= max(index):
            return None
        pick = torch.tensor(index)
        low = torch.tensor(c.workspace_low) if c.workspace_low is not None else self.stats_state_min.cpu()[pick]
        high = torch.tensor(c.workspace_high) if c.workspace_high is not None else self.stats_state_max.cpu()[pick]
        if not (torch.isfinite(low).all() and torch.isfinite(high).all()):
            return None
        return low.float(), high.float()

    def narrow_workspace(self) -> list[str]:
        """Position features whose workspace, taken from the training data's range, spans less than
        two steps of full motion (the planner could barely move there): for a warning."""
        c, box = self.config, self.workspace()
        if box is None or c.workspace_low is not None or c.action_mode != "delta":
            return []
        names = c.position_features or [f"state[{i}]" for i in c.position_indices()]
        span = (box[1] - box[0]).tolist()
        return [n for n, w, step in zip(names, span, c.motion_per_action, strict=True) if w < 2 * step]

    def feasible_candidates(self, state: Tensor, last_action: Tensor | None):
        """``feasible(samples, index)`` for CEM: samples (N, H, a) -> what the robot will do (N, H, A).

        ``state`` (B, S) is the current normalised state, ``last_action`` (B, A) the normalised
        action executed last (its gripper tells whether the gripper is closed). Returns None where
        the policy cannot tell the workspace (``action_mode=none``, or no pinned stats, e.g. a
        checkpoint made before they existed): candidates are then only bounded to [-1, 1], the
        training data's action range.
        """
        c = self.config
        box = self.workspace()
        if box is None or not torch.isfinite(self.stats_action_min).all():
            return None
        k = c.position_dims()
        device, dtype = state.device, torch.float32
        pick = torch.tensor(c.position_indices(), device=device)
        low, high = box[0].to(device, dtype), box[1].to(device, dtype)
        (now,) = self.to_robot_units(state=state.float())
        start = now[:, pick]
        if c.action_mode == "absolute":

            def feasible(samples: Tensor, index: Tensor) -> Tensor:
                raw = self._action_units(samples.float(), inverse=True)
                targets = torch.maximum(torch.minimum(raw[..., :k], high), low)
                raw = torch.cat([targets, raw[..., k:]], dim=2)
                return self._action_units(raw, inverse=False).to(samples.dtype)

            return feasible

        scale = torch.tensor(c.motion_per_action, device=device, dtype=dtype)
        grip = c.gripper_index
        holding = torch.zeros(state.shape[0], dtype=torch.bool, device=device)
        if c.autograsp_z is not None:
            opened, closed = c.gripper_range
            if last_action is not None:
                (last,) = self.to_robot_units(actions=last_action.float())
                # nearer the closed end than the open one (the sim's: the last grip command > 0)
                shut = (last[:, grip] - (opened + closed) / 2) * (1.0 if closed > opened else -1.0) > 0
                holding = shut & (start[:, 2] >= c.autograsp_z)

        def feasible(samples: Tensor, index: Tensor) -> Tensor:
            full = samples.float()
            if c.autograsp_z is not None:  # the gripper is not sampled: a placeholder, set below
                gap = full.new_zeros(*full.shape[:2], 1)
                full = torch.cat([full[..., :grip], gap, full[..., grip:]], dim=2)
            raw = self._action_units(full, inverse=True)
            motion, targets = project_motion(raw[..., :k] * scale, start[index], low, high)
            raw = torch.cat([motion / scale, raw[..., k:]], dim=2)
            if c.autograsp_z is not None:
                g = autograsp_grip(targets[..., 2], c.autograsp_z, holding[index])  # +1 closed, -1 open
                raw[..., grip] = g if (opened, closed) == (-1.0, 1.0) else opened + (closed - opened) * (g + 1) / 2
            return self._action_units(raw, inverse=False).to(samples.dtype)

        return feasible

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """Next action (B, A): replans every ``replan_interval`` steps."""
        self._observe(batch)
        if not self._queue:
            plan = self.predict_action_chunk(batch)
            for t in range(self.config.replan_interval):
                self._queue.append(plan[:, t])
        action = self._queue.popleft()
        self._past_actions.append(action)
        return action

    # ------------------------------------------------------------------ episodes side by side
    def new_history(self) -> dict:
        """An empty episode history (what :meth:`reset` clears) for :meth:`select_actions`."""
        saved = self._history_attrs()
        try:
            self.reset()
            return self._history_attrs()
        finally:
            self._set_history(saved)

    def _history_attrs(self) -> dict:
        return {name: getattr(self, name) for name in HISTORY}

    def _set_history(self, history: dict) -> None:
        for name in HISTORY:
            setattr(self, name, history[name])

    @contextmanager
    def _history(self, history: dict):
        """Act on ``history`` (from :meth:`new_history`) as if it were this policy's own."""
        saved = self._history_attrs()
        self._set_history(history)
        try:
            yield
        finally:
            self._set_history(saved)

    @torch.no_grad()
    def select_actions(
        self,
        batches: Sequence[dict[str, Tensor]],
        histories: Sequence[dict],
        generators: Sequence[torch.Generator | None],
    ) -> list[Tensor]:
        """One step of several episodes side by side: the next action (1, A) of each.

        ``batches[k]`` is episode ``k``'s observation (a batch of one), ``histories[k]`` its
        history (:meth:`new_history`, updated here) and ``generators[k]`` the generator its CEM
        draws from. Each episode gets the actions :meth:`select_action` gives it alone (the
        global generator seeded as its generator): the episodes due to replan are planned in one
        :meth:`plan` call, each element on its own.
        """
        due = []
        for k, (batch, history) in enumerate(zip(batches, histories, strict=True)):
            with self._history(history):
                self._observe(batch)
                if not self._queue:
                    due.append(k)
        if due:
            parts = []
            for k in due:  # the inputs predict_action_chunk stacks for one episode
                with self._history(histories[k]):
                    parts.append(
                        (
                            torch.stack(list(self._frames), dim=1),
                            torch.stack(list(self._states), dim=1),
                            torch.stack(list(self._past_actions), dim=1)[:, : self.config.context_frames - 1],
                        )
                    )
            context, states, past = (torch.cat(p) for p in zip(*parts, strict=True))
            plan = self.plan(context, states, past, generators=[generators[k] for k in due])
            for j, k in enumerate(due):
                for t in range(self.config.replan_interval):
                    histories[k]["_queue"].append(plan[j : j + 1, t])
        actions = []
        for history in histories:
            with self._history(history):
                action = self._queue.popleft()
                self._past_actions.append(action)
            actions.append(action)
        return actions
