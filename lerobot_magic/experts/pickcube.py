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

import torch

from lerobot_magic import se3
from lerobot_magic.experts.base import TOP_DOWN, GraspingExpert, wrap_quarter_turn, yaw_of, yaw_rotation


class PickCubeExpert(GraspingExpert):
    name = "pickcube_topdown"

    pregrasp_height = 0.06  # m above the cube centre
    grasp_depth = 0.0  # TCP at the cube centre: the fingertips then sit just above the table
    align_yaw_tolerance = 0.08  # rad
    close_duration = 6  # steps the gripper needs to close on a 4 cm cube
    in_hand_distance = 0.04  # m TCP-to-cube-centre distance of a cube held between the fingers

    def __init__(self, task: str = "PickCube-v1"):
        super().__init__(task)

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u, frames, tcp = self.begin(env)  # tcp: (N, 4, 4) float64, base frame
        device = u.device
        cube = se3.pose_from_pos_quat(frames.to_base_pose(u.cube.pose.raw_pose))
        goal = frames.to_base_position(u.goal_site.pose.p)
        finger_width = self.finger_width(u, device)
        tcp_pos, cube_pos = tcp[:, :3, 3], cube[:, :3, 3]
        grasped = self.holds(u, u.cube, tcp_pos, cube_pos, finger_width, self.in_hand_distance)
        tcp_yaw = yaw_of(tcp)
        # Of the four equivalent grasp yaws (cube yaw + k * 90 deg) take the one nearest the current yaw.
        yaw_error = wrap_quarter_turn(yaw_of(cube) - tcp_yaw)
        top_down = TOP_DOWN.to(device)
        grasp_rotation = yaw_rotation(tcp_yaw + yaw_error) @ top_down
        level_rotation = yaw_rotation(tcp_yaw) @ top_down  # keep yaw, remove any tilt

        up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=device)
        pregrasp_pos = cube_pos + self.pregrasp_height * up
        grasp_pos = cube_pos + self.grasp_depth * up
        xy_error = (tcp_pos[:, :2] - cube_pos[:, :2]).norm(dim=-1)
        aligned = (xy_error < self.align_xy_tolerance) & (yaw_error.abs() < self.align_yaw_tolerance)
        at_grasp = aligned & ((tcp_pos[:, 2] - grasp_pos[:, 2]).abs() < self.grasp_z_tolerance)

        closing, transport, squeezing = self.advance_grasp(grasped, at_grasp & (finger_width > self.open_width))

        # Targets per phase, chosen with masks so every env is handled in the same tensor ops.
        target_pos, target_rot = self.approach_targets(tcp, pregrasp_pos, grasp_pos, grasp_rotation, aligned,
                                                       xy_error, squeezing)
        # Transport: the cube-in-hand offset is constant, so shift the TCP by the cube's goal error.
        target_pos = torch.where(transport[:, None], tcp_pos + (goal - cube_pos), target_pos)
        target_rot = torch.where(transport[:, None, None], level_rotation, target_rot)
        # Not grasping and fingers not open (e.g. after a miss): open in place before anything else.
        reopen = ~closing & ~grasped & (finger_width <= self.open_width)
        target_pos = torch.where(reopen[:, None], tcp_pos, target_pos)
        return self.command(tcp, target_pos, target_rot, closing | grasped)
