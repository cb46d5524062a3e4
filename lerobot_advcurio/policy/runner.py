"""Run a LeRobot policy on the bin-arm env's raw observations (``observation -> action``).

The collector and the evaluation take plain callables; this adapter applies LeRobot's own
observation conversion, the policy's pre/post-processors and ``select_action``.
"""

from __future__ import annotations

import numpy as np
import torch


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

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            torch.manual_seed(seed)
        self.policy.reset()

    @torch.inference_mode()
    def __call__(self, observation: dict) -> np.ndarray:
        from lerobot.envs.utils import preprocess_observation

        batch = preprocess_observation(observation)  # adds the batch dim, images to float CHW in [0, 1]
        batch["task"] = [self.task]
        action = self.post(self.policy.select_action(self.pre(batch)))
        return action[0].detach().cpu().numpy().astype(np.float32)
