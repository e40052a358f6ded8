"""Scripted Push / Pull / PokeCube experts in real ManiSkill (CPU sim, state obs)."""

from types import SimpleNamespace

import pytest
import torch

from expert_helpers import assert_per_state_action, drive, rollout, task_envs
from lerobot_magic.envs.maniskill import GRIPPER_CLOSED, GRIPPER_OPEN, ObservationAdapter, task_spec
from lerobot_magic.experts.base import make_expert
from lerobot_magic.experts.push import (
    PokeCubeExpert,
    PullCubeExpert,
    PushCubeExpert,
    PushGeometry,
    push_along_line,
)

TASKS = ("PushCube-v1", "PullCube-v1", "PokeCube-v1")
envs = task_envs(**{task: 200 for task in TASKS})


def base_position(env, task, world_pos):
    return ObservationAdapter(env, task, "state").to_base_position(world_pos)[0].tolist()


def test_registry_names_the_classes():
    assert isinstance(make_expert("PushCube-v1"), PushCubeExpert)
    assert isinstance(make_expert("PullCube-v1"), PullCubeExpert)
    assert isinstance(make_expert("PokeCube-v1"), PokeCubeExpert)


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("seed", [0, 1])
def test_expert_succeeds(envs, task, seed):
    env = envs(task)
    env.reset(seed=seed)
    steps, info = rollout(env, make_expert(task), task_spec(task).max_episode_steps)
    assert steps is not None, f"{task}: expert failed on seed {seed}"
    assert steps < {"PokeCube-v1": 90}.get(task, 50)  # measured max over 100 seeds: 56 / 34
    if task == "PokeCube-v1":
        assert bool(info["is_peg_grasped"].all()) and bool(info["is_peg_cube_fit"].all())  # head flush on the cube


@pytest.mark.parametrize("task", TASKS)
def test_act_is_a_per_state_function(envs, task):
    env = envs(task)
    env.reset(seed=5)
    # Push / Pull close the gripper to push with the fingertips; Poke opens it to grasp the peg.
    assert_per_state_action(env, task, make_expert(task), GRIPPER_OPEN if task == "PokeCube-v1" else GRIPPER_CLOSED)


def test_push_takes_over_from_the_wrong_side_of_the_cube(envs):
    """TCP low right in front of the cube, gripper open: the expert must go over the cube, not through it."""
    task = "PushCube-v1"
    env = envs(task)
    env.reset(seed=3)
    cube = base_position(env, task, env.unwrapped.obj.pose.p)
    drive(env, [cube[0] + 0.06, cube[1] + 0.01, 0.12], GRIPPER_OPEN, 10)
    drive(env, [cube[0] + 0.06, cube[1] + 0.01, 0.03], GRIPPER_OPEN, 8)
    steps, _ = rollout(env, make_expert(task), 100)
    assert steps is not None


def test_pull_releases_a_grasped_cube_and_pulls_it(envs):
    task = "PullCube-v1"
    env = envs(task)
    env.reset(seed=3)
    cube = base_position(env, task, env.unwrapped.obj.pose.p)
    drive(env, [cube[0], cube[1], 0.1], GRIPPER_OPEN, 12)
    drive(env, [cube[0], cube[1], 0.02], GRIPPER_OPEN, 10)
    drive(env, [cube[0], cube[1], 0.02], GRIPPER_CLOSED, 6)
    drive(env, [cube[0], cube[1], 0.06], GRIPPER_CLOSED, 6)
    assert bool(env.unwrapped.agent.is_grasping(env.unwrapped.obj).all())
    steps, _ = rollout(env, make_expert(task), 100)
    assert steps is not None


def test_poke_takes_over_after_the_peg_was_dropped_mid_task(envs):
    task = "PokeCube-v1"
    env = envs(task)
    env.reset(seed=4)
    expert = make_expert(task)
    _, info = rollout(env, expert, 25)
    assert bool(info["is_peg_grasped"].all()) and not bool(info["success"].any())
    tcp = base_position(env, task, env.unwrapped.agent.tcp_pose.p)
    drive(env, [tcp[0] + 0.02, tcp[1] - 0.03, tcp[2] + 0.06], GRIPPER_OPEN, 8)  # let go and lift away
    expert.reset()
    steps, _ = rollout(env, expert, 120)
    assert steps is not None


