"""Exploration statistics (coverage grid, grasp/contact fractions), push-task control and the goal objective.

Expected numbers are worked out by hand from the documented grid: the workspace spans
[-0.13, 0.13] m on x and y, ``CELLS = 10`` cells per axis of 0.026 m, so a point's column is
floor((x + 0.13) / 0.026) and its row floor((y + 0.13) / 0.026); points on or past the border count
in the border cell. Test points sit at cell centres (half a cell from any edge) unless on a border.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from torch import nn

from lerobot_advcurio.experiments.transfer.control import (
    PUSH_CLEARANCE,
    PUSH_HEIGHT,
    SUCCESS_RADIUS,
    GoalPerEpisode,
    PushTask,
    evaluate_control,
    goal_image,
    goal_tensor,
    make_push_tasks,
    run_push_task,
)
from lerobot_advcurio.experiments.transfer.exploration import CELLS, exploration_stats, visit_counts
from lerobot_advcurio.policy.configuration_advcurio import AdvCurioConfig
from lerobot_advcurio.policy.modeling_advcurio import AdvCurioPolicy
from lerobot_advcurio.sim.env import BinArmEnv

# (x, y) -> (row, column), worked out by hand
POINTS = [
    ((-0.117, -0.117), (0, 0)),  # (0.013 / 0.026, 0.013 / 0.026) = (0.5, 0.5)
    ((0.091, -0.091), (1, 8)),  # x: 0.221 / 0.026 = 8.5, y: 0.039 / 0.026 = 1.5 -> row 1, column 8
    ((0.091, -0.091), (1, 8)),
    ((0.13, 0.13), (9, 9)),  # the upper corner: in the last cell, not dropped
    ((0.13, 0.013), (5, 9)),  # upper x border only; y: 0.143 / 0.026 = 5.5
    ((0.5, -0.5), (0, 9)),  # outside: clipped to the lower-y / upper-x border cell
    ((-0.2, 0.039), (6, 0)),  # outside on x; y: 0.169 / 0.026 = 6.5
    ((-0.13, -0.13), (0, 0)),  # the lower corner
]


def hand_grid() -> np.ndarray:
    grid = np.zeros((CELLS, CELLS), dtype=np.int64)
    for _, (row, col) in POINTS:
        grid[row, col] += 1
    return grid


def test_visit_counts_rows_are_y_columns_are_x_and_borders_clip():
    assert CELLS == 10
    xy = np.array([p for p, _ in POINTS])
    counts = visit_counts(xy)
    assert counts.shape == (10, 10) and counts.dtype == np.int64
    assert counts[1, 8] == 2 and counts[8, 1] == 0  # row = y bin, column = x bin
    assert counts[9, 9] == 1 and counts[5, 9] == 1  # upper border in the last cells
    assert counts[0, 9] == 1 and counts[6, 0] == 1  # outside points in the border cells
    assert counts[0, 0] == 2
    assert counts.sum() == len(POINTS)  # nothing dropped
    np.testing.assert_array_equal(counts, hand_grid())


def test_visit_counts_with_other_cell_counts():
    # 2 cells: edges -0.13, 0, 0.13
    xy = np.array([[0.05, -0.05], [0.06, -0.07], [-0.05, 0.05]])
    np.testing.assert_array_equal(visit_counts(xy, cells=2), [[0, 2], [1, 0]])
    # 13 cells of 0.02 m: x = 0.011 -> 0.141 / 0.02 = 7.05 -> column 7; y = -0.109 -> 0.021 / 0.02 -> row 1
    counts = visit_counts(np.array([[0.011, -0.109]]), cells=13)
    assert counts.shape == (13, 13) and counts[1, 7] == 1 and counts.sum() == 1


def test_exploration_stats_coverage_grasp_and_contact_fractions():
    rng = np.random.default_rng(0)
    n = len(POINTS)
    state = np.column_stack([np.array([p for p, _ in POINTS]), rng.uniform(-1, 1, (n, 3))])  # z, yaw, grip: unused
    columns = {
        "state": state,
        # contact counts only above 1e-3 N: 0.002, 1.0 and 3.0
        "gripper_force": np.array([0.0, 0.0005, 1e-3, 0.002, 1.0, 3.0, 0.0, 0.0]),
        "grasped": np.array([False, False, False, False, True, True, False, False]),
        "episode_index": np.array([0, 0, 0, 0, 1, 1, 1, 1]),
    }
    stats = exploration_stats(columns)
    assert stats["frames"] == 8
    assert stats["cells_total"] == 100
    assert stats["cells_visited"] == 6  # (0,0) (1,8) (9,9) (5,9) (0,9) (6,0)
    assert stats["visits"] == hand_grid().tolist()
    assert stats["grasp_fraction"] == pytest.approx(2 / 8)
    assert stats["contact_fraction"] == pytest.approx(3 / 8)
    assert stats["mean_nonzero_force"] == pytest.approx((0.002 + 1.0 + 3.0) / 3)
    assert isinstance(stats["grasp_fraction"], float) and isinstance(stats["cells_visited"], int)

    small = exploration_stats(columns, cells=2)  # edges -0.13, 0, 0.13
    # rows (y < 0, y >= 0) x columns (x < 0, x >= 0): (0,0) (0,1) (0,1) (1,1) (1,1) (0,1) (1,0) (0,0)
    assert small["visits"] == [[2, 3], [1, 2]]
    assert small["cells_visited"] == 4 and small["cells_total"] == 4


def test_exploration_stats_of_an_empty_dataset_are_zero():
    columns = {
        "state": np.zeros((0, 5)),
        "gripper_force": np.zeros(0),
        "grasped": np.zeros(0, dtype=bool),
        "episode_index": np.zeros(0, dtype=np.int64),
    }
    stats = exploration_stats(columns)
    assert stats["frames"] == 0 and stats["cells_visited"] == 0
    assert stats["grasp_fraction"] == stats["contact_fraction"] == stats["mean_nonzero_force"] == 0.0
    assert stats["visits"] == np.zeros((10, 10), dtype=int).tolist()


# ---------------------------------------------------------------------------- push tasks


def _check_geometry(t, footprint, distance=0.06):
    """The gripper starts ``footprint + PUSH_CLEARANCE`` behind the object on the push line, low,
    fingers across the push, and the goal image's gripper is moved with the object."""
    u = (np.array(t.goal_xy) - np.array(t.start_xy)) / distance
    assert np.hypot(*u) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(t.ee_start[:2], np.array(t.start_xy) - (footprint + PUSH_CLEARANCE) * u, atol=1e-9)
    assert t.ee_start[2] == PUSH_HEIGHT == t.ee_goal[2]
    yaw = t.ee_start[3]
    assert -math.pi / 2 <= yaw <= math.pi / 2 and t.ee_goal[3] == yaw
    assert abs(math.cos(yaw) * u[0] + math.sin(yaw) * u[1]) == pytest.approx(1.0, abs=1e-9)  # hand x along the push
    np.testing.assert_allclose(np.array(t.ee_goal[:2]) - t.ee_start[:2], np.array(t.goal_xy) - t.start_xy, atol=1e-12)
    assert all(-0.13 - 1e-12 <= v <= 0.13 + 1e-12 for v in t.ee_start[:2])  # the workspace


