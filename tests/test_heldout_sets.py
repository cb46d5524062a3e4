"""What the held-out domain-B sets are made of: object masks from MuJoCo's segmentation, scripted interaction."""

import mujoco
import numpy as np
import pytest

from lerobot_advcurio.data.random_policy import RandomPolicy
from lerobot_advcurio.data.scripted_policy import MODES, InteractionPolicy
from lerobot_advcurio.sim.env import BinArmEnv

STEPS = 30


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_object_mask_covers_exactly_the_object_pixels(seed):
    env = BinArmEnv("B", image_size=(48, 64))
    try:
        env.reset(seed=seed)
        for _ in range(3):  # the arm moves into the picture too
            env.step(np.array([0.5, -0.3, -0.8, 0.0, 0.0], dtype=np.float32))
        before = env.render()
        away = env.render_with_objects({i: (5.0, 5.0) for i in range(len(env.objects))})
        assert np.array_equal(env.render(), before)  # rendering a what-if leaves the episode as it was
        mujoco.mj_forward(env.model, env.data)  # the arm's drawn pose from this qpos, as in the what-if
        mask = env.object_mask()
        frame = env.render()
        changed = np.any(frame != away, axis=-1)  # the pixels the objects account for
        assert mask.dtype == bool and mask.shape == (48, 64) and mask.sum() > 0
        assert np.array_equal(mask, changed)
        assert np.array_equal(env.render(), frame)  # the segmentation pass leaves the camera as it was
        ids = env._camera.render_geom_ids(env.data)
        assert set(np.unique(ids[mask])) <= env._object_geoms
    finally:
        env.close()


def run(env, policy, seeds):
    """Per episode: (frames with a grasp, frames with a finger touching an object, actions)."""
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset(seed=seed)
        grasped, contact, actions = 0, 0, []
        for _ in range(STEPS):
            action = policy(obs)
            actions.append(action)
            obs, _, _, _, info = env.step(action)
            grasped += info["grasped"]
            contact += info["gripper_force"] > 0
        out.append((grasped, contact, np.stack(actions)))
    return out


def test_scripted_episodes_grasp_and_push_objects_where_random_ones_rarely_touch_them():
    env = BinArmEnv("B", render_mode=None, episode_length=STEPS)
    seeds = range(200, 208)
    grasp = run(env, InteractionPolicy(env, modes=("grasp_lift",)), seeds)
    push = run(env, InteractionPolicy(env, modes=("push_across", "push_wall")), seeds)
    rand = run(env, RandomPolicy(), seeds)
    assert sum(g > 0 for g, _, _ in grasp) >= 4, [g for g, _, _ in grasp]
    assert sum(g > 0 for g, _, _ in rand) <= 1
    push_contact, rand_contact = sum(c for _, c, _ in push), sum(c for _, c, _ in rand)
    assert push_contact >= 3 * max(rand_contact, 1), (push_contact, rand_contact)
    again = run(env, InteractionPolicy(env, modes=("grasp_lift",)), seeds[:2])
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(grasp, again))  # same seed, same episode


def test_scripted_policy_modes_are_checked():
    env = BinArmEnv("B", render_mode=None)
    with pytest.raises(ValueError, match="modes must be some of"):
        InteractionPolicy(env, modes=("dance",))
    assert set(MODES) == {"grasp_lift", "push_across", "push_wall"}
