"""What the scripted-expert tests share: real ManiSkill envs per task, rollouts, and the checks every
expert's `act` must pass."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env


class TaskEnvs:
    """One CPU env per task, made on first use and closed with the fixture."""

    def __init__(self, max_episode_steps: dict[str, int] | None = None):
        self.max_episode_steps, self.made = max_episode_steps or {}, {}

    def __call__(self, task: str):
        if task not in self.made:
            self.made[task] = make_maniskill_env(task, "state", max_episode_steps=self.max_episode_steps.get(task))
        return self.made[task]

    def close(self) -> None:
        for env in self.made.values():
            env.close()


def task_envs(**max_episode_steps):
    """A module-scoped fixture of `TaskEnvs`: `envs = task_envs(**{"PickCube-v1": 100})`."""

    @pytest.fixture(scope="module")
    def envs():
        made = TaskEnvs(max_episode_steps)
        yield made
        made.close()

    return envs


def rollout(env, expert, steps_left: int, hold: int = 0):
    """(steps to first success or None, last info); with `hold`, success must still hold that many
    steps later."""
    info = {}
    for step in range(steps_left):
        _, _, _, _, info = env.step(expert.act(env))
        if bool(info["success"].all()):
            for _ in range(hold):
                _, _, _, _, info = env.step(expert.act(env))
            assert bool(info["success"].all()), "success did not hold once reached"
            return step + 1, info
    return None, info


def run_expert(env, expert, steps_left: int, hold: int = 0) -> int | None:
    """Steps to first success, or None."""
    return rollout(env, expert, steps_left, hold)[0]


def tcp_pose(env, task: str) -> np.ndarray:
    """(7,) the TCP pose as the dataset records it (base frame, xyz + quaternion wxyz)."""
    return ObservationAdapter(env, task, "state")(env.unwrapped.get_obs())["observation.tcp_pose"][0]


def drive(env, position, gripper: float, steps: int, euler=(math.pi, 0.0, 0.0)) -> None:
    """Command a fixed base-frame TCP pose, as a learner might."""
    action = torch.tensor([[*position, *euler, gripper]], dtype=torch.float32)
    for _ in range(steps):
        env.step(action)


def perturb(env, task: str, dx: float, dy: float, z: float, steps: int = 12) -> None:
    """Drive the TCP somewhere else with a tilted wrist and the gripper half closed (before a takeover)."""
    tcp = tcp_pose(env, task)
    drive(env, (tcp[0] + dx, tcp[1] + dy, z), -0.2, steps, euler=(math.pi, 0.0, 0.5))


def assert_per_state_action(env, task: str, expert, gripper: float) -> torch.Tensor:
    """`act` is a function of the state: a finite (1, 7) float32 action, the same when asked twice, a
    bounded step from the TCP, with the gripper command `gripper` while approaching."""
    first, again = expert.act(env), expert.act(env)
    assert isinstance(first, torch.Tensor) and first.shape == (1, 7) and first.dtype == torch.float32
    assert torch.isfinite(first).all()
    torch.testing.assert_close(first, again)  # same state, no memory engaged -> same answer
    tcp = tcp_pose(env, task)
    assert np.linalg.norm(first[0, :3].numpy() - tcp[:3]) <= expert.max_translation_per_step + 1e-4
    assert first[0, 6].item() == gripper
    return first


# ---------------------------------------------------------------------------- batched experts
def snapshot(env, actors: tuple[str, ...]) -> dict:
    """The state an expert reads, as plain tensors, so states of different episodes can be batched."""
    u = env.unwrapped
    return dict(tcp=u.agent.tcp_pose.raw_pose.clone(), root=u.agent.robot.pose.raw_pose.clone(),
                qpos=u.agent.robot.get_qpos().clone(),
                **{n: getattr(u, n).pose.raw_pose.clone() for n in actors},
                **{f"{n}_grasped": u.agent.is_grasping(getattr(u, n)).clone() for n in actors})


def fake_env(snapshots: list[dict], actors: tuple[str, ...]):
    """An env-like object of N = len(snapshots) sub-scenes: what a GPU-sim batch looks like to an expert."""
    cat = {k: torch.cat([s[k] for s in snapshots]) for k in snapshots[0]}
    pose = lambda raw: SimpleNamespace(raw_pose=raw, p=raw[:, :3])  # noqa: E731
    objects = {n: SimpleNamespace(pose=pose(cat[n]), grasped=cat[f"{n}_grasped"]) for n in actors}
    agent = SimpleNamespace(tcp_pose=pose(cat["tcp"]), robot=SimpleNamespace(pose=pose(cat["root"]), get_qpos=lambda: cat["qpos"]),
                            is_grasping=lambda actor: actor.grasped)
    fake = SimpleNamespace(num_envs=len(snapshots), device=torch.device("cpu"), agent=agent, **objects)
    fake.unwrapped = fake
    return fake


def assert_batched_act_matches_each_env_alone(env, make, actors: tuple[str, ...], at_steps: tuple[int, ...]) -> None:
    """States from one episode at `at_steps` (different phases), batched, get the actions each gets
    alone; `make()` builds a fresh expert."""
    expert, snapshots = make(), []
    for step in range(max(at_steps) + 1):
        if step in at_steps:
            snapshots.append(snapshot(env, actors))
        env.step(expert.act(env))
    alone = [make().act(fake_env([s], actors)) for s in snapshots]
    batched = make().act(fake_env(snapshots, actors))
    assert batched.shape == (len(at_steps), 7) and len({tuple(a[0].tolist()) for a in alone}) == len(at_steps)
    torch.testing.assert_close(batched, torch.cat(alone))


def assert_reset_mask_clears_only_masked_envs(expert) -> None:
    expert.close_steps = torch.tensor([3, 4, 5])
    expert.reset(torch.tensor([True, False, True]))
    assert expert.close_steps.tolist() == [0, 4, 0]
    expert.reset()
    assert expert.close_steps.tolist() == [0, 0, 0]
