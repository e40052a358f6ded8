"""Scripted experts: privileged-state controllers that answer "what would you do from here".

An expert reads the simulator's true state (`env.unwrapped`) rather than observations, so it can be
queried from any state a learner reaches (interactive imitation) as well as used to record demos.
Its actions are `pd_ee_pose` targets in the robot base frame, batched over the env's sub-scenes, and
computed with torch ops on the env's device only, so one code path serves `physx_cpu` (one env) and
`physx_cuda` (thousands).
"""

from __future__ import annotations

import abc
import math

import torch

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_CLOSED, GRIPPER_OPEN, ObservationAdapter, make_maniskill_env, task_spec

# TCP orientation of a top-down grasp at yaw 0: tool z points down, fingers close along base y.
TOP_DOWN = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))


def yaw_rotation(yaw: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) rotations about base z by `yaw` (N,)."""
    zero = torch.zeros_like(yaw)
    return se3.euler_xyz_to_matrix(torch.stack([zero, zero, yaw], dim=-1))


def yaw_of(T: torch.Tensor) -> torch.Tensor:
    """Yaw (N,) of the x axis of rotations or poses (N, 3+, 3+) about base z."""
    return torch.atan2(T[:, 1, 0], T[:, 0, 0])


def wrap_quarter_turn(angle: torch.Tensor) -> torch.Tensor:
    """Angle modulo 90 degrees into [-45, 45): a cube looks the same after a quarter turn."""
    quarter = math.pi / 2
    return torch.remainder(angle + quarter / 2, quarter) - quarter / 2


def wrap_half_turn(angle: torch.Tensor) -> torch.Tensor:
    """Angle modulo 180 degrees into [-90, 90): the gripper is symmetric under a half turn."""
    return torch.remainder(angle + math.pi / 2, math.pi) - math.pi / 2


class Expert(abc.ABC):
    """Per-state policy with a little per-env memory (e.g. "I commanded the gripper to close k steps ago")."""

    name: str = "expert"

    def __init__(self, task: str):
        self.task = task
        self.spec = task_spec(task)

    @abc.abstractmethod
    def act(self, env) -> torch.Tensor:
        """(N, 7) pd_ee_pose action for the env's current state, on the env's device (float32)."""

    @abc.abstractmethod
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Forget the memory of the envs in `mask` ((N,) bool; None = all), e.g. after they reset."""

    def seed(self, seeds: list[int], device=None) -> None:
        """Seed per-episode randomness after a reset with `seeds` (scripted experts have none; the
        teacher variants of `variants.py` do)."""

    def recorded(self, executed: torch.Tensor) -> torch.Tensor:
        """The action a demo records for the step whose executed action is `executed`: the same, except
        for a variant that perturbs execution and records the expert's own command (`records="intended"`)."""
        return executed

    def base_frame(self, env) -> ObservationAdapter:
        """The adapter's world -> base mapping, so expert and dataset agree on frames by construction."""
        return ObservationAdapter(env, self.task, "state")