def test_make_push_tasks_are_reproducible_and_inside_the_workspace():
    env = BinArmEnv("B", image_size=(48, 64), render_mode=None)
    try:
        tasks = make_push_tasks(env, 6, seed=7)
        assert [t.seed for t in tasks] == list(range(7, 13))
        for t in tasks:
            env.reset(seed=t.seed)
            positions = env.object_positions()[:, :2]
            assert 0 <= t.object_index < len(positions)
            np.testing.assert_allclose(t.start_xy, positions[t.object_index], atol=1e-12)
            assert math.dist(t.start_xy, t.goal_xy) == pytest.approx(0.06, abs=1e-12)
            assert all(-0.12 - 1e-12 <= v <= 0.12 + 1e-12 for v in t.goal_xy)  # workspace less 1 cm
            _check_geometry(t, env.objects[t.object_index].footprint)
        assert make_push_tasks(env, 6, seed=7) == tasks
        other = make_push_tasks(env, 6, seed=100)
        assert [t.seed for t in other] == list(range(100, 106))
        assert [t.goal_xy for t in other] != [t.goal_xy for t in tasks]
    finally:
        env.close()


def test_a_push_task_starts_at_the_object_and_a_straight_push_solves_it():
    # the task is the push, not the search: the gripper starts low behind the object without moving
    # it, and pushing straight at the goal for the task's steps reaches it (a task no planner could
    # solve would make the control check meaningless)
    env = BinArmEnv("B", image_size=(48, 64))
    try:
        tasks = make_push_tasks(env, 10, seed=950_000, distance=0.06)
        hits = 0
        for t in tasks:
            env.reset(seed=t.seed)
            objects = env.object_positions()
            env.reset(seed=t.seed, options=t.reset_options)
            np.testing.assert_allclose(env.object_positions(), objects, atol=5e-3)  # the same scene
            np.testing.assert_allclose(env.object_positions()[t.object_index], objects[t.object_index], atol=2e-3)
            np.testing.assert_allclose(env.ee_pose()[:2], t.ee_start[:2], atol=5e-3)
            assert env.ee_pose()[2] < 0.045  # under the autograsp height: a closed-finger pusher
            u = (np.array(t.goal_xy) - np.array(t.start_xy)) / 0.06
            for _ in range(8):
                left = np.array(t.ee_goal[:2]) - env.target_pose[:2]
                step = np.clip(left / 0.03, -1, 1)  # XYZ_PER_UNIT: 3 cm per action unit
                env.step(np.array([step[0], step[1], 0.0, 0.0, 0.0], dtype=np.float32))
            hits += float(np.linalg.norm(env.object_positions()[t.object_index, :2] - t.goal_xy)) < SUCCESS_RADIUS
            assert np.dot(env.object_positions()[t.object_index, :2] - t.start_xy, u) > 0.01  # pushed along
        assert hits >= 6  # most: a pushed object can slide off the pads sideways
    finally:
        env.close()


