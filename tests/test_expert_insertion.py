"""Scripted insertion experts (PegInsertionSide-v1, PlugCharger-v1) in real ManiSkill (CPU sim, state obs)."""

import pytest
import torch

from expert_helpers import (assert_per_state_action, assert_reset_mask_clears_only_masked_envs, perturb, run_expert,
                            task_envs, tcp_pose)
from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_OPEN, task_spec
from lerobot_magic.experts.base import make_expert
from lerobot_magic.experts.insertion import PegInsertionSideExpert, PlugChargerExpert, _top_down_rotation

PEG, CHARGER = "PegInsertionSide-v1", "PlugCharger-v1"


envs = task_envs()


@pytest.mark.parametrize("task,seed", [(PEG, 0), (PEG, 1), (CHARGER, 0), (CHARGER, 1)])
def test_expert_succeeds(envs, task, seed):
    env = envs(task)
    env.reset(seed=seed)
    steps = run_expert(env, make_expert(task), task_spec(task).max_episode_steps)
    assert steps is not None, f"{task}: expert failed on seed {seed}"


@pytest.mark.parametrize("task", [PEG, CHARGER])
def test_act_is_a_per_state_function(envs, task):
    env = envs(task)
    env.reset(seed=5)
    assert_per_state_action(env, task, make_expert(task), GRIPPER_OPEN)  # open while approaching


def drag_held_object(env, task, shift, rotation, steps):
    """Hold the gripper closed and jump the TCP target by `shift` (m) and `rotation` (Euler XYZ, rad)."""
    tcp = tcp_pose(env, task)
    euler = se3.matrix_to_euler_xyz(se3.quaternion_to_matrix(torch.tensor(tcp[3:], dtype=torch.float64)))
    off = torch.tensor([[*(torch.tensor(tcp[:3]) + torch.tensor(shift)), *(euler + torch.tensor(rotation)), -1.0]])
    for _ in range(steps):
        env.step(off.float())


def test_peg_takeover_while_holding_it_off_axis(envs):
    """A fresh expert (no memory) takes over a held peg that was dragged off the insertion axis and tilted."""
    env = envs(PEG)
    env.reset(seed=2)
    expert = make_expert(PEG)
    for _ in range(60):
        env.step(expert.act(env))
        if bool(expert.close_steps.ge(expert.close_duration).all()):
            break
    drag_held_object(env, PEG, [0.05, -0.03, 0.12], [0.2, 0.0, 0.3], steps=15)
    assert env.unwrapped.agent.is_grasping(env.unwrapped.peg).all(), "the perturbation should keep the peg in hand"
    assert run_expert(env, make_expert(PEG), 150) is not None


def test_charger_takeover_near_the_receptacle(envs):
    """Knock the held charger centimetres off the axis (and rolled) just before insertion, then hand over."""
    env = envs(CHARGER)
    env.reset(seed=4)
    expert = make_expert(CHARGER)
    for _ in range(45):
        env.step(expert.act(env))
    drag_held_object(env, CHARGER, [-0.02, 0.03, 0.02], [0.15, 0.0, -0.2], steps=10)
    assert env.unwrapped.agent.is_grasping(env.unwrapped.charger).all()
    assert run_expert(env, make_expert(CHARGER), 200) is not None


def test_charger_takeover_from_a_perturbed_state(envs):
    """Drive the TCP somewhere else with the gripper half closed, then hand over."""
    env = envs(CHARGER)
    env.reset(seed=3)
    perturb(env, CHARGER, -0.08, 0.08, 0.08)
    assert run_expert(env, make_expert(CHARGER), 250) is not None


def test_reset_mask_clears_only_masked_envs():
    assert_reset_mask_clears_only_masked_envs(PlugChargerExpert())
    assert PegInsertionSideExpert().task == PEG


def test_top_down_rotation_points_tool_x_along_the_horizontal_direction():
    g = torch.Generator().manual_seed(0)
    direction = torch.randn(32, 3, generator=g, dtype=torch.float64)
    R = _top_down_rotation(direction)
    torch.testing.assert_close(R.transpose(-1, -2) @ R, torch.eye(3, dtype=torch.float64).expand(32, 3, 3))
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(32, dtype=torch.float64))
    torch.testing.assert_close(R[:, :, 2], torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).expand(32, 3))
    horizontal = direction[:, :2] / direction[:, :2].norm(dim=-1, keepdim=True)
    torch.testing.assert_close(R[:, :2, 0], horizontal)