class GraspingExpert(Expert):
    """An expert that grasps with the Panda's parallel gripper, top-down or nearly so.

    Its only memory is, per env, how many steps the gripper has been closing: "closing but not yet in
    contact" cannot be told from "open" by the state alone. It shares the approach every grasping
    expert makes (pre-grasp above the object, rise first when too low to slide over, descend once
    aligned, hold still while squeezing), the "is it really held" test and the bounded command.
    Subclasses set the object-specific figures (`close_duration`, heights, tolerances).
    """

    max_translation_per_step = 0.03  # m; pd_ee_pose tracks this within a control step
    max_rotation_per_step = 0.25  # rad
    align_xy_tolerance = 0.008  # m; above the grasp point closely enough to descend
    grasp_z_tolerance = 0.008  # m; low enough to close
    close_duration: int = 6  # steps the gripper needs to close
    open_width = 0.07  # m finger separation counted as "open" (fully open is 0.08)

    def __init__(self, task: str):
        super().__init__(task)
        self.close_steps: torch.Tensor | None = None  # (N,) int, 0 = not closing

    def begin(self, env) -> tuple:
        """(scene, base frame, TCP pose (N, 4, 4) float64 in the base frame) for one `act` call, with
        the closing memory sized to the env's sub-scenes."""
        u = env.unwrapped
        frames = self.base_frame(env)
        self.ensure_memory(u.num_envs, u.device)
        return u, frames, se3.pose_from_pos_quat(frames.to_base_pose(u.agent.tcp_pose.raw_pose))

    @staticmethod
    def finger_width(u, device) -> torch.Tensor:
        """(N,) separation of the two fingers, in metres."""
        return u.agent.robot.get_qpos()[:, -2:].sum(-1).to(device)

    def holds(self, u, actor, tcp_pos: torch.Tensor, object_pos: torch.Tensor, finger_width: torch.Tensor,
              in_hand_distance: float) -> torch.Tensor:
        """(N,) the object is held. `is_grasping` reads the contact forces of the last physics step,
        which survive env.reset(): right after a reset it can still report the previous episode's
        grasp, so it is trusted only with the fingers closed and the object between them."""
        return (
            u.agent.is_grasping(actor).to(tcp_pos.device)
            & (finger_width < self.open_width)
            & ((tcp_pos - object_pos).norm(dim=-1) < in_hand_distance)
        )

    @staticmethod
    def approach_targets(tcp: torch.Tensor, pregrasp_pos: torch.Tensor, grasp_pos: torch.Tensor,
                         grasp_rotation: torch.Tensor, aligned: torch.Tensor, xy_error: torch.Tensor,
                         squeezing: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """TCP position (N, 3) and rotation (N, 3, 3) targets of the approach: the pre-grasp point; straight
        up first when too low to slide over without pushing the object; down to the grasp point once
        aligned; while squeezing, where it is (re-centring in xy would drag the object)."""
        tcp_pos = tcp[:, :3, 3]
        target_pos = pregrasp_pos.clone()
        target_rot = grasp_rotation.clone()
        low_and_off = ~aligned & (tcp_pos[:, 2] < pregrasp_pos[:, 2] - 0.02) & (xy_error > 0.02)
        rise_pos = torch.cat([tcp_pos[:, :2], pregrasp_pos[:, 2:]], dim=-1)
        target_pos = torch.where(low_and_off[:, None], rise_pos, target_pos)
        target_pos = torch.where(aligned[:, None], grasp_pos, target_pos)
        target_pos = torch.where(squeezing[:, None], tcp_pos, target_pos)
        target_rot = torch.where(squeezing[:, None, None], tcp[:, :3, :3], target_rot)
        return target_pos, target_rot

    def command(self, tcp: torch.Tensor, target_pos: torch.Tensor, target_rot: torch.Tensor,
                closed: torch.Tensor, closed_value: float = GRIPPER_CLOSED) -> torch.Tensor:
        """(N, 7) action: a bounded step towards the target pose, the gripper at `closed_value` where
        `closed` and open elsewhere."""
        step = limit_step(tcp, se3.make_pose(target_rot, target_pos), self.max_translation_per_step,
                          self.max_rotation_per_step)
        n, device = tcp.shape[0], tcp.device
        gripper = torch.where(closed, torch.full((n,), closed_value, dtype=torch.float64, device=device),
                              torch.full((n,), GRIPPER_OPEN, dtype=torch.float64, device=device))
        return pose_matrix_to_action(step, gripper)

    def ensure_memory(self, n: int, device) -> None:
        if self.close_steps is None or self.close_steps.shape[0] != n:
            self.close_steps = torch.zeros(n, dtype=torch.long, device=device)

    def advance_grasp(self, grasped: torch.Tensor, may_close: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """One step of the closing counter; (N,) bool masks in, (closing, holding, squeezing) out.

        closing: the gripper should be closed; holding: closed for `close_duration` steps and the object
        held, so the task can go on; squeezing: closing but not there yet (hold the pose). A grasp that
        holds counts as fully closed, even when the object was grasped before the expert took over;
        a grasp that is still not held after `close_duration` steps failed and re-opens.
        `may_close`: where a new grasp may start (at the grasp pose, fingers open).
        """
        n = grasped.shape[0]
        closing = self.close_steps > 0
        self.close_steps = torch.where(grasped & ~closing, self.close_steps.new_full((n,), self.close_duration), self.close_steps)
        closing = self.close_steps > 0
        failed = closing & (self.close_steps >= self.close_duration) & ~grasped
        self.close_steps = torch.where(failed, torch.zeros_like(self.close_steps), self.close_steps)
        closing = closing & ~failed
        start_closing = ~closing & ~grasped & may_close
        self.close_steps = torch.where(start_closing, torch.ones_like(self.close_steps), self.close_steps)
        closing = closing | start_closing
        holding = closing & grasped & (self.close_steps >= self.close_duration)
        squeezing = closing & ~holding
        self.close_steps = torch.where(squeezing, self.close_steps + 1, self.close_steps)
        return closing, holding, squeezing

    def reset(self, mask: torch.Tensor | None = None) -> None:
        if self.close_steps is None:
            return
        if mask is None:
            self.close_steps.zero_()
        else:
            self.close_steps[torch.as_tensor(mask, device=self.close_steps.device)] = 0


def limit_step(
    current: torch.Tensor, target: torch.Tensor, max_translation: float, max_rotation: float
) -> torch.Tensor:
    """Move from `current` towards `target` (both (N, 4, 4)) by at most the given metres / radians.

    pd_ee_pose jumps straight to its target; on the GPU its IK is a single Jacobian step, so far
    targets are tracked badly (and on the CPU they swing the arm). Small steps keep both smooth.
    """
    delta_t = target[:, :3, 3] - current[:, :3, 3]
    dist = delta_t.norm(dim=-1, keepdim=True)
    delta_t = delta_t * (max_translation / dist.clamp_min(1e-9)).clamp(max=1.0)
    # Rotation about the world (base) axes: R_cmd = exp(clip(log(R_t R_c^T))) R_c.
    omega = se3.matrix_to_axis_angle(target[:, :3, :3] @ current[:, :3, :3].transpose(-1, -2))
    angle = omega.norm(dim=-1, keepdim=True)
    omega = omega * (max_rotation / angle.clamp_min(1e-9)).clamp(max=1.0)
    R = se3.axis_angle_to_matrix(omega) @ current[:, :3, :3]
    return se3.make_pose(R, current[:, :3, 3] + delta_t)


def pose_matrix_to_action(T: torch.Tensor, gripper: torch.Tensor) -> torch.Tensor:
    """(N, 4, 4) base-frame TCP target + (N,) gripper -> (N, 7) float32 on the same device."""
    euler = se3.matrix_to_euler_xyz(T[:, :3, :3])
    return torch.cat([T[:, :3, 3], euler, gripper[:, None].to(T.dtype)], dim=-1).float()


# Task -> "module:class" of its scripted expert, imported on demand (one module per task family).
EXPERTS: dict[str, str] = {
    "PickCube-v1": "lerobot_magic.experts.pickcube:PickCubeExpert",
    "PushCube-v1": "lerobot_magic.experts.push:PushCubeExpert",
    "PullCube-v1": "lerobot_magic.experts.push:PullCubeExpert",
    "PokeCube-v1": "lerobot_magic.experts.push:PokeCubeExpert",
    "StackCube-v1": "lerobot_magic.experts.stack:StackCubeExpert",
    "StackPyramid-v1": "lerobot_magic.experts.stack:StackPyramidExpert",
    "LiftPegUpright-v1": "lerobot_magic.experts.lift_peg:LiftPegUprightExpert",
    "PegInsertionSide-v1": "lerobot_magic.experts.insertion:PegInsertionSideExpert",
    "PlugCharger-v1": "lerobot_magic.experts.insertion:PlugChargerExpert",
}


def make_expert(task: str) -> Expert:
    import importlib

    if task not in EXPERTS:
        raise ValueError(f"No scripted expert for {task!r}; available: {sorted(EXPERTS)}")
    module_name, class_name = EXPERTS[task].split(":")
    return getattr(importlib.import_module(module_name), class_name)(task)


def sim_backend_name(sim_backend: str) -> str:
    """CLI spelling ("cpu" / "gpu") -> ManiSkill's ("physx_cpu" / "physx_cuda")."""
    return {"cpu": "physx_cpu", "gpu": "physx_cuda"}.get(sim_backend, sim_backend)


def evaluate_expert(
    task: str = "PickCube-v1",
    num_episodes: int = 100,
    seed: int = 0,
    sim_backend: str = "cpu",
    num_envs: int = 1,
    max_episode_steps: int | None = None,
) -> float:
    """Fraction of episodes (seeds seed .. seed+num_episodes-1) in which the expert reaches success
    within the task's step budget. Batches of `num_envs` envs are reset together with a seed list."""
    sim_backend = sim_backend_name(sim_backend)
    max_steps = max_episode_steps or task_spec(task).max_episode_steps
    env = make_maniskill_env(task, "state", num_envs=num_envs, sim_backend=sim_backend, max_episode_steps=max_steps)
    expert = make_expert(task)
    successes = 0
    try:
        for start in range(0, num_episodes, num_envs):
            seeds = [seed + start + i for i in range(num_envs)]
            env.reset(seed=seeds if num_envs > 1 else seeds[0])
            expert.reset()
            reached = torch.zeros(num_envs, dtype=torch.bool, device=env.unwrapped.device)
            for _ in range(max_steps):
                _, _, _, _, info = env.step(expert.act(env))
                reached |= info["success"].to(reached.device)
                if bool(reached.all()):
                    break
            successes += int(reached[: num_episodes - start].sum())
    finally:
        env.close()
    return successes / num_episodes
