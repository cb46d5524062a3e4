"""Run a LeRobot policy on the bin-arm env's raw observations (``observation -> action``).

The collector and the evaluation take plain callables; this adapter applies LeRobot's own
observation conversion, the policy's pre/post-processors and ``select_action``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch


def load_policy(path: str | Path, device: str = "cpu"):
    """``(policy, preprocessor, postprocessor)`` of a saved advcurio checkpoint (``pretrained_model``)."""
    from lerobot.policies.factory import make_pre_post_processors
    from safetensors import SafetensorError

    from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy

    try:
        policy = AdvCurioPolicy.from_pretrained(path)
    except SafetensorError as e:  # truncated or corrupt weights (an interrupted save or download)
        raise ValueError(
            f"{Path(path) / 'model.safetensors'} is not a readable checkpoint: {e}; retrain or re-download it"
        ) from None
    policy.to(device)
    try:
        pre, post = make_pre_post_processors(
            policy.config, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": device}}
        )
    except SafetensorError as e:  # the normaliser's statistics, saved next to the weights
        raise ValueError(
            f"the processor files in {path} are not a readable checkpoint: {e}; retrain or re-download it"
        ) from None
    return policy, pre, post


class EnvPolicy:
    """Callable ``env observation dict -> (5,) action`` around a LeRobot policy.

    ``reset(seed)`` clears the policy's history and seeds torch, so the same seed and checkpoint
    give the same actions.
    """

    def __init__(self, policy, preprocessor, postprocessor, task: str = ""):
        self.policy = policy
        self.pre = preprocessor
        self.post = postprocessor
        self.task = task

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", task: str = "", **config_overrides) -> EnvPolicy:
        """Load a saved advcurio policy; ``config_overrides`` set config fields (e.g. ``cem_samples``)."""
        policy, pre, post = load_policy(path, device=device)
        names = {f.name for f in dataclasses.fields(policy.config)}
        for name, value in config_overrides.items():
            if name not in names:  # not hasattr: a method's name is no field either
                raise ValueError(f"advcurio config has no field {name!r}")
            setattr(policy.config, name, value)
        policy.config.cem_config()  # validate the overridden planner settings
        return cls(policy, pre, post, task=task)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            torch.manual_seed(seed)
        self.policy.reset()

    def _batch(self, observation: dict) -> dict:
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation(observation)  # adds the batch dim, images to float CHW in [0, 1]
        batch["task"] = [self.task]
        return self.pre(batch)

    def _action(self, action) -> np.ndarray:
        return self.post(action)[0].detach().cpu().numpy().astype(np.float32)

    @torch.inference_mode()
    def __call__(self, observation: dict) -> np.ndarray:
        return self._action(self.policy.select_action(self._batch(observation)))

    def batched(self, slots: int) -> BatchedEnvPolicy:
        """This policy acting in ``slots`` envs side by side (one replan call for all of them)."""
        return BatchedEnvPolicy(self, slots)


class BatchedEnvPolicy:
    """An :class:`EnvPolicy` acting in several envs side by side (``data.collect``'s batched policy).

    Each slot is an episode of its own: ``reset(slot, seed)`` gives it a fresh history and a torch
    generator seeded with ``seed``; ``{slot: observation} -> {slot: action}`` steps the listed
    slots, replanning those due in one CEM call (``AdvCurioPolicy.select_actions``). Every slot
    gets the actions the single :class:`EnvPolicy` reset with the same seed gives, bit for bit
    (observations are converted one by one, each context is planned on its own).
    """

    def __init__(self, env_policy: EnvPolicy, slots: int):
        if slots < 1:
            raise ValueError(f"slots must be >= 1, got {slots}")
        self.env_policy = env_policy
        self.policy = env_policy.policy
        self.histories = [self.policy.new_history() for _ in range(slots)]
        self.generators: list[torch.Generator | None] = [None] * slots

    def reset(self, slot: int, seed: int | None = None) -> None:
        self.histories[slot] = self.policy.new_history()
        if seed is None:  # like EnvPolicy.reset(None): the global generator, as it stands
            self.generators[slot] = None
        else:  # a fresh generator draws what torch.manual_seed(seed) makes the global one draw
            device = next(iter(self.policy.parameters())).device
            self.generators[slot] = torch.Generator(device=device).manual_seed(seed)

    @torch.inference_mode()
    def __call__(self, observations: dict[int, dict]) -> dict[int, np.ndarray]:
        slots = list(observations)
        batches = [self.env_policy._batch(observations[k]) for k in slots]
        actions = self.policy.select_actions(
            batches, [self.histories[k] for k in slots], [self.generators[k] for k in slots]
        )
        return {k: self.env_policy._action(a) for k, a in zip(slots, actions, strict=True)}
