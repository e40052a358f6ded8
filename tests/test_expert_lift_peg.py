"""Scripted LiftPegUpright expert in real ManiSkill (CPU sim, state obs)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env
from lerobot_magic.experts.base import make_expert
from lerobot_magic.experts.lift_peg import LiftPegUprightExpert

TASK = "LiftPegUpright-v1"


@pytest.fixture(scope="module")
def env():
    env = make_maniskill_env(TASK, "state", max_episode_steps=150)
    yield env
    env.close()


def run_expert(env, expert, steps_left, hold=5):
    """Steps to first success, or None; success must then still hold `hold` steps later."""
    for step in range(steps_left):
        _, _, _, _, info = env.step(expert.act(env))
        if bool(info["success"].all()):
            for _ in range(hold):
                _, _, _, _, info = env.step(expert.act(env))
            assert bool(info["success"].all()), "success did not hold once reached"
            return step + 1
    return None


@pytest.mark.parametrize("seed", [0, 1])
def test_expert_succeeds(env, seed):
    env.reset(seed=seed)
    steps = run_expert(env, make_expert(TASK), 150)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 90


def test_act_is_a_per_state_function(env):
    env.reset(seed=5)
    expert = make_expert(TASK)
    first, again = expert.act(env), expert.act(env)
    assert isinstance(first, torch.Tensor) and first.shape == (1, 7) and first.dtype == torch.float32
    assert torch.isfinite(first).all()
    torch.testing.assert_close(first, again)  # same state, no memory engaged -> same answer
    tcp = ObservationAdapter(env, TASK, "state")(env.unwrapped.get_obs())["observation.tcp_pose"]
    step = np.linalg.norm(first[0, :3].numpy() - tcp[0, :3])
    assert step <= LiftPegUprightExpert.max_translation_per_step + 1e-4
    assert first[0, 6].item() == 1.0  # gripper open while approaching


def test_expert_takes_over_from_a_perturbed_state(env):
    """Drive the TCP somewhere else with the gripper half closed, then hand over."""
    env.reset(seed=3)
    tcp = ObservationAdapter(env, TASK, "state")(env.unwrapped.get_obs())["observation.tcp_pose"][0]
    off = torch.tensor([[tcp[0] - 0.08, tcp[1] + 0.08, 0.08, math.pi, 0.0, 0.5, -0.2]], dtype=torch.float32)
    for _ in range(12):
        env.step(off)
    assert run_expert(env, make_expert(TASK), 138) is not None


def test_a_fresh_expert_takes_over_with_the_peg_in_hand(env):
    """Hand over mid-lift to an expert with no memory: the grasp is read from the state."""
    env.reset(seed=4)
    first = make_expert(TASK)
    for _ in range(30):
        env.step(first.act(env))
    assert env.unwrapped.agent.is_grasping(env.unwrapped.peg).all()
    assert run_expert(env, make_expert(TASK), 120) is not None


def test_expert_stands_up_a_peg_lying_at_another_yaw(env):
    """Success also holds when the fingers close along another horizontal axis than base y."""
    env.reset(seed=6)
    peg = env.unwrapped.peg
    yawed = se3.euler_xyz_to_matrix(torch.tensor([[0.0, 0.0, 0.5]])) @ se3.quaternion_to_matrix(peg.pose.q)
    peg.set_pose(Pose.create_from_pq(p=peg.pose.p, q=se3.matrix_to_quaternion(yawed)))
    assert run_expert(env, make_expert(TASK), 150) is not None


def _snapshot(env):
    """The state the expert reads, as plain tensors, so states of different episodes can be batched."""
    u = env.unwrapped
    return dict(tcp=u.agent.tcp_pose.raw_pose.clone(), root=u.agent.robot.pose.raw_pose.clone(),
                qpos=u.agent.robot.get_qpos().clone(), peg=u.peg.pose.raw_pose.clone(),
                grasped=u.agent.is_grasping(u.peg).clone())


def _fake_env(snapshots):
    """An env-like object of N = len(snapshots) sub-scenes: what a GPU-sim batch looks like to the expert."""
    cat = {k: torch.cat([s[k] for s in snapshots]) for k in snapshots[0]}
    pose = lambda raw: SimpleNamespace(raw_pose=raw, p=raw[:, :3])  # noqa: E731
    agent = SimpleNamespace(tcp_pose=pose(cat["tcp"]), robot=SimpleNamespace(pose=pose(cat["root"]), get_qpos=lambda: cat["qpos"]),
                            is_grasping=lambda actor: cat["grasped"])
    fake = SimpleNamespace(num_envs=len(snapshots), device=torch.device("cpu"), agent=agent, peg=SimpleNamespace(pose=pose(cat["peg"])))
    fake.unwrapped = fake
    return fake


def test_batched_act_matches_each_env_alone(env):
    """N envs in different phases (approach, lift, stand) get the actions they get alone."""
    env.reset(seed=0)
    expert, snapshots = make_expert(TASK), []
    for step in range(50):
        if step in (0, 30, 48):
            snapshots.append(_snapshot(env))
        env.step(expert.act(env))
    alone = [LiftPegUprightExpert(TASK).act(_fake_env([s])) for s in snapshots]
    batched = LiftPegUprightExpert(TASK).act(_fake_env(snapshots))
    assert batched.shape == (3, 7) and len({tuple(a[0].tolist()) for a in alone}) == 3
    torch.testing.assert_close(batched, torch.cat(alone))


def test_reset_mask_clears_only_masked_envs():
    expert = LiftPegUprightExpert(TASK)
    expert.close_steps = torch.tensor([3, 4, 5])
    expert.reset(torch.tensor([True, False, True]))
    assert expert.close_steps.tolist() == [0, 4, 0]
    expert.reset()
    assert expert.close_steps.tolist() == [0, 0, 0]
