"""Scripted grasp-align-insert experts for ManiSkill PegInsertionSide-v1 and PlugCharger-v1
(Franka Panda with wrist camera, pd_ee_pose).

Both tasks are one routine: grasp the object from above, bring it onto the insertion axis at a
pre-insert offset in front of the hole, then push it in along the axis. The phase is re-derived from
the state at every call, so the expert can take over from any state:

  APPROACH  gripper open, TCP above the grasp point (travelling above the receptacle's top for the
            charger), tool x along the object's long axis
  DESCEND   straight down to the grasp pose once above it and aligned
  CLOSE     close the gripper for a fixed number of steps while holding the grasp pose
  ALIGN     while the object is held, bring it to the pre-insert pose: the goal pose backed off
            along the insertion axis (the goal frame's x axis); as its key points line up the tip may
            creep up to the hole's entry face (a cone around the axis)
  INSERT    once lined up within a fraction of the clearance (or with the tip already in the hole),
            push along the axis to the goal pose, still correcting the lateral error, and hold there

Clearances are millimetres (3 mm for the peg, 0.5 mm for the charger) and the object never sits in the
hand exactly as planned, so ALIGN and INSERT are closed loop: every call maps the desired object pose
D to the TCP through the *measured* object-in-hand offset, TCP* = D * inverse(object) * TCP, and
commands a little past TCP* to cancel the arm's droop under the held weight (`_overshoot`).

The only memory is `close_steps` (how long the gripper has been closing), as in the PickCube expert.
"""

from __future__ import annotations

import abc
import math

import torch

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_CLOSED, GRIPPER_OPEN
from lerobot_magic.experts.base import GraspingExpert, limit_step, pose_matrix_to_action


def _top_down_rotation(direction: torch.Tensor) -> torch.Tensor:
    """TCP orientation with tool z pointing down and tool x along `direction`'s horizontal part."""
    d = direction.clone()
    d[:, 2] = 0
    x = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    z = torch.zeros_like(x)
    z[:, 2] = -1
    return torch.stack([x, torch.linalg.cross(z, x, dim=-1), z], dim=-1)


def _translate_x(pose: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """pose * Translation(x, 0, 0), x (N,): a point on the pose's x axis."""
    offset = torch.zeros_like(pose[:, :3, 3])
    offset[:, 0] = x
    return se3.make_pose(pose[:, :3, :3], pose[:, :3, 3] + (pose[:, :3, :3] @ offset[..., None]).squeeze(-1))


def _overshoot(
    current: torch.Tensor, target: torch.Tensor, gain: float, max_extra: float, max_extra_rotation: float
) -> torch.Tensor:
    """Push the command `gain - 1` times the remaining error past `target` (at most the given metres /
    radians): a proportional term on top of the arm's PD.

    The PD drive settles a few millimetres short of a loaded target (the held peg's weight, contact
    forces); commanding `gain` times the remaining error cuts that offset by the same factor. The
    bound keeps large errors (mid-transport) from being amplified into a rotation past half a turn."""

    def bounded(v: torch.Tensor, bound: float) -> torch.Tensor:
        v = (gain - 1) * v
        return v * (bound / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)).clamp(max=1.0)

    delta_t = target[:, :3, 3] - current[:, :3, 3]
    omega = se3.matrix_to_axis_angle(target[:, :3, :3] @ current[:, :3, :3].transpose(-1, -2))
    R = se3.axis_angle_to_matrix(bounded(omega, max_extra_rotation)) @ target[:, :3, :3]
    return se3.make_pose(R, target[:, :3, 3] + bounded(delta_t, max_extra))