def snapshot(env, task):
    """The simulator state an expert reads, copied."""
    u = env.unwrapped
    objects = {"cube": u.cube, "peg": u.peg} if task == "PokeCube-v1" else {"obj": u.obj}
    snap = {name: actor.pose.raw_pose.clone() for name, actor in objects.items()}
    snap.update(tcp=u.agent.tcp_pose.raw_pose.clone(), root=u.agent.robot.pose.raw_pose.clone(),
                goal_region=u.goal_region.pose.raw_pose.clone(), qpos=u.agent.robot.get_qpos().clone())
    if task == "PokeCube-v1":
        snap["grasping"] = u.agent.is_grasping(u.peg).clone()
    return snap


def stub_env(snaps):
    """An env-shaped view of N stacked snapshots: what GPU sim would hand the expert, N > 1."""
    cat = {k: torch.cat([s[k] for s in snaps]) for k in snaps[0]}

    def actor(raw):
        return SimpleNamespace(pose=SimpleNamespace(raw_pose=raw, p=raw[:, :3]))

    robot = SimpleNamespace(pose=actor(cat["root"]).pose, get_qpos=lambda: cat["qpos"])
    agent = SimpleNamespace(tcp_pose=actor(cat["tcp"]).pose, robot=robot, is_grasping=lambda obj: cat["grasping"])
    u = SimpleNamespace(num_envs=len(snaps), device=torch.device("cpu"), agent=agent,
                        **{k: actor(cat[k]) for k in ("obj", "cube", "peg", "goal_region") if k in cat})
    return SimpleNamespace(unwrapped=u)


@pytest.mark.parametrize("task", TASKS)
def test_act_batched_over_envs_matches_each_env_alone(envs, task):
    """States from different phases of an episode, stacked: row i of the batch answers as env i alone."""
    env = envs(task)
    env.reset(seed=6)
    expert, snaps = make_expert(task), []
    for step in range(31):
        if step % 10 == 0:
            snaps.append(snapshot(env, task))
        env.step(expert.act(env))
    batched = make_expert(task).act(stub_env(snaps))
    assert batched.shape == (len(snaps), 7) and batched.dtype == torch.float32
    for i, snap in enumerate(snaps):
        torch.testing.assert_close(batched[i : i + 1], make_expert(task).act(stub_env([snap])))
    assert len({tuple(row) for row in batched.tolist()}) == len(snaps)  # the phases really differ


def test_poke_reset_mask_clears_only_masked_envs():
    expert = PokeCubeExpert()
    expert.close_steps = torch.tensor([3, 4, 5])
    expert.reset(torch.tensor([True, False, True]))
    assert expert.close_steps.tolist() == [0, 4, 0]
    expert.reset()
    assert expert.close_steps.tolist() == [0, 0, 0]


def test_push_along_line_phases_batched():
    """One batch, one env per phase; each row equals the routine run on that row alone."""
    g = PushGeometry(contact=0.03, clearance=0.045, standoff=0.02, push_height=0.02, travel_height=0.07)
    cube = torch.tensor([[0.6, 0.0, 0.02]] * 4, dtype=torch.float64)
    goal = torch.tensor([[0.8, 0.0, 0.0]] * 3 + [[0.62, 0.0, 0.0]], dtype=torch.float64)
    pusher = torch.tensor(
        [
            [0.57, 0.003, 0.02],  # touching, just off the line: push on, re-centred
            [0.65, 0.0, 0.02],  # in front of the cube, low: rise vertically
            [0.45, 0.1, 0.2],  # well behind, high: straight to the pre-push point
            [0.57, 0.0, 0.02],  # cube already inside the done radius: stay
        ],
        dtype=torch.float64,
    )
    target, heading, done = push_along_line(pusher, cube, goal, g)
    torch.testing.assert_close(heading, torch.zeros(4, dtype=torch.float64))
    assert done.tolist() == [False, False, False, True]
    assert target[0, 0] > pusher[0, 0] and target[0, 1] == 0.0 and target[0, 2] == g.push_height
    torch.testing.assert_close(target[1], torch.tensor([0.65, 0.0, g.travel_height], dtype=torch.float64))
    pre_push = torch.tensor([0.6 - g.contact - g.standoff, 0.0, g.push_height], dtype=torch.float64)
    torch.testing.assert_close(target[2], pre_push)
    torch.testing.assert_close(target[3], pusher[3])
    for i in range(4):
        row = push_along_line(pusher[i : i + 1], cube[i : i + 1], goal[i : i + 1], g)
        torch.testing.assert_close(row[0][0], target[i])
