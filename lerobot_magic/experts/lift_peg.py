"""Scripted expert for ManiSkill LiftPegUpright-v1 (Franka Panda, pd_ee_pose).

The peg (a 24 x 5 x 5 cm box) lies on the table along base x. A firm grasp cannot turn it upright:
success reads the peg's XYZ Euler angles and needs its local y axis (up while it lies) to end up
near base x, so the fingers must close along base y and a hand holding the standing peg would point
along base x, horizontally: beyond the Panda's wrist (joint 6) forwards, beyond its reach backwards.
So, as upstream's motion-planning solution does, the expert grasps the peg lightly near one end,
top-down; lifted, the peg swings about the closing axis to hang below the fingers, and the hand only
tilts by the few degrees that friction leaves. The grasped end is the one nearer the robot, which
keeps the TCP well inside the workspace.

The phase is re-derived from the state at every call, so the expert can take over from any state:

  APPROACH  gripper open, TCP above the grasp point (near the peg's robot-side end), top-down, x along the peg
  DESCEND   straight down to the grasp point once above it and aligned
  CLOSE     close the gripper (lightly) for a fixed number of steps while holding the grasp pose
  LIFT      while grasped and not upright: raise the TCP until the hanging peg clears the table
  TILT      once high enough, tilt the hand (about the peg's centre) by the peg's remaining tilt
  STAND     upright in hand: lower the peg until it stands on the table and hold it there (success is
            "upright with its centre at half its length above the table"; it needs no release)

Peg targets become TCP targets through the current peg-in-hand transform, so a peg that swung or
slipped in the fingers, or a grasp elsewhere along the peg that the expert took over, is handled
alike. The only memory is `close_steps`, as in pickcube.py. A failed grasp re-opens and retries.
"""

from __future__ import annotations

import math

import torch

from lerobot_magic import se3
from lerobot_magic.experts.base import TOP_DOWN, GraspingExpert, wrap_half_turn, yaw_rotation

PEG_HALF_LENGTH = 0.12  # m (LiftPegUprightEnv.peg_half_length)
PEG_HALF_WIDTH = 0.025  # m
PEG_HALF_DIAGONAL = math.hypot(PEG_HALF_LENGTH, PEG_HALF_WIDTH)  # farthest point of the peg from its centre