def test_the_goal_image_shows_the_object_at_the_goal_and_the_gripper_moved_with_it():
    env = BinArmEnv("B", image_size=(48, 64))
    try:
        (t,) = make_push_tasks(env, 1, seed=950_003, distance=0.06)
        env.reset(seed=t.seed, options=t.reset_options)
        before = env.render()
        goal = goal_image(env, t)
        assert np.array_equal(env.render(), before)  # the episode is untouched
        # a straight push ends in (nearly) that picture: much closer to it than the start is
        for _ in range(8):
            left = np.array(t.ee_goal[:2]) - env.target_pose[:2]
            step = np.clip(left / 0.03, -1, 1)
            env.step(np.array([step[0], step[1], 0.0, 0.0, 0.0], dtype=np.float32))
        assert np.linalg.norm(env.object_positions()[t.object_index, :2] - t.goal_xy) < SUCCESS_RADIUS
        mse = lambda a, b: float(np.mean((a.astype(float) - b.astype(float)) ** 2))  # noqa: E731
        assert mse(env.render(), goal) < 0.5 * mse(before, goal)
        without_arm_moved = env.render_with_objects({t.object_index: t.goal_xy}, ee=t.ee_start)
        assert mse(env.render(), goal) < 0.5 * mse(env.render(), without_arm_moved)  # the gripper is drawn moved
    finally:
        env.close()


