"""Scripted PickCube expert in real ManiSkill (CPU sim, state obs)."""

import math

import pytest
import torch

from expert_helpers import (assert_per_state_action, assert_reset_mask_clears_only_masked_envs, perturb, run_expert,
                            task_envs, tcp_pose)
from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_OPEN
from lerobot_magic.experts.base import limit_step, make_expert, wrap_quarter_turn
from lerobot_magic.experts.pickcube import PickCubeExpert

TASK = "PickCube-v1"
envs = task_envs(**{TASK: 100})


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_succeeds(envs, seed):
    env = envs(TASK)
    env.reset(seed=seed)
    steps = run_expert(env, make_expert(TASK), 100)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 90


def test_act_is_a_per_state_function(envs):
    env = envs(TASK)
    env.reset(seed=5)
    assert_per_state_action(env, TASK, make_expert(TASK), GRIPPER_OPEN)  # open while approaching
    # Targets are base-frame TCP poses a short step from the current TCP (the adapter's frame).
    assert 0.4 < tcp_pose(env, TASK)[0] < 0.8, "TCP x should be ~0.6 m in front of the base (world x is ~0)"


def test_expert_takes_over_from_a_perturbed_state(envs):
    env = envs(TASK)
    env.reset(seed=3)
    perturb(env, TASK, -0.08, 0.08, 0.08)
    assert run_expert(env, make_expert(TASK), 88) is not None


def test_reset_mask_clears_only_masked_envs():
    assert_reset_mask_clears_only_masked_envs(PickCubeExpert(TASK))


def test_grasp_yaw_is_the_nearest_quarter_turn():
    angles = torch.linspace(-7, 7, 301, dtype=torch.float64)
    wrapped = wrap_quarter_turn(angles)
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