def _transform_points(pose: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(N, 4, 4) pose applied to (N, K, 3) points."""
    return points @ pose[:, :3, :3].transpose(-1, -2) + pose[:, None, :3, 3]


class _InsertionExpert(GraspingExpert):
    """The shared routine; a task supplies its geometry through `_scene`."""

    object_name: str  # attribute of the unwrapped env holding the object's actor

    max_translation_per_step = 0.03  # m; pd_ee_pose tracks this within a control step
    max_rotation_per_step = 0.25  # rad
    insert_translation_per_step = 0.015  # m; near the hole: slow, so the object does not swing off the axis
    pregrasp_height = 0.06  # m above the grasp point
    transit_height = 0.0  # m (base z) the TCP keeps while moving over to the grasp point
    align_xy_tolerance = 0.008  # m; above the grasp point closely enough to descend
    align_rotation_tolerance = 0.08  # rad
    grasp_z_tolerance = 0.008  # m; low enough to close
    close_duration = 8  # steps the gripper needs to close on a 3-5 cm object
    open_width = 0.07  # m finger separation counted as "open" (fully open is 0.08)
    empty_width = 0.01  # m; fingers closed further than this hold nothing
    in_hand_margin = 0.015  # m; TCP this close to the object's grasp region counts as holding it
    # Key-point lateral error (m) below which the push starts (near) / at which the object is held at
    # the pre-insert pose (far). In between, the tip's target slides linearly from the pre-insert pose
    # to the entry face: a cone around the axis that narrows towards the hole, so the object creeps up
    # as it lines up instead of lunging forward (which shakes it off the axis again) or jamming on the face.
    near_tolerance = 0.002
    far_tolerance = 0.006
    entered_depth = 0.003  # m the tip must be past the hole's entry face to count as in the hole
    in_hole_tolerance = 0.006  # m lateral error a tip in the hole can have
    standoff = 0.01  # m between the tip and the entry face at the pre-insert pose
    tracking_gain = 3.0  # see `_overshoot`; the TCP covers ~40% of a commanded step, so 3 stays stable
    max_overshoot = 0.01  # m
    max_overshoot_rotation = 0.03  # rad

    @abc.abstractmethod
    def _scene(self, u, frames) -> dict[str, torch.Tensor]:
        """Task geometry, base frame, float64:
        obj (N, 4, 4) object pose; goal (N, 4, 4) object pose when inserted, insertion axis = its x;
        grasp (N, 4, 4) TCP pose that grasps the object as it lies; tip (N,) how far the leading end
        sits ahead of the object origin along x; key_points (N, K, 3) object-frame points whose
        lateral (goal y, z) offsets measure the alignment; hold_center / hold_half (N, 3) object-frame
        box in which the TCP lies when the object is held."""

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u, frames, tcp = self.begin(env)  # tcp: (N, 4, 4) float64, base frame
        n, device = u.num_envs, u.device
        s = self._scene(u, frames)
        obj, goal, grasp = s["obj"], s["goal"], s["grasp"]
        finger_width = self.finger_width(u, device)
        tcp_pos = tcp[:, :3, 3]

        # Held = fingers closed on something with the TCP inside the object's grasp region. Contact
        # (is_grasping) is only required before the close has run its course: during insertion the
        # finger forces tilt and flicker, and a one-step "not grasping" must not open the hand.
        tcp_in_obj = (se3.pose_inverse(obj) @ tcp)[:, :3, 3]
        in_hand = ((tcp_in_obj - s["hold_center"]).abs() <= s["hold_half"] + self.in_hand_margin).all(-1)
        in_hand &= (finger_width < self.open_width) & (finger_width > self.empty_width)
        closed = self.close_steps >= self.close_duration
        grasped = in_hand & (u.agent.is_grasping(getattr(u, self.object_name)).to(device) | closed)

        # Grasp approach, as in the PickCube expert but onto the task's grasp pose.
        grasp_pos = grasp[:, :3, 3]
        pregrasp_pos = grasp_pos.clone()
        pregrasp_pos[:, 2] += self.pregrasp_height
        xy_error = (tcp_pos[:, :2] - grasp_pos[:, :2]).norm(dim=-1)
        rotation_error = se3.rotation_geodesic_distance(tcp[:, :3, :3], grasp[:, :3, :3])
        aligned = (xy_error < self.align_xy_tolerance) & (rotation_error < self.align_rotation_tolerance)
        at_grasp = aligned & ((tcp_pos[:, 2] - grasp_pos[:, 2]).abs() < self.grasp_z_tolerance)

        closing, holding, squeezing = self.advance_grasp(grasped, at_grasp & (finger_width > self.open_width))

        # Travel above the task's obstacles (the receptacle) until over the grasp point.
        far_off = xy_error > 0.02
        pregrasp_pos[:, 2] = torch.where(far_off, pregrasp_pos[:, 2].clamp(min=self.transit_height), pregrasp_pos[:, 2])
        target = se3.make_pose(grasp[:, :3, :3], pregrasp_pos)
        low_and_off = ~aligned & (tcp_pos[:, 2] < pregrasp_pos[:, 2] - 0.02) & far_off
        rise_pos = torch.cat([tcp_pos[:, :2], pregrasp_pos[:, 2:]], dim=-1)
        target[:, :3, 3] = torch.where(low_and_off[:, None], rise_pos, target[:, :3, 3])
        target[:, :3, 3] = torch.where(aligned[:, None], grasp_pos, target[:, :3, 3])
        target = torch.where(squeezing[:, None, None], tcp, target)

        # Held: where along the insertion axis the object should be, then the TCP pose that puts it there.
        in_goal = se3.pose_inverse(goal) @ obj
        key_error = _transform_points(in_goal, s["key_points"]) - s["key_points"]
        key_lateral = key_error[..., 1:].norm(dim=-1).amax(-1)
        tip_x = in_goal[:, 0, 3] + s["tip"] * in_goal[:, 0, 0]  # tip position along the axis, goal frame
        # The goal frame's origin lies on the hole's entry face (x = 0) for both tasks.
        entered = (tip_x > self.entered_depth) & (key_lateral < self.in_hole_tolerance)
        # Outside the hole the tip may come as close to the face as the alignment allows (the cone);
        # it only goes in once lined up within near_tolerance.
        approach = ((self.far_tolerance - key_lateral) / (self.far_tolerance - self.near_tolerance)).clamp(0.0, 1.0)
        push = entered | (key_lateral <= self.near_tolerance)
        tip_target = -self.standoff * (1 - approach)
        axial = torch.where(push, torch.zeros_like(tip_target), tip_target - s["tip"])
        inserting = push | (approach > 0)
        desired = _translate_x(goal, axial)
        tcp_target = desired @ se3.pose_inverse(obj) @ tcp
        tcp_target = _overshoot(tcp, tcp_target, self.tracking_gain, self.max_overshoot, self.max_overshoot_rotation)
        target = torch.where(holding[:, None, None], tcp_target, target)

        reopen = ~closing & ~grasped & (finger_width <= self.open_width)
        target[:, :3, 3] = torch.where(reopen[:, None], tcp_pos, target[:, :3, 3])

        fast = limit_step(tcp, target, self.max_translation_per_step, self.max_rotation_per_step)
        slow = limit_step(tcp, target, self.insert_translation_per_step, self.max_rotation_per_step)
        command = torch.where((holding & inserting)[:, None, None], slow, fast)
        gripper = torch.where(
            closing | grasped,
            torch.full((n,), GRIPPER_CLOSED, dtype=torch.float64, device=device),
            torch.full((n,), GRIPPER_OPEN, dtype=torch.float64, device=device),
        )
        return pose_matrix_to_action(command, gripper)


class PegInsertionSideExpert(_InsertionExpert):
    """Grasp the peg behind its centre, then insert its head sideways into the box's hole."""

    name = "peg_insertion_side"
    object_name = "peg"

    def __init__(self, task: str = "PegInsertionSide-v1"):
        super().__init__(task)

    def _scene(self, u, frames) -> dict[str, torch.Tensor]:
        device = u.device
        obj = se3.pose_from_pos_quat(frames.to_base_pose(u.peg.pose.raw_pose))
        goal = se3.pose_from_pos_quat(frames.to_base_pose(u.goal_pose.raw_pose))
        half = u.peg_half_sizes.to(device).double()
        length = half[:, 0]
        # The peg's cross-section is square: any quarter turn about its axis fits the hole equally.
        twist = se3.pose_inverse(goal)[:, :3, :3] @ obj[:, :3, :3]
        roll = torch.atan2(twist[:, 2, 1] - twist[:, 1, 2], twist[:, 1, 1] + twist[:, 2, 2])
        quarter_turns = torch.round(roll / (math.pi / 2))
        zero = torch.zeros_like(roll)
        goal = goal @ se3.make_pose(
            se3.euler_xyz_to_matrix(torch.stack([quarter_turns * math.pi / 2, zero, zero], -1)), torch.zeros_like(half)
        )
        # Upstream's grasp point: far enough behind the centre that the hand clears the box at the goal.
        behind = torch.clamp(length / 2 + 0.01, min=0.05)
        grasp_pos = _translate_x(obj, -behind)[:, :3, 3]
        # Tool x along the peg, towards its head: the start wrist yaw is within 60 deg of that, whereas
        # the other (equally good) finger order would need a half turn past joint 7's limit.
        grasp = se3.make_pose(_top_down_rotation(obj[:, :3, 0]), grasp_pos)
        ends = torch.zeros(len(length), 2, 3, dtype=torch.float64, device=device)
        ends[:, 0, 0], ends[:, 1, 0] = length, -length
        return dict(
            obj=obj, goal=goal, grasp=grasp, tip=length, key_points=ends,
            hold_center=torch.zeros_like(half), hold_half=half,
        )


class PlugChargerExpert(_InsertionExpert):
    """Grasp the charger's base, then plug its two prongs into the receptacle (0.5 mm clearance)."""

    name = "plug_charger"
    object_name = "charger"
    insert_translation_per_step = 0.006
    near_tolerance = 0.0003
    far_tolerance = 0.003
    entered_depth = 0.002
    in_hole_tolerance = 0.0015
    standoff = 0.034  # upstream's pre-insert pose: charger 5 cm in front of the goal
    transit_height = 0.18  # the receptacle's top is at 0.15 m; the fingertips are level with the TCP
    grasp_tilt = math.radians(15)  # upstream's: the hand leans back, away from the receptacle

    def __init__(self, task: str = "PlugCharger-v1"):
        super().__init__(task)

    def _scene(self, u, frames) -> dict[str, torch.Tensor]:
        device = u.device
        obj = se3.pose_from_pos_quat(frames.to_base_pose(u.charger.pose.raw_pose))
        goal = se3.pose_from_pos_quat(frames.to_base_pose(u.goal_pose.raw_pose))
        n = obj.shape[0]
        base_half = torch.tensor(u._base_size, dtype=torch.float64, device=device).expand(n, 3)
        prong_length = 2 * u._peg_size[0]
        base_center = torch.zeros(n, 3, dtype=torch.float64, device=device)
        base_center[:, 0] = -base_half[:, 0]
        # Tool x along the prongs (as for the peg: joint 7 stays in range). Tilt about the closing axis
        # (tool y): tool z gains a +x part, so the fingers point towards the prongs and the hand above
        # them leans away from the receptacle face.
        tilt = torch.zeros(n, 3, dtype=torch.float64, device=device)
        tilt[:, 1] = self.grasp_tilt
        grasp = se3.make_pose(
            _top_down_rotation(obj[:, :3, 0]) @ se3.axis_angle_to_matrix(tilt),
            _transform_points(obj, base_center[:, None])[:, 0],
        )
        # Prong tips (their lateral offsets catch yaw and roll) and the back of the base (pitch).
        key_points = torch.tensor(
            [[prong_length, u._peg_gap, 0.0], [prong_length, -u._peg_gap, 0.0], [-2 * u._base_size[0], 0.0, 0.0]],
            dtype=torch.float64, device=device,
        ).expand(n, 3, 3)
        return dict(
            obj=obj, goal=goal, grasp=grasp, tip=torch.full((n,), prong_length, dtype=torch.float64, device=device),
            key_points=key_points, hold_center=base_center, hold_half=base_half,
        )