def test_goal_per_episode_collects_from_the_task_start_pose():
    from lerobot_advcurio.data.collect import rollout_episode

    env = BinArmEnv("B", image_size=(48, 64), episode_length=3)
    try:
        actor = GoalPerEpisode(ScriptedPolicy([np.zeros(5)] * 3), env, distance=0.06)
        actor.policy.observations = []
        arrays = rollout_episode(env, _Obs(actor), seed=950_001, steps=3)
        (t,) = make_push_tasks(env, 1, seed=950_001, distance=0.06)
        np.testing.assert_allclose(arrays["state"][0, :2], t.ee_start[:2], atol=5e-3)  # the first frame
        (goal,) = actor.policy.policy.goals
        env.reset(seed=t.seed, options=t.reset_options)
        assert torch.equal(goal, goal_tensor(goal_image(env, t)))
        with pytest.raises(RuntimeError, match=r"reset_options\(seed\)"):
            GoalPerEpisode(actor.policy, env, distance=0.06).reset(seed=3)
    finally:
        env.close()


class _Obs:
    """Passes a ``GoalPerEpisode`` through with ``ScriptedPolicy`` fed the step count."""

    def __init__(self, actor):
        self.actor, self.t = actor, 0

    def reset_options(self, seed):
        return self.actor.reset_options(seed)

    def reset(self, seed=None):
        self.t = 0
        self.actor.reset(seed=seed)

    def __call__(self, obs):
        self.t += 1
        return np.zeros(5, dtype=np.float32)


class FixedObjects:
    """A stand-in env whose objects always reset to the given xy positions (footprint 2 cm)."""

    def __init__(self, *xy):
        self.positions = np.array([[x, y, 0.02] for x, y in xy])
        self.objects = [SimpleNamespace(footprint=0.02) for _ in xy]
        self.seeds = []

    def reset(self, seed=None, options=None):
        self.seeds.append(seed)
        return {}, {}

    def object_positions(self):
        return self.positions.copy()


def test_make_push_tasks_near_a_corner_keeps_goal_and_gripper_inside():
    # from (0.09, 0.09) the goal must stay within 0.12 (u <= 0.5 per axis) and the gripper start,
    # 0.047 m behind, within 0.13 (u >= -0.85 per axis)
    env = FixedObjects((0.09, 0.09))
    tasks = make_push_tasks(env, 20, seed=3)
    assert env.seeds == list(range(3, 23))
    for t in tasks:
        assert t.object_index == 0 and t.start_xy == (0.09, 0.09)
        assert math.dist(t.start_xy, t.goal_xy) == pytest.approx(0.06, abs=1e-12)
        assert max(t.goal_xy) <= 0.12 + 1e-12
        _check_geometry(t, 0.02)


def test_make_push_tasks_picks_an_object_that_fits_before_falling_back():
    # object 0 in the corner cannot be pushed from behind inside the workspace; object 1 can
    env = FixedObjects((0.13, 0.13), (0.0, 0.0))
    assert {t.object_index for t in make_push_tasks(env, 10, seed=0)} == {1}


def test_make_push_tasks_falls_back_to_pushing_towards_the_centre():
    # at (0.3, 0.4) every goal 6 cm away has x >= 0.24 > 0.12: no random direction fits, so the
    # fallback moves it 6 cm towards the centre, (0.3, 0.4) - 0.06 * (0.6, 0.8) = (0.264, 0.352),
    # and clips that into the goal area [-0.12, 0.12]^2; the gripper start is clipped to the workspace
    (task,) = make_push_tasks(FixedObjects((0.3, 0.4)), 1, seed=0)
    assert task.start_xy == pytest.approx((0.3, 0.4))
    assert task.goal_xy == pytest.approx((0.12, 0.12), abs=1e-12)
    assert task.ee_start[:2] == pytest.approx((0.13, 0.13))
    # past the border on one axis: (0.2, 0) -> 6 cm towards the centre (0.14, 0) -> clipped (0.12, 0)
    (task,) = make_push_tasks(FixedObjects((0.2, 0.0)), 1, seed=0)
    assert task.goal_xy == pytest.approx((0.12, 0.0), abs=1e-12)
    assert task.ee_start[3] == pytest.approx(0.0)  # pushing along -x: the hand's x axis along it


