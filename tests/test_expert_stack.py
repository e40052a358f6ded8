"""Scripted StackCube / StackPyramid experts in real ManiSkill (CPU sim, state obs)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from mani_skill.utils.structs.pose import Pose

from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env
from lerobot_magic.experts.base import make_expert
from lerobot_magic.experts.stack import StackCubeExpert, StackPyramidExpert, _wrap_half_turn

CUBE, PYRAMID = "StackCube-v1", "StackPyramid-v1"


@pytest.fixture(scope="module")
def cube_env():
    env = make_maniskill_env(CUBE, "state", max_episode_steps=150)
    yield env
    env.close()


@pytest.fixture(scope="module")
def pyramid_env():
    env = make_maniskill_env(PYRAMID, "state", max_episode_steps=400)
    yield env
    env.close()


def run_expert(env, expert, steps_left, hold=5):
    """Steps to first success, or None; success must then still hold `hold` steps later (at rest)."""
    for step in range(steps_left):
        _, _, _, _, info = env.step(expert.act(env))
        if bool(info["success"].all()):
            for _ in range(hold):
                _, _, _, _, info = env.step(expert.act(env))
            assert bool(info["success"].all()), "success did not hold once reached"
            return step + 1
    return None


@pytest.mark.parametrize("seed", [0, 1])
def test_stack_cube_succeeds(cube_env, seed):
    cube_env.reset(seed=seed)
    steps = run_expert(cube_env, make_expert(CUBE), 150)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 100


@pytest.mark.parametrize("seed", [2, 6])
def test_stack_pyramid_succeeds(pyramid_env, seed):
    pyramid_env.reset(seed=seed)
    steps = run_expert(pyramid_env, make_expert(PYRAMID), 400)
    assert steps is not None, f"expert failed on seed {seed}"
    assert steps < 200


@pytest.mark.parametrize("task", [CUBE, PYRAMID])
def test_act_is_a_per_state_function(cube_env, pyramid_env, task):
    env = cube_env if task == CUBE else pyramid_env
    env.reset(seed=5)
    expert = make_expert(task)
    first, again = expert.act(env), expert.act(env)
    assert isinstance(first, torch.Tensor) and first.shape == (1, 7) and first.dtype == torch.float32
    assert torch.isfinite(first).all()
    torch.testing.assert_close(first, again)  # same state, no memory engaged -> same answer
    tcp = ObservationAdapter(env, task, "state")(env.unwrapped.get_obs())["observation.tcp_pose"]
    step = np.linalg.norm(first[0, :3].numpy() - tcp[0, :3])
    assert step <= expert.max_translation_per_step + 1e-4
    assert first[0, 6].item() == 1.0  # gripper open while approaching


def test_stack_cube_takes_over_from_a_perturbed_state(cube_env):
    """Drive the TCP somewhere else with the gripper half closed, then hand over."""
    cube_env.reset(seed=3)
    tcp = ObservationAdapter(cube_env, CUBE, "state")(cube_env.unwrapped.get_obs())["observation.tcp_pose"][0]
    off = torch.tensor([[tcp[0] + 0.08, tcp[1] - 0.1, 0.06, math.pi, 0.0, 0.5, -0.2]], dtype=torch.float32)
    for _ in range(12):
        cube_env.step(off)
    assert run_expert(cube_env, make_expert(CUBE), 138) is not None


def test_stack_pyramid_takes_over_with_the_first_cube_already_placed(pyramid_env):
    """Start mid-task: red already beside green (on green's face away from blue), blue still on the table."""
    pyramid_env.reset(seed=4)
    u = pyramid_env.unwrapped
    b, c = u.cubeB.pose, u.cubeC.pose.p[0]
    R_b = b.to_transformation_matrix()[0, :3, :3]
    normals = torch.cat([R_b[:, :2], -R_b[:, :2]], dim=1).T  # green's four horizontal face normals (4, 3)
    slots = b.p[0] + 0.048 * normals
    u.cubeA.set_pose(Pose.create_from_pq(p=slots[(slots - c).norm(dim=-1).argmax()][None], q=b.q))
    expert = StackPyramidExpert(PYRAMID)
    assert run_expert(pyramid_env, expert, 250) is not None


def _snapshot(env, names):
    """The state an expert reads, as plain tensors, so states of different episodes can be batched."""
    u = env.unwrapped
    return dict(tcp=u.agent.tcp_pose.raw_pose.clone(), root=u.agent.robot.pose.raw_pose.clone(),
                qpos=u.agent.robot.get_qpos().clone(),
                **{n: getattr(u, n).pose.raw_pose.clone() for n in names},
                **{f"{n}_grasped": u.agent.is_grasping(getattr(u, n)).clone() for n in names})


def _fake_env(snapshots, names):
    """An env-like object of N = len(snapshots) sub-scenes: what a GPU-sim batch looks like to an expert."""
    cat = {k: torch.cat([s[k] for s in snapshots]) for k in snapshots[0]}
    pose = lambda raw: SimpleNamespace(raw_pose=raw, p=raw[:, :3])  # noqa: E731
    actors = {n: SimpleNamespace(pose=pose(cat[n]), grasped=cat[f"{n}_grasped"]) for n in names}
    agent = SimpleNamespace(tcp_pose=pose(cat["tcp"]), robot=SimpleNamespace(pose=pose(cat["root"]), get_qpos=lambda: cat["qpos"]),
                            is_grasping=lambda actor: actor.grasped)
    fake = SimpleNamespace(num_envs=len(snapshots), device=torch.device("cpu"), agent=agent, **actors)
    fake.unwrapped = fake
    return fake


def test_batched_act_matches_each_env_alone(pyramid_env):
    """N envs in different phases (approach, carrying red, placing blue) get the actions they get alone."""
    names = ("cubeA", "cubeB", "cubeC")
    pyramid_env.reset(seed=0)
    expert, snapshots = make_expert(PYRAMID), []
    for step in range(81):
        if step in (0, 40, 80):
            snapshots.append(_snapshot(pyramid_env, names))
        pyramid_env.step(expert.act(pyramid_env))
    alone = [StackPyramidExpert(PYRAMID).act(_fake_env([s], names)) for s in snapshots]
    batched = StackPyramidExpert(PYRAMID).act(_fake_env(snapshots, names))
    assert batched.shape == (3, 7) and len({tuple(a[0].tolist()) for a in alone}) == 3
    torch.testing.assert_close(batched, torch.cat(alone))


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
    wrapped = _wrap_half_turn(angles)
    assert (wrapped >= -math.pi / 2 - 1e-9).all() and (wrapped < math.pi / 2 + 1e-9).all()
    half_turns = (angles - wrapped) / math.pi
    torch.testing.assert_close(half_turns, half_turns.round())


def test_reset_mask_clears_only_masked_envs():
    expert = StackPyramidExpert(PYRAMID)
    expert.close_steps = torch.tensor([3, 4, 5])
    expert.reset(torch.tensor([True, False, True]))
    assert expert.close_steps.tolist() == [0, 4, 0]
    expert.reset()
    assert expert.close_steps.tolist() == [0, 0, 0]