class LiftPegUprightExpert(GraspingExpert):
    name = "liftpeg_hang_and_stand"

    pregrasp_height = 0.07  # m above the grasp point (the peg's top is 2.5 cm above it)
    grasp_offset = 0.09  # m from the peg's centre along it; the end is 0.12 away
    grasp_height = 0.0  # TCP at the peg's mid-height: the fingertips then sit just above the table
    align_rotation_tolerance = 0.08  # rad
    close_duration = 6  # steps the gripper needs to close on the 5 cm peg
    # Finger target 1.5 cm (the peg is 2.5 cm from each finger): ~10 N per finger holds the peg's
    # weight but lets it swing about the closing axis (fully closed, it sticks about 45 deg short).
    grip = 0.0
    in_hand_distance = PEG_HALF_LENGTH + 0.02  # m; the TCP is somewhere along the peg when it holds it
    tilt_clearance = 0.02  # m between the table and the peg's reach below the TCP before tilting
    lift_clearance = 0.04  # m the same clearance the lift aims for
    upright_tolerance = 0.03  # rad tilt below which the peg is lowered (success allows ~0.08)
    near_upright_tolerance = 0.15  # rad; nearly upright: finish tilting at the current height
    stand_height = PEG_HALF_LENGTH + 0.001  # m peg centre height while standing (bottom just on the table)
    standing_tolerance = 0.08  # rad tilt of a free peg counted as standing

    def __init__(self, task: str = "LiftPegUpright-v1"):
        super().__init__(task)

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u, frames, tcp = self.begin(env)  # tcp: (N, 4, 4) float64, base frame
        device = u.device
        peg = se3.pose_from_pos_quat(frames.to_base_pose(u.peg.pose.raw_pose))
        finger_width = self.finger_width(u, device)
        tcp_pos, peg_pos = tcp[:, :3, 3], peg[:, :3, 3]
        axis = peg[:, :3, 0]  # the peg's long axis
        grasped = self.holds(u, u.peg, tcp_pos, peg_pos, finger_width, self.in_hand_distance)
        up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=device)

        # Upright goal: the grasped end (the one nearer the TCP) up, the peg hanging below it.
        up_sign = torch.where((axis * (tcp_pos - peg_pos)).sum(-1) >= 0, 1.0, -1.0).to(torch.float64)
        goal_axis = up_sign[:, None] * up
        cross = torch.linalg.cross(axis, goal_axis)
        tilt = torch.atan2(cross.norm(dim=-1), (axis * goal_axis).sum(-1))
        # Smallest rotation (about the base axes) that stands the peg up.
        to_upright = se3.axis_angle_to_matrix(cross / cross.norm(dim=-1, keepdim=True).clamp_min(1e-9) * tilt[:, None])
        vertical_tilt = torch.atan2(torch.linalg.cross(axis, up.expand_as(axis)).norm(dim=-1), (axis @ up).abs())

        # Grasp: top-down, x along the peg and pointing forwards (yaw in [-90, 90)), near the end
        # nearer the robot (smaller base x).
        axis_yaw = torch.atan2(axis[:, 1], axis[:, 0])
        grasp_yaw = wrap_half_turn(axis_yaw)
        grasp_rotation = yaw_rotation(grasp_yaw) @ TOP_DOWN.to(device)
        forwards = grasp_rotation[:, :, 0]
        grasp_pos = peg_pos - self.grasp_offset * forwards + self.grasp_height * up
        pregrasp_pos = grasp_pos + self.pregrasp_height * up
        xy_error = (tcp_pos[:, :2] - grasp_pos[:, :2]).norm(dim=-1)
        rotation_error = se3.rotation_geodesic_distance(tcp[:, :3, :3], grasp_rotation)
        aligned = (xy_error < self.align_xy_tolerance) & (rotation_error < self.align_rotation_tolerance)
        at_grasp = aligned & ((tcp_pos[:, 2] - grasp_pos[:, 2]).abs() < self.grasp_z_tolerance)
        # A free peg that already stands (e.g. a learner let go of it upright) is left alone.
        standing = ~grasped & (vertical_tilt < self.standing_tolerance)

        closing, holding, squeezing = self.advance_grasp(grasped, ~standing & at_grasp & (finger_width > self.open_width))

        # Holding: choose where the peg should be, then move the TCP along with the peg-in-hand transform.
        reach = (tcp_pos - peg_pos).norm(dim=-1) + PEG_HALF_DIAGONAL  # how far below the TCP the peg can swing
        near_upright = tilt < self.near_upright_tolerance
        can_tilt = (tcp_pos[:, 2] - reach > self.tilt_clearance) | near_upright
        lift = torch.where(near_upright, 0.0, (reach + self.lift_clearance - tcp_pos[:, 2]).clamp_min(0.0))
        upright = tilt < self.upright_tolerance
        peg_goal_z = torch.where(upright, torch.full_like(lift, self.stand_height), peg_pos[:, 2] + lift)
        peg_goal_pos = torch.cat([peg_pos[:, :2], peg_goal_z[:, None]], dim=-1)
        tilt_by = torch.where(can_tilt[:, None, None], to_upright, torch.eye(3, dtype=torch.float64, device=device))
        peg_goal = se3.make_pose(tilt_by @ peg[:, :3, :3], peg_goal_pos)
        carry_target = peg_goal @ se3.pose_inverse(peg) @ tcp

        # Targets per phase, chosen with masks so every env is handled in the same tensor ops.
        target_pos, target_rot = self.approach_targets(tcp, pregrasp_pos, grasp_pos, grasp_rotation, aligned,
                                                       xy_error, squeezing)
        target_pos = torch.where(holding[:, None], carry_target[:, :3, 3], target_pos)
        target_rot = torch.where(holding[:, None, None], carry_target[:, :3, :3], target_rot)
        # Not grasping and fingers not open (after a miss), or a free peg standing: open in place.
        stay = (~closing & ~grasped & (finger_width <= self.open_width)) | standing
        target_pos = torch.where(stay[:, None], tcp_pos, target_pos)
        target_rot = torch.where(standing[:, None, None], tcp[:, :3, :3], target_rot)

        return self.command(tcp, target_pos, target_rot, closing | grasped, closed_value=self.grip)