def test_make_push_tasks_refuses_a_distance_that_cannot_stay_inside():
    for bad in (0.0, -0.01, 0.121, 0.4):
        with pytest.raises(ValueError, match=r"push distance .* must be in \(0, 0\.120\]"):
            make_push_tasks(FixedObjects((0.0, 0.0)), 1, seed=0, distance=bad)
    # the largest allowed distance from the centre: every direction fits
    (task,) = make_push_tasks(FixedObjects((0.0, 0.0)), 1, seed=0, distance=0.12)
    assert np.hypot(*task.goal_xy) == pytest.approx(0.12) and max(map(abs, task.goal_xy)) <= 0.12 + 1e-12


class ScriptedEnv:
    """Object ``i`` starts at ``starts[i]``; ``step(action)`` moves object ``action[0]`` to ``action[1:3]``."""

    def __init__(self, starts, terminate_at=None):
        self.starts = np.array([[x, y, 0.02] for x, y in starts])
        self.terminate_at = terminate_at
        self.calls = []

    def reset(self, seed=None, options=None):
        self.positions, self.steps = self.starts.copy(), 0
        self.calls.append(("reset", seed, options))
        return {"t": 0}, {}

    def object_positions(self):
        return self.positions.copy()

    def render_with_objects(self, xy, ee=None):
        self.calls.append(("render", dict(xy), ee))
        image = np.zeros((4, 6, 3), dtype=np.uint8)
        image[1, 2] = (255, 51, 0)
        return image

    def step(self, action):
        self.positions[int(action[0]), :2] = action[1:3]
        self.steps += 1
        return {"t": self.steps}, 0.0, self.steps == self.terminate_at, False, {}


class GoalRecorder(nn.Module):
    def __init__(self):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(1))
        self.goals = []

    def set_goal(self, goal):
        self.goals.append(goal)


class ScriptedPolicy:
    """Plays ``actions`` in order (the ``EnvPolicy`` interface: ``reset``, ``__call__``, ``.policy``)."""

    def __init__(self, actions):
        self.actions = list(actions)
        self.policy = GoalRecorder()
        self.seeds = []
        self.observations = []

    def reset(self, seed=None):
        self.seeds.append(seed)

    def __call__(self, obs):
        self.observations.append(obs["t"])
        return np.asarray(self.actions[len(self.observations) - 1], dtype=np.float64)


@pytest.mark.parametrize(
    ("final", "success"),
    [
        ((0.0299, 0.0), True),
        ((0.03, 0.0), False),  # the radius itself is a miss: strictly within
        ((0.0301, 0.0), False),
        ((0.021, 0.021), True),  # Euclidean: sqrt(2) * 0.021 = 0.0297
        ((0.0213, 0.0213), False),  # sqrt(2) * 0.0213 = 0.0301, though each axis is within 3 cm
    ],
)
def test_run_push_task_success_is_strictly_within_the_radius(final, success):
    assert SUCCESS_RADIUS == 0.03
    env = ScriptedEnv([(-0.05, 0.05), (0.07, 0.0)])
    task = PushTask(
        seed=11,
        object_index=1,
        start_xy=(0.07, 0.0),
        goal_xy=(0.0, 0.0),
        ee_start=(0.1, 0.0, 0.02, 0.0),
        ee_goal=(0.03, 0.0, 0.02, 0.0),
    )
    # first move the other object onto the goal (must not count), then object 1 to ``final``
    policy = ScriptedPolicy([(0, 0.0, 0.0), (1, *final)])
    result = run_push_task(env, policy, task, steps=2)
    assert result["success"] is success
    assert result["initial_distance"] == pytest.approx(0.07)
    assert result["final_distance"] == pytest.approx(math.hypot(*final))
    assert result["seed"] == 11 and result["object_index"] == 1 and result["goal_xy"] == (0.0, 0.0)
    assert env.calls == [
        ("reset", 11, {"ee_start": (0.1, 0.0, 0.02, 0.0)}),
        ("render", {1: (0.0, 0.0)}, (0.03, 0.0, 0.02, 0.0)),
    ]
    assert policy.seeds == [11] and policy.observations == [0, 1]
    (goal,) = policy.policy.goals  # the rendered goal image as the predictor's frame: (1, 3, h, w) in [0, 1]
    assert goal.shape == (1, 3, 4, 6) and goal.dtype == torch.float32
    assert goal[0, :, 1, 2].tolist() == pytest.approx([1.0, 0.2, 0.0])
    assert float(goal.sum()) == pytest.approx(1.2)


