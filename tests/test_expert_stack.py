"""Scripted StackCube / StackPyramid experts in real ManiSkill (CPU sim, state obs)."""

import math

import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from expert_helpers import (assert_batched_act_matches_each_env_alone, assert_per_state_action,
                            assert_reset_mask_clears_only_masked_envs, perturb, run_expert, task_envs)
from lerobot_magic.envs.maniskill import GRIPPER_OPEN
from lerobot_magic.experts.base import make_expert, wrap_half_turn
from lerobot_magic.experts.stack import StackCubeExpert, StackPyramidExpert

CUBE, PYRAMID = "StackCube-v1", "StackPyramid-v1"
envs = task_envs(**{CUBE: 150, PYRAMID: 400})
HOLD = 5  # success must still hold this many steps later (at rest)


@pytest.mark.parametrize("seed", [0, 1])
def test_stack_cube_succeeds(envs, seed):
    env = envs(CUBE)
    env.reset(seed=seed)
    steps = run_expert(env, make_expert(CUBE), 150, HOLD)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 100


@pytest.mark.parametrize("seed", [2, 6])
def test_stack_pyramid_succeeds(envs, seed):
    env = envs(PYRAMID)
    env.reset(seed=seed)
    steps = run_expert(env, make_expert(PYRAMID), 400, HOLD)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 200


@pytest.mark.parametrize("task", [CUBE, PYRAMID])
def test_act_is_a_per_state_function(envs, task):
    env = envs(task)
    env.reset(seed=5)
    assert_per_state_action(env, task, make_expert(task), GRIPPER_OPEN)  # open while approaching


def test_stack_cube_takes_over_from_a_perturbed_state(envs):
    env = envs(CUBE)
    env.reset(seed=3)
    perturb(env, CUBE, 0.08, -0.1, 0.06)
    assert run_expert(env, make_expert(CUBE), 138, HOLD) is not None


def test_stack_pyramid_takes_over_with_the_first_cube_already_placed(envs):
    """Start mid-task: red already beside green (on green's face away from blue), blue still on the table."""
    pyramid_env = envs(PYRAMID)
    pyramid_env.reset(seed=4)
    u = pyramid_env.unwrapped
    b, c = u.cubeB.pose, u.cubeC.pose.p[0]
    R_b = b.to_transformation_matrix()[0, :3, :3]
    normals = torch.cat([R_b[:, :2], -R_b[:, :2]], dim=1).T  # green's four horizontal face normals (4, 3)
    slots = b.p[0] + 0.048 * normals
    u.cubeA.set_pose(Pose.create_from_pq(p=slots[(slots - c).norm(dim=-1).argmax()][None], q=b.q))
    expert = StackPyramidExpert(PYRAMID)
    assert run_expert(pyramid_env, expert, 250, HOLD) is not None


def test_batched_act_matches_each_env_alone(envs):
    """N envs in different phases (approach, carrying red, placing blue) get the actions they get alone."""
    env = envs(PYRAMID)
    env.reset(seed=0)
    assert_batched_act_matches_each_env_alone(env, lambda: StackPyramidExpert(PYRAMID), ("cubeA", "cubeB", "cubeC"),
                                              (0, 40, 80))


def test_grasp_avoids_landing_a_finger_on_a_neighbour():
    expert = StackCubeExpert(CUBE)
    cube = torch.tensor([[0.6, 0.0, 0.02]], dtype=torch.float64)
    # A neighbour 6 cm away along base y sits under a finger of the yaw-0 grasp (fingers close along y)
    # and well clear of the yaw-90 one.
    neighbour = torch.tensor([[[0.6, 0.06, 0.02]]], dtype=torch.float64)
    yaw0 = expert._finger_clearance(cube, torch.zeros(1, dtype=torch.float64), neighbour)
    yaw90 = expert._finger_clearance(cube, torch.full((1,), math.pi / 2, dtype=torch.float64), neighbour)
    assert yaw0.item() < expert.finger_clearance < yaw90.item()


def test_gripper_yaw_stays_within_the_wrist_range():
    expert = StackCubeExpert(CUBE)
    tcp_yaw = torch.tensor([1.5, 1.5, -1.5, 0.0], dtype=torch.float64)
    error = torch.tensor([0.4, 0.1, -0.4, 0.4], dtype=torch.float64)
    shifted = expert._within_wrist(tcp_yaw, error, math.pi)
    torch.testing.assert_close(shifted, torch.tensor([0.4 - math.pi, 0.1, math.pi - 0.4, 0.4], dtype=torch.float64))
    assert ((tcp_yaw + shifted).abs() <= expert.wrist_yaw_limit).all()


def test_gripper_yaw_wraps_to_a_half_turn():
    angles = torch.linspace(-7, 7, 301, dtype=torch.float64)
    wrapped = wrap_half_turn(angles)
    assert (wrapped >= -math.pi / 2 - 1e-9).all() and (wrapped < math.pi / 2 + 1e-9).all()
    half_turns = (angles - wrapped) / math.pi
    torch.testing.assert_close(half_turns, half_turns.round())


def test_reset_mask_clears_only_masked_envs():
    assert_reset_mask_clears_only_masked_envs(StackPyramidExpert(PYRAMID))
