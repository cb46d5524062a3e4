"""The bin-arm sim: gym API, control, grasping, domain differences, input checks."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lerobot_advcurio  # noqa: F401  (registers the gym id)
from lerobot_advcurio.sim.domains import DOMAINS, get_domain
from lerobot_advcurio.sim.env import AUTOGRASP_Z, XYZ_PER_UNIT, BinArmEnv
from lerobot_advcurio.sim.spec import WORKSPACE_HIGH, WORKSPACE_LOW


@pytest.fixture(scope="module")
def envs():
    made = {d: BinArmEnv(domain=d) for d in "AB"}
    yield made
    for env in made.values():
        env.close()


def move_to(env, goal, grip, max_steps=40):
    """Scripted Cartesian move of the grasp point; returns the last (obs, info)."""
    for _ in range(max_steps):
        delta = (np.asarray(goal) - env.target_pose[:3]) / XYZ_PER_UNIT
        action = np.array([*np.clip(delta, -1, 1), 0.0, grip])
        obs, _, _, _, info = env.step(action)
        if np.abs(delta).max() < 1e-9:
            break
    return obs, info


@pytest.mark.parametrize("domain", ["A", "B"])
def test_check_env_passes(domain):
    env = gym.make("lerobot_advcurio/BinArm-v0", domain=domain, image_size=(48, 64), disable_env_checker=True)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("domain", ["A", "B"])
def test_observation_and_600_random_steps(envs, domain):
    env = envs[domain]
    obs, info = env.reset(seed=3)
    assert obs["pixels"]["top"].shape == (48, 64, 3) and obs["pixels"]["top"].dtype == np.uint8
    assert obs["agent_pos"].shape == (5,) and obs["agent_pos"].dtype == np.float32
    assert set(info) >= {"ee_xy", "gripper_force", "grasped"}
    assert info["ee_xy"].shape == (2,)
    rng = np.random.default_rng(0)
    env.action_space.seed(0)
    low, high = np.array(WORKSPACE_LOW), np.array(WORKSPACE_HIGH)
    steps = 0
    while steps < 600:  # >= 200 asked; more episodes catch rare contact blow-ups
        obs, info = env.reset(seed=steps)
        for _ in range(env.episode_length):
            obs, reward, terminated, truncated, info = env.step(
                env.action_space.sample() if steps % 2 else rng.normal(size=5)
            )
            steps += 1
            assert env.observation_space.contains(obs)
            assert np.all(obs["agent_pos"][:3] > low - 0.02) and np.all(obs["agent_pos"][:3] < high + 0.02)
            assert isinstance(info["grasped"], bool) and info["gripper_force"] >= 0.0
        assert truncated and not terminated
    # objects stay in the scene (none fell through the bin or exploded)
    assert np.all(np.abs(env.object_positions()[:, :2]) < 0.3)
    assert np.all(env.object_positions()[:, 2] > -0.01)
    assert np.array_equal(env.render(), obs["pixels"]["top"])


@pytest.mark.parametrize("domain", ["A", "B"])
def test_tracking_error_after_a_move_is_below_1cm(envs, domain):
    env = envs[domain]
    env.reset(seed=1, options={"ee_start": (0.0, 0.0, 0.15, 0.0)})
    for goal in [(0.1, -0.1, 0.1), (-0.12, 0.12, 0.2), (0.05, 0.05, 0.03)]:
        move_to(env, goal, grip=-1)
        err = np.linalg.norm(env.ee_pose()[:3] - np.array(goal))
        assert err < 0.01, f"tracking error {err * 100:.2f} cm at {goal}"
    # yaw follows as well
    for _ in range(5):
        env.step(np.array([0, 0, 0, 1.0, -1]))
    assert abs(env.ee_pose()[3] - env.target_pose[3]) < 0.05


@pytest.mark.parametrize("domain,seed", [("A", 3), ("B", 3)])
def test_scripted_grasp_lifts_object(domain, seed):
    env = BinArmEnv(domain=domain, autograsp=False, episode_length=500)
    env.reset(seed=seed, options={"ee_start": (0.0, 0.0, 0.18, 0.0)})
    assert env.objects[0].shape == "box"  # these seeds put a box first: a clean side-on grasp
    pos = env.object_positions()[0]
    move_to(env, (pos[0], pos[1], 0.15), grip=-1)
    obs, info = move_to(env, (pos[0], pos[1], max(0.012, pos[2] - 0.005)), grip=-1)
    assert not info["grasped"]
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([0, 0, 0, 0, 1.0]))
    z_before = env.object_positions()[0, 2]
    obs, info = move_to(env, (pos[0], pos[1], 0.15), grip=1)
    rise = env.object_positions()[0, 2] - z_before
    assert info["grasped"], info
    assert info["gripper_force"] > 1.0
    assert rise > 0.08, f"object rose only {rise:.3f} m"
    assert obs["agent_pos"][4] > 0.01  # fingers stopped on the object, short of closed
    # open: the object is released and falls back
    for _ in range(8):
        obs, _, _, _, info = env.step(np.array([0, 0, 0, 0, -1.0]))
    assert not info["grasped"] and env.object_positions()[0, 2] < z_before + 0.03
    env.close()


def test_autograsp_closes_low_and_reopens_when_empty(envs):
    env = envs["A"]
    env.reset(seed=1, options={"ee_start": (0.12, 0.12, 0.2, 0.0)})
    # corner of the bin, far from the objects of this seed
    assert all(math.dist(p[:2], (0.12, 0.12)) > 0.06 for p in env.object_positions())
    obs, info = move_to(env, (0.12, 0.12, AUTOGRASP_Z - 0.02), grip=-1)
    assert info["action"][4] == 1.0  # closed although grip < 0 asked to open
    assert obs["agent_pos"][4] < 0.005
    obs, info = move_to(env, (0.12, 0.12, 0.15), grip=1)
    assert info["action"][4] == -1.0 and obs["agent_pos"][4] > 0.08  # nothing held: reopened


def test_domains_move_alike_but_look_different(envs):
    a, b = envs["A"], envs["B"]
    start = {"ee_start": (0.0, 0.0, 0.15, 0.0)}
    oa, _ = a.reset(seed=5, options=start)
    ob, _ = b.reset(seed=5, options=start)
    rng = np.random.default_rng(1)
    for _ in range(15):
        action = rng.uniform(-1, 1, size=5)
        oa, _, _, _, _ = a.step(action)
        ob, _, _, _, _ = b.step(action)
        assert np.allclose(a.target_pose, b.target_pose)
        assert np.linalg.norm(oa["agent_pos"][:3] - ob["agent_pos"][:3]) < 0.01
    diff = np.abs(oa["pixels"]["top"].astype(float) - ob["pixels"]["top"].astype(float)).mean()
    assert diff > 25, f"mean absolute pixel difference only {diff:.1f}"


def test_domain_specs_differ_like_robonet_robots():
    a, b = get_domain("A"), get_domain("B")
    cos = np.dot(a.camera.view_direction(), b.camera.view_direction())
    angle = math.degrees(math.acos(np.clip(cos, -1, 1)))
    assert 20 <= angle <= 30, angle
    assert (a.arm.upper_arm, a.arm.forearm) != (b.arm.upper_arm, b.arm.forearm)
    assert a.arm.style != b.arm.style and a.robot_type != b.robot_type
    assert a.light != b.light and a.table_rgba != b.table_rgba and a.bin_rgba != b.bin_rgba
    assert set(a.objects.shapes) != set(b.objects.shapes) and a.objects.palette != b.objects.palette
    assert a.objects.friction != b.objects.friction and a.objects.mass != b.objects.mass
    with pytest.raises(ValueError, match="valid domains are A, B"):
        get_domain("C")
    assert set(DOMAINS) == {"A", "B"}


def test_objects_are_resampled_per_episode(envs):
    env = envs["B"]
    counts, shapes = set(), set()
    for seed in range(12):
        env.reset(seed=seed)
        counts.add(len(env.objects))
        shapes |= {o.shape for o in env.objects}
    assert counts <= set(range(3, 7)) and len(counts) > 1
    assert shapes == set(get_domain("B").objects.shapes)


def test_same_seed_same_trajectory():
    runs = []
    for _ in range(2):
        env = BinArmEnv(domain="A")
        obs, _ = env.reset(seed=11)
        frames = [obs["agent_pos"]]
        for t in range(10):
            obs, *_ = env.step(np.sin(np.arange(5) + t))
            frames.append(obs["agent_pos"])
        runs.append((np.stack(frames), obs["pixels"]["top"]))
        env.close()
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


def test_bad_actions_are_rejected_and_out_of_range_clipped(envs):
    env = envs["A"]
    env.reset(seed=0, options={"ee_start": (0.0, 0.0, 0.15, 0.0)})
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        env.step(np.zeros(4))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([np.inf, 0, 0, 0, 0]))
    _, _, _, _, info = env.step(np.array([5.0, -7.0, 0, 0, 0]))
    assert np.allclose(info["action"][:2], [1.0, -1.0])
    assert np.allclose(env.target_pose[:2], [XYZ_PER_UNIT, -XYZ_PER_UNIT])
    for _ in range(20):  # the workspace bound holds
        env.step(np.array([1.0, 1.0, 1.0, 1.0, 0]))
    assert np.allclose(env.target_pose[:3], WORKSPACE_HIGH)
    with pytest.raises(ValueError, match="unknown domain"):
        BinArmEnv(domain="Z")


def test_lerobot_make_env_builds_the_sim():
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import env_to_policy_features, prepare_canonical_observation

    from lerobot_advcurio.sim.spec import ACTION_NAMES, STATE_NAMES

    cfg = EnvConfig.get_choice_class("advcurio")(domain="B")
    envs = make_env(cfg, n_envs=2)
    vec = envs["BinArm-v0"][0]  # suites are keyed by task
    obs, _ = vec.reset(seed=0)
    batch = prepare_canonical_observation(obs)
    assert batch["observation.images.top"].shape == (2, 3, 48, 64)
    assert batch["observation.state"].shape == (2, 5)
    # LeRobot describes the sim as the datasets do: names, delta actions, the domain's robot
    d = vec.descriptor
    assert list(d.action_feature.names) == ACTION_NAMES and d.control_mode == "delta"
    assert [list(f.names) for f in d.features if f.name == "observation.state"] == [STATE_NAMES]
    assert d.robot_type == "advcurio_baxter_sim" and d.fps == 10
    features = env_to_policy_features(cfg)
    assert features["observation.images.top"].shape == (3, 48, 64)
    assert vec.call("_max_episode_steps")[0] == 30
    vec.step(np.zeros((2, 5), dtype=np.float32))
    vec.close()
    with pytest.raises(ValueError, match="valid domains"):
        EnvConfig.get_choice_class("advcurio")(domain="X")


def test_a_new_domain_is_one_spec(monkeypatch):
    import dataclasses

    from lerobot_advcurio.sim import domains

    spec_c = dataclasses.replace(
        get_domain("A"),
        name="C",
        robot_type="advcurio_c_sim",
        camera=dataclasses.replace(get_domain("A").camera, azimuth_deg=-30.0),
        bin_rgba=(0.8, 0.2, 0.2, 1.0),
    )
    monkeypatch.setitem(domains.DOMAINS, "C", spec_c)
    frames = {}
    for name in ("A", "C"):
        env = BinArmEnv(domain=name)
        obs, _ = env.reset(seed=0)
        frames[name] = obs["pixels"]["top"].astype(np.float32)
        env.close()
    assert frames["C"].shape == (48, 64, 3)
    # the spec's camera and bin colour reach the rendering: same seed, other pixels, a redder image
    assert np.abs(frames["C"] - frames["A"]).mean() > 5.0
    red = {k: f[..., 0].mean() - f[..., 1:].mean() for k, f in frames.items()}
    assert red["C"] > red["A"] + 5.0, red


def test_reset_rejects_a_non_finite_start_pose():
    env = BinArmEnv("A", render_mode=None)
    try:
        with pytest.raises(ValueError, match=r"options\['ee_start'\] must be finite"):
            env.reset(seed=0, options={"ee_start": [float("nan"), 0.0, 0.1, 0.0]})
        env.reset(seed=0, options={"ee_start": [0.0, 0.0, 0.1, 0.0]})  # a finite one still works
    finally:
        env.close()


def test_render_before_reset_or_after_close_says_what_to_call():
    env = BinArmEnv("A")
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\) or render\(\)"):
        env.render()
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)
    env.close()
    with pytest.raises(RuntimeError, match=r"not after close\(\)"):
        env.render()


def test_sim_robot_refuses_a_second_connect():
    from lerobot_advcurio.integrations.lerobot_robot import AdvCurioSimRobot, AdvCurioSimRobotConfig

    robot = AdvCurioSimRobot(AdvCurioSimRobotConfig(domain="A"))
    robot.connect()
    try:
        first = robot.env
        with pytest.raises(ConnectionError, match="already connected; call disconnect"):
            robot.connect()
        assert robot.env is first
    finally:
        robot.disconnect()
    assert not robot.is_connected


def test_sim_robot_is_driven_back_to_a_pose_and_names_what_it_got_otherwise():
    """lerobot-rollout returns a robot to the pose it started from by sending position targets
    (``ee_x.pos`` ...): the sim moves towards them by delta steps (it logged "Could not return to
    initial position"); an action of neither kind names what it got."""
    from lerobot_advcurio.integrations.lerobot_robot import AdvCurioSimRobot, AdvCurioSimRobotConfig

    robot = AdvCurioSimRobot(AdvCurioSimRobotConfig(domain="A"))
    robot.connect()
    try:
        start = {k: v for k, v in robot.get_observation().items() if k.endswith(".pos")}
        for _ in range(3):
            robot.send_action({"dx.vel": 1.0, "dy.vel": -1.0, "dz.vel": 0.5, "dyaw.vel": 0.0, "grip.vel": -1.0})
        moved = robot.get_observation()
        far = abs(moved["ee_x.pos"] - start["ee_x.pos"]) + abs(moved["ee_y.pos"] - start["ee_y.pos"])
        for _ in range(6):
            robot.send_action(start)
        back = robot.get_observation()
        near = abs(back["ee_x.pos"] - start["ee_x.pos"]) + abs(back["ee_y.pos"] - start["ee_y.pos"])
        assert far > 0.05 and near < 0.2 * far
        with pytest.raises(ValueError, match=r"the action has \['x'\]; advcurio_sim expects delta actions"):
            robot.send_action({"x": 0.0})
    finally:
        robot.disconnect()


_SYNC_THEN_ASYNC = r"""
import sys
import gymnasium as gym
import numpy as np

sys.modules["torch"] = sys.modules["lerobot"] = None  # the gym id alone: no torch or LeRobot here
import lerobot_advcurio  # noqa: F401,E402

kw = dict(image_size=(16, 16), episode_length=4)
zero = np.zeros((2, 5), np.float32)
live = gym.make("lerobot_advcurio/BinArm-v0", **kw)  # a camera still open while the workers fork
live_first, _ = live.reset(seed=3)
sync = gym.make_vec("lerobot_advcurio/BinArm-v0", num_envs=2, vectorization_mode="sync", **kw)
sync_first, _ = sync.reset(seed=0)
sync_obs, *_ = sync.step(zero)
sync.close()
vec = gym.make_vec("lerobot_advcurio/BinArm-v0", num_envs=2, vectorization_mode="async",
                   vector_kwargs={"context": "fork"}, **kw)
first, _ = vec.reset(seed=0)
obs, *_ = vec.step(zero)
vec.close()
assert first["pixels"]["top"].shape == (2, 16, 16, 3) and obs["agent_pos"].shape == (2, 5)
assert np.isfinite(obs["agent_pos"]).all()
assert first["pixels"]["top"].std() > 5.0  # a rendered scene, not a blank frame
# a forked worker renders exactly what this process rendered for the same seeds and actions
assert np.array_equal(first["pixels"]["top"], sync_first["pixels"]["top"])
assert np.array_equal(obs["pixels"]["top"], sync_obs["pixels"]["top"])
assert np.array_equal(live.render(), live_first["pixels"]["top"])  # the parent's camera still works
live.close()
print("ok")
"""


def test_async_vector_env_works_after_a_sync_one_in_the_same_process():
    # forked workers must not inherit this process's EGL state: before the fix, the async reset
    # waited forever on a futex (the driver's render threads do not survive fork)
    import os
    import signal
    import subprocess
    import sys

    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(
        [sys.executable, "-c", _SYNC_THEN_ASYNC],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the hung workers with it
        proc.communicate()
        pytest.fail("the async vector env hung after a sync one in the same process (inherited EGL state)")
    assert proc.returncode == 0, err[-3000:]
    assert out.strip().endswith("ok")