EE = (0.1, 0.0, 0.02, 0.0)  # a gripper pose the stand-in env ignores


def test_run_push_task_stops_when_the_episode_terminates_and_control_aggregates():
    # terminated after the first step: the second (winning) move is never played
    env = ScriptedEnv([(0.07, 0.0)], terminate_at=1)
    task = PushTask(0, 0, (0.07, 0.0), (0.0, 0.0), EE, EE)
    policy = ScriptedPolicy([(0, 0.05, 0.0), (0, 0.0, 0.0)])
    result = run_push_task(env, policy, task, steps=5)
    assert policy.observations == [0]
    assert result["final_distance"] == pytest.approx(0.05) and result["success"] is False

    env = ScriptedEnv([(0.07, 0.0)])
    tasks = [PushTask(1, 0, (0.07, 0.0), (0.0, 0.0), EE, EE), PushTask(2, 0, (0.07, 0.0), (0.08, 0.0), EE, EE)]

    class PerTask(ScriptedPolicy):  # task 1: to 0.01 from its goal (hit), task 2: 0.05 from its goal (miss)
        def __call__(self, obs):
            return np.array([0, 0.01, 0.0]) if self.seeds[-1] == 1 else np.array([0, 0.03, 0.0])

    out = evaluate_control(env, PerTask([]), tasks, steps=1, progress=False)
    assert out["success_rate"] == 0.5
    assert out["mean_final_distance"] == pytest.approx((0.01 + 0.05) / 2)
    assert out["mean_initial_distance"] == pytest.approx((0.07 + 0.01) / 2)
    assert [r["success"] for r in out["tasks"]] == [True, False]
    assert evaluate_control(env, PerTask([]), [], steps=1, progress=False)["success_rate"] == 0.0


# ---------------------------------------------------------------------------- goal objective


def goal_policy() -> AdvCurioPolicy:
    cfg = AdvCurioConfig(
        preset="tiny",
        device="cpu",
        planning_objective="goal_distance",
        horizon=1,
        action_repeat=1,
        replan_interval=1,
        cem_samples=8,
        cem_elites=2,
        cem_iterations=1,
        cem_workers=1,
        cem_bf16=False,
        channels_last=False,
    )
    cfg.input_features = {
        "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 48, 64)),
        "observation.state": PolicyFeature(FeatureType.STATE, (5,)),
    }
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    torch.manual_seed(0)
    return AdvCurioPolicy(cfg).eval()


