"""Scripted top-down grasp expert for ManiSkill PickCube-v1 (Franka Panda, pd_ee_pose).

The phase is re-derived from the state at every call, so the expert can take over from any state:

  APPROACH  gripper open, TCP at a pre-grasp point above the cube, yaw matched to the cube
  DESCEND   straight down to the cube centre once above it and aligned
  CLOSE     close the gripper for a fixed number of steps while holding the grasp pose
  TRANSPORT while the cube is grasped, move it so that the cube (not the TCP) lands on the goal,
            and hold still there (success needs the robot static)

The only memory is `close_steps` (how long the gripper has been closing), because "closing but not
yet in contact" cannot be told from "open" by the state alone. A failed grasp re-opens and retries.
"""

from __future__ import annotations

import math

import torch

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_CLOSED, GRIPPER_OPEN
from lerobot_magic.experts.base import GraspingExpert, limit_step, pose_matrix_to_action

# TCP orientation of a top-down grasp at yaw 0: tool z points down, fingers close along base y.
_TOP_DOWN = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))


def _yaw_rotation(yaw: torch.Tensor) -> torch.Tensor:
    zero = torch.zeros_like(yaw)
    return se3.euler_xyz_to_matrix(torch.stack([zero, zero, yaw], dim=-1))


def _wrap_quarter_turn(angle: torch.Tensor) -> torch.Tensor:
    """Angle modulo 90 degrees into [-45, 45): a cube looks the same after a quarter turn."""
    quarter = math.pi / 2
    return torch.remainder(angle + quarter / 2, quarter) - quarter / 2


class PickCubeExpert(GraspingExpert):
    name = "pickcube_topdown"

    max_translation_per_step = 0.03  # m; pd_ee_pose tracks this within a control step
    max_rotation_per_step = 0.25  # rad
    pregrasp_height = 0.06  # m above the cube centre
    grasp_depth = 0.0  # TCP at the cube centre: the fingertips then sit just above the table
    align_xy_tolerance = 0.008  # m; above the cube closely enough to descend
    align_yaw_tolerance = 0.08  # rad
    grasp_z_tolerance = 0.008  # m; low enough to close
    close_duration = 6  # steps the gripper needs to close on a 4 cm cube
    open_width = 0.07  # m finger separation counted as "open" (fully open is 0.08)
    in_hand_distance = 0.04  # m TCP-to-cube-centre distance of a cube held between the fingers

    def __init__(self, task: str = "PickCube-v1"):
        super().__init__(task)

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u = env.unwrapped
        frames = self.base_frame(env)
        n, device = u.num_envs, u.device
        self.ensure_memory(n, device)

        tcp = se3.pose_from_pos_quat(frames.to_base_pose(u.agent.tcp_pose.raw_pose))  # (N, 4, 4) float64
        cube = se3.pose_from_pos_quat(frames.to_base_pose(u.cube.pose.raw_pose))
        goal = frames.to_base_position(u.goal_site.pose.p)
        finger_width = u.agent.robot.get_qpos()[:, -2:].sum(-1).to(device)
        tcp_pos, cube_pos = tcp[:, :3, 3], cube[:, :3, 3]
        # is_grasping reads the contact forces of the last physics step, which survive env.reset():
        # right after a reset it can still report the previous episode's grasp. Only trust it when
        # the fingers are actually closed and the cube is between them.
        grasped = (
            u.agent.is_grasping(u.cube).to(device)
            & (finger_width < self.open_width)
            & ((tcp_pos - cube_pos).norm(dim=-1) < self.in_hand_distance)
        )
        tcp_yaw = torch.atan2(tcp[:, 1, 0], tcp[:, 0, 0])
        cube_yaw = torch.atan2(cube[:, 1, 0], cube[:, 0, 0])
        # Of the four equivalent grasp yaws (cube yaw + k * 90 deg) take the one nearest the current yaw.
        yaw_error = _wrap_quarter_turn(cube_yaw - tcp_yaw)
        top_down = _TOP_DOWN.to(device)
        grasp_rotation = _yaw_rotation(tcp_yaw + yaw_error) @ top_down
        level_rotation = _yaw_rotation(tcp_yaw) @ top_down  # keep yaw, remove any tilt

        up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=device)
        pregrasp_pos = cube_pos + self.pregrasp_height * up
        grasp_pos = cube_pos + self.grasp_depth * up
        xy_error = (tcp_pos[:, :2] - cube_pos[:, :2]).norm(dim=-1)
        aligned = (xy_error < self.align_xy_tolerance) & (yaw_error.abs() < self.align_yaw_tolerance)
        at_grasp = aligned & ((tcp_pos[:, 2] - grasp_pos[:, 2]).abs() < self.grasp_z_tolerance)

        closing, transport, squeezing = self.advance_grasp(grasped, at_grasp & (finger_width > self.open_width))

        # Targets per phase, chosen with masks so every env is handled in the same tensor ops.
        target_pos = pregrasp_pos.clone()
        target_rot = grasp_rotation.clone()
        # Too low to slide over to the cube without pushing it: rise vertically first.
        low_and_off = ~aligned & (tcp_pos[:, 2] < pregrasp_pos[:, 2] - 0.02) & (xy_error > 0.02)
        rise_pos = torch.cat([tcp_pos[:, :2], pregrasp_pos[:, 2:]], dim=-1)
        target_pos = torch.where(low_and_off[:, None], rise_pos, target_pos)
        target_pos = torch.where(aligned[:, None], grasp_pos, target_pos)
        # Squeezing: hold where we are (re-centred on the cube in xy would drag it).
        target_pos = torch.where(squeezing[:, None], tcp_pos, target_pos)
        target_rot = torch.where(squeezing[:, None, None], tcp[:, :3, :3], target_rot)
        # Transport: the cube-in-hand offset is constant, so shift the TCP by the cube's goal error.
        target_pos = torch.where(transport[:, None], tcp_pos + (goal - cube_pos), target_pos)
        target_rot = torch.where(transport[:, None, None], level_rotation, target_rot)
        # Not grasping and fingers not open (e.g. after a miss): open in place before anything else.
        reopen = ~closing & ~grasped & (finger_width <= self.open_width)
        target_pos = torch.where(reopen[:, None], tcp_pos, target_pos)

        command = limit_step(
            tcp, se3.make_pose(target_rot, target_pos), self.max_translation_per_step, self.max_rotation_per_step
        )
        gripper = torch.where(
            closing | grasped,
            torch.full((n,), GRIPPER_CLOSED, dtype=torch.float64, device=device),
            torch.full((n,), GRIPPER_OPEN, dtype=torch.float64, device=device),
        )
        return pose_matrix_to_action(command, gripper)
