"""Scripted LiftPegUpright expert in real ManiSkill (CPU sim, state obs)."""

import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from expert_helpers import (assert_batched_act_matches_each_env_alone, assert_per_state_action,
                            assert_reset_mask_clears_only_masked_envs, perturb, run_expert, task_envs)
from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_OPEN
from lerobot_magic.experts.base import make_expert
from lerobot_magic.experts.lift_peg import LiftPegUprightExpert

TASK = "LiftPegUpright-v1"
envs = task_envs(**{TASK: 150})
HOLD = 5  # success must still hold this many steps later


@pytest.mark.parametrize("seed", [0, 1])
def test_expert_succeeds(envs, seed):
    env = envs(TASK)
    env.reset(seed=seed)
    steps = run_expert(env, make_expert(TASK), 150, HOLD)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 90


def test_act_is_a_per_state_function(envs):
    env = envs(TASK)
    env.reset(seed=5)
    assert_per_state_action(env, TASK, make_expert(TASK), GRIPPER_OPEN)  # open while approaching


def test_expert_takes_over_from_a_perturbed_state(envs):
    env = envs(TASK)
    env.reset(seed=3)
    perturb(env, TASK, -0.08, 0.08, 0.08)
    assert run_expert(env, make_expert(TASK), 138, HOLD) is not None


def test_a_fresh_expert_takes_over_with_the_peg_in_hand(envs):
    """Hand over mid-lift to an expert with no memory: the grasp is read from the state."""
    env = envs(TASK)
    env.reset(seed=4)
    first = make_expert(TASK)
    for _ in range(30):
        env.step(first.act(env))
    assert env.unwrapped.agent.is_grasping(env.unwrapped.peg).all()
    assert run_expert(env, make_expert(TASK), 120, HOLD) is not None


def test_expert_stands_up_a_peg_lying_at_another_yaw(envs):
    """Success also holds when the fingers close along another horizontal axis than base y."""
    env = envs(TASK)
    env.reset(seed=6)
    peg = env.unwrapped.peg
    yawed = se3.euler_xyz_to_matrix(torch.tensor([[0.0, 0.0, 0.5]])) @ se3.quaternion_to_matrix(peg.pose.q)
    peg.set_pose(Pose.create_from_pq(p=peg.pose.p, q=se3.matrix_to_quaternion(yawed)))
    assert run_expert(env, make_expert(TASK), 150, HOLD) is not None


def test_batched_act_matches_each_env_alone(envs):
    """N envs in different phases (approach, lift, stand) get the actions they get alone."""
    env = envs(TASK)
    env.reset(seed=0)
    assert_batched_act_matches_each_env_alone(env, lambda: LiftPegUprightExpert(TASK), ("peg",), (0, 30, 48))


def test_reset_mask_clears_only_masked_envs():
    assert_reset_mask_clears_only_masked_envs(LiftPegUprightExpert(TASK))