def test_goal_distance_needs_a_goal_and_scores_the_pixel_distance_to_it():
    policy = goal_policy()
    g = torch.Generator().manual_seed(0)
    context = torch.rand(1, 2, 3, 48, 64, generator=g).expand(2, -1, -1, -1, -1).contiguous()  # C = 2
    states = torch.randn(1, 2, 5, generator=g).expand(2, -1, -1).contiguous()
    actions = torch.tensor(
        [
            [[0.0] * 5, [1.0, 1.0, -1.0, 0.5, 1.0]],  # 1 past action + H = 1 future action
            [[0.0] * 5, [-1.0, -1.0, 1.0, -0.5, -1.0]],
        ]
    )
    with pytest.raises(RuntimeError, match=r"goal_distance needs policy\.set_goal"):
        policy.score(context, actions, states)
    with pytest.raises(RuntimeError, match=r"set_goal"):  # also through the planner
        policy.select_action({"observation.images.top": context[:1, -1], "observation.state": states[:1, -1]})

    with torch.no_grad():
        predicted = policy.predictor(context, actions, states)[:, -1]  # (2, 3, h, w): H = 1 frame each
    assert float((predicted[0] - predicted[1]).abs().max()) > 1e-4  # the actions matter
    policy.set_goal(predicted[:1].expand(2, -1, -1, -1))  # the goal: what the first actions lead to
    scores = policy.score(context, actions, states)
    assert scores.shape == (2,)
    assert float(scores[0]) == pytest.approx(0.0, abs=1e-10)  # MSE of a frame to itself
    assert float(scores[1]) == pytest.approx(float(((predicted[1] - predicted[0]) ** 2).mean()), rel=1e-4)
    assert float(scores[1]) > 0

    policy.reset()
    action = policy.select_action({"observation.images.top": context[:1, -1], "observation.state": states[:1, -1]})
    assert action.shape == (1, 5) and torch.all(action.abs() <= 1)
    policy.set_goal(None)
    with pytest.raises(RuntimeError, match=r"set_goal\(goal_image\) first"):
        policy.score(context, actions, states)


def test_wall_stats_count_clipped_motion_and_frames_near_the_side_walls():
    from lerobot_advcurio.experiments.transfer.exploration import wall_stats

    state = np.array([[0.0, 0.0, 0.1], [0.12, 0.0, 0.1], [0.0, -0.115, 0.1], [0.05, 0.05, 0.1]])
    action = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, -0.5, 0.5], [0, 0, 0]])
    applied = np.array([[1.0, 0, 0], [0.25, 0, 0], [0, -0.5, 0.5], [0, 0, 0]])
    stats = wall_stats(state, action, applied)
    assert stats["lost_motion"] == pytest.approx(0.75 / 3.0)
    assert stats["near_wall"] == pytest.approx(0.5)  # x = 0.12 and y = -0.115 are within 2 cm
    assert wall_stats(state, np.zeros((4, 3)), np.zeros((4, 3)))["lost_motion"] == 0.0


def test_visit_entropy_measures_how_evenly_visits_spread_and_does_not_saturate():
    from lerobot_advcurio.experiments.transfer.exploration import ENTROPY_CELLS, visit_entropy

    assert visit_entropy(np.ones((4, 4))) == pytest.approx(1.0)
    assert visit_entropy(np.eye(1, 16).reshape(4, 4) * 7) == 0.0
    assert visit_entropy(np.array([[5, 5], [0, 0]])) == pytest.approx(np.log(2) / np.log(4))
    assert visit_entropy(np.zeros((3, 3))) == 0.0
    # every coarse cell visited in both, so the cell count cannot tell them apart; the entropy can
    rng = np.random.default_rng(0)
    edges = np.linspace(-0.13, 0.13, CELLS + 1)
    centres = (edges[:-1] + edges[1:]) / 2
    grid = np.array([(x, y) for x in centres for y in centres])
    lumped = np.concatenate([grid, np.tile([[0.005, 0.005]], (900, 1))])
    even = np.concatenate([grid, rng.uniform(-0.129, 0.129, size=(900, 2))])
    for xy in (lumped, even):
        assert (visit_counts(xy) > 0).sum() == CELLS * CELLS
    fine = [visit_entropy(visit_counts(xy, ENTROPY_CELLS)) for xy in (lumped, even)]
    assert fine[1] > 0.95 and fine[0] < 0.6, fine
    cols = {
        "state": np.column_stack([even, np.zeros((len(even), 3))]),
        "gripper_force": np.zeros(len(even)),
        "grasped": np.zeros(len(even), dtype=bool),
        "episode_index": np.zeros(len(even), dtype=np.int64),
    }
    assert exploration_stats(cols)["visit_entropy"] == pytest.approx(fine[1])
    cols["action"] = np.ones((len(even), 5))
    cols["applied_action"] = np.ones((len(even), 5))
    with_walls = exploration_stats(cols)
    assert with_walls["lost_motion"] == 0.0 and 0 < with_walls["near_wall"] < 1


