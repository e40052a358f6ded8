"""Scripted PickCube expert in real ManiSkill (CPU sim, state obs)."""

import math

import numpy as np
import pytest
import torch

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env
from lerobot_magic.experts.base import limit_step, make_expert
from lerobot_magic.experts.pickcube import PickCubeExpert, _wrap_quarter_turn

TASK = "PickCube-v1"


@pytest.fixture(scope="module")
def env():
    env = make_maniskill_env(TASK, "state", max_episode_steps=100)
    yield env
    env.close()


def run_expert(env, expert, steps_left=100):
    for step in range(steps_left):
        _, _, _, _, info = env.step(expert.act(env))
        if bool(info["success"].all()):
            return step + 1
    return None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_succeeds(env, seed):
    env.reset(seed=seed)
    expert = make_expert(TASK)
    steps = run_expert(env, expert)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 90


def test_act_is_a_per_state_function(env):
    env.reset(seed=5)
    expert = make_expert(TASK)
    first, again = expert.act(env), expert.act(env)
    assert isinstance(first, torch.Tensor) and first.shape == (1, 7) and first.dtype == torch.float32
    assert torch.isfinite(first).all()
    torch.testing.assert_close(first, again)  # same state, no memory engaged -> same answer
    # Targets are base-frame TCP poses a short step from the current TCP (the adapter's frame).
    tcp = ObservationAdapter(env, TASK, "state")(env.unwrapped.get_obs())["observation.tcp_pose"]
    step = np.linalg.norm(first[0, :3].numpy() - tcp[0, :3])
    assert step <= PickCubeExpert.max_translation_per_step + 1e-4
    assert 0.4 < tcp[0, 0] < 0.8, "TCP x should be ~0.6 m in front of the base (world x is ~0)"
    assert first[0, 6].item() == 1.0  # gripper open while approaching


def test_expert_takes_over_from_a_perturbed_state(env):
    """Drive the TCP somewhere else with the gripper half closed, then hand over."""
    env.reset(seed=3)
    adapter = ObservationAdapter(env, TASK, "state")
    tcp = adapter(env.unwrapped.get_obs())["observation.tcp_pose"][0]
    off = torch.tensor([[tcp[0] - 0.08, tcp[1] + 0.08, 0.08, math.pi, 0.0, 0.5, -0.2]], dtype=torch.float32)
    for _ in range(12):
        env.step(off)
    expert = make_expert(TASK)
    assert run_expert(env, expert, steps_left=88) is not None


def test_reset_mask_clears_only_masked_envs():
    expert = PickCubeExpert(TASK)
    expert.close_steps = torch.tensor([3, 4, 5])
    expert.reset(torch.tensor([True, False, True]))
    assert expert.close_steps.tolist() == [0, 4, 0]
    expert.reset()
    assert expert.close_steps.tolist() == [0, 0, 0]


def test_grasp_yaw_is_the_nearest_quarter_turn():
    angles = torch.linspace(-7, 7, 301, dtype=torch.float64)
    wrapped = _wrap_quarter_turn(angles)
    assert (wrapped >= -math.pi / 4 - 1e-9).all() and (wrapped < math.pi / 4 + 1e-9).all()
    quarter_turns = (angles - wrapped) / (math.pi / 2)
    torch.testing.assert_close(quarter_turns, quarter_turns.round())


def test_limit_step_bounds_translation_and_rotation():
    g = torch.Generator().manual_seed(0)
    current = se3.make_pose(se3.axis_angle_to_matrix(torch.randn(64, 3, generator=g, dtype=torch.float64)),
                            torch.randn(64, 3, generator=g, dtype=torch.float64))
    target = se3.make_pose(se3.axis_angle_to_matrix(torch.randn(64, 3, generator=g, dtype=torch.float64)),
                           torch.randn(64, 3, generator=g, dtype=torch.float64))
    command = limit_step(current, target, 0.03, 0.25)
    assert ((command[:, :3, 3] - current[:, :3, 3]).norm(dim=-1) <= 0.03 + 1e-9).all()
    angle = se3.rotation_geodesic_distance(current[:, :3, :3], command[:, :3, :3])
    assert (angle <= 0.25 + 1e-6).all()
    # A close target is reached exactly, so the expert can hold still.
    near = limit_step(current, current.clone(), 0.03, 0.25)
    torch.testing.assert_close(near, current)