def test_collected_object_positions_measure_how_far_the_arm_moved_things(tmp_path):
    """Every frame stores the objects' xyz as the sim had them (zero-padded to the domain's most
    objects); the per-episode displacement is near zero when the arm stays away and clearly
    positive when a scripted push drives an object across the bin."""
    from lerobot_advcurio.data.collect import CollectionSpec, collect, max_objects
    from lerobot_advcurio.data.scripted_policy import InteractionPolicy
    from lerobot_advcurio.experiments.transfer.exploration import dataset_columns, object_displacement

    steps, width = 30, max_objects("B")

    class Still:  # commands no motion: objects only settle
        def __call__(self, observation):
            return np.zeros(5, dtype=np.float32)

    env = BinArmEnv("B", image_size=(48, 64), episode_length=steps)
    try:
        roots = {}
        for name, policy in (("still", Still()), ("push", InteractionPolicy(env, seed=3, modes=("push_across",)))):
            spec = CollectionSpec("B", name, 3, (48, 64), False, steps, True, f"local/{name}")
            roots[name] = tmp_path / name
            collect(env, policy, spec, roots[name], 1, progress=False)
        env.reset(seed=3)
        first = env.object_positions().reshape(-1)
    finally:
        env.close()
    columns = {name: dataset_columns(f"local/{name}", root) for name, root in roots.items()}
    pos = columns["still"]["object_positions"]
    assert pos.shape == (steps, 3 * width)
    np.testing.assert_allclose(pos[0, : len(first)], first, atol=1e-6)
    assert not pos[:, len(first) :].any()  # no object past the episode's last
    still, push = object_displacement(columns["still"])[0], object_displacement(columns["push"])[0]
    assert still < 0.005 and push > 0.03, (still, push)


def test_a_still_arm_moves_no_object_on_any_scene():
    """A policy that commands no motion scores ~0 displacement on every scene. Objects that rest
    against each other jitter by up to ~1 cm a frame (scene 0 here): summed as a path, a still arm's
    episode scored 0.15 m, about what every arm of the committed run scored."""
    from lerobot_advcurio.experiments.transfer.exploration import object_displacement

    env = BinArmEnv("B", image_size=(48, 64), episode_length=30)
    positions, states, episodes = [], [], []
    try:
        for seed in range(5):
            obs, _ = env.reset(seed=seed)
            for _ in range(31):
                positions.append(env.object_positions().reshape(-1).copy())
                states.append(obs["agent_pos"].copy())
                episodes.append(seed)
                obs, *_ = env.step(np.zeros(5, dtype=np.float32))
    finally:
        env.close()
    width = max(len(p) for p in positions)
    pos = np.stack([np.pad(p, (0, width - len(p))) for p in positions])
    columns = {"object_positions": pos, "state": np.stack(states), "episode_index": np.asarray(episodes)}
    displacement = object_displacement(columns)
    assert max(displacement) < 0.005, displacement
    # the same objects, had the gripper passed next to each of them, count in full
    columns["state"] = np.concatenate([pos[:, :2], np.zeros((len(pos), 3))], axis=1)  # at object 0
    assert object_displacement(columns)[0] > 0.0
