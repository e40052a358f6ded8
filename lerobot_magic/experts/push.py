"""Scripted pushing experts for ManiSkill PushCube-v1, PullCube-v1 and PokeCube-v1 (Franka Panda, pd_ee_pose).

All three move a cube along the straight line from the cube to its goal with a "pusher" rigidly attached
to the hand: the closed fingertips (Push / Pull: a pull is a push from the far side) or the head of a
grasped peg (Poke). The shared routine, `push_along_line`, re-derives its phase from the state at every call:

  APPROACH  go to a pre-push point a little behind the cube on the cube -> goal line; if the pusher is
            not already behind the cube, via a travel height above it (rising vertically first when low)
  PUSH      once behind the cube, on the line and low: advance along the line (re-centred on it every step)
  HOLD      once the cube is well inside the goal: stay where we are (PokeCube needs the robot static);
            the push slows down before, so the cube stops against the pusher instead of sliding on

PokeCube first grasps the peg near its tail (top-down, like PickCube), which keeps the TCP within reach
when the head pushes the cube to the far goal:

  APPROACH  gripper open, TCP above the grasp point on the peg, yaw along the peg
  DESCEND   straight down to the peg's mid-height once above it and aligned
  CLOSE     close for a fixed number of steps while holding the pose (`close_steps`, the only memory)
  POKE      while the peg is held, the routine above with the head as the pusher and the peg's axis
            along the push line; the TCP target is the peg target composed with the peg-in-hand offset.
            The flat head squares the cube up against itself, so at rest the head is flush with the cube.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import GRIPPER_CLOSED, GRIPPER_OPEN
from lerobot_magic.experts.base import (TOP_DOWN, Expert, GraspingExpert, limit_step, pose_matrix_to_action,
                                        wrap_half_turn, yaw_of, yaw_rotation)

_CUBE_HALF = 0.02  # m, all three tasks
_CUBE_CIRCUMRADIUS = _CUBE_HALF * math.sqrt(2)  # a cube's footprint at any yaw fits in this circle


@dataclass(frozen=True)
class PushGeometry:
    """Distances of the push routine, in metres; heights are those of the pusher point."""

    contact: float  # pusher-to-cube-centre distance along the line when the pusher touches a face
    clearance: float  # this far behind the cube centre the pusher is clear of it at any cube yaw
    standoff: float  # pre-push point: this much further back than contact
    push_height: float
    travel_height: float  # pusher high enough to pass over the cube
    advance: float = 0.03  # push target leads the contact point by this much (sets the push speed)
    lateral_tolerance: float = 0.01  # off the line by more than this: re-approach
    pre_push_tolerance: float = 0.01  # at the pre-push point (xy) closely enough to descend
    height_tolerance: float = 0.01
    contact_slack: float = 0.01  # a corner of a turned cube touches the pusher this much early
    done_radius: float = 0.05  # cube-to-goal distance at which we stop pushing
    settle: float = 0.01  # push lead left when the cube reaches the done radius
    lookahead: float = 0.0  # see push_along_line


def _top_down(yaw: torch.Tensor, lean_dir: torch.Tensor, lean: torch.Tensor) -> torch.Tensor:
    """Top-down TCP rotation at `yaw`, fingertips tipped by `lean` rad towards the horizontal `lean_dir`.

    Leaning the fingertips away from the base moves the wrist back: at table height a vertical tool
    reaches ~0.78 m from the base, one leaning 0.35 rad outwards ~0.85 m (measured, |y| <= 0.1 m).
    """
    axis = torch.stack([-lean_dir[:, 1], lean_dir[:, 0], torch.zeros_like(yaw)], dim=-1)  # z x lean_dir
    return se3.axis_angle_to_matrix(-lean[:, None] * axis) @ yaw_rotation(yaw) @ TOP_DOWN.to(yaw.device)


def push_along_line(
    pusher: torch.Tensor,
    cube: torch.Tensor,
    goal: torch.Tensor,
    geometry: PushGeometry,
    pusher_heading: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Where the pusher should go next to push the cube along the straight line to the goal.

    pusher, cube, goal: (N, 3) base-frame positions. Returns the target pusher position (N, 3), the
    push heading (N,) (yaw of the push line) and `done` (N,) bool, where the target is the pusher itself.
    The push line runs through the cube towards the goal. Given the (N, 2) unit heading of a pusher
    that must turn with the line (a long tool), the line is aimed at the goal from `geometry.lookahead`
    behind the cube along that heading instead: near the goal the cube -> goal direction swings with
    every millimetre of sideways drift, this one hardly does, and it still converges on it.
    """
    g = geometry
    to_goal = goal[:, :2] - cube[:, :2]
    remaining = to_goal.norm(dim=-1)
    aim = to_goal if pusher_heading is None else to_goal + g.lookahead * pusher_heading
    direction = aim / aim.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    normal = torch.stack([-direction[:, 1], direction[:, 0]], dim=-1)
    rel = pusher[:, :2] - cube[:, :2]
    along, lateral = (rel * direction).sum(-1), (rel * normal).sum(-1)
    heading = torch.atan2(direction[:, 1], direction[:, 0])

    def on_line(offset: torch.Tensor, height: float) -> torch.Tensor:
        xy = cube[:, :2] + offset[:, None] * direction
        return torch.cat([xy, xy.new_full((len(xy), 1), height)], dim=-1)

    pre_push = on_line(torch.full_like(along, -(g.contact + g.standoff)), g.push_height)
    low = pusher[:, 2] < g.push_height + g.height_tolerance
    # Behind the cube (its back face not passed), on the line and low: push. The target leads the
    # contact point by `advance`, shrinking to `settle` as the cube nears the done radius: pusher and
    # cube arrive slowly, so the cube does not slide on (away from the pusher) once the pusher stops.
    pushing = (along < -g.contact + g.contact_slack) & (lateral.abs() < g.lateral_tolerance) & low
    lead = (remaining - g.done_radius + g.settle).clamp(0.0, g.advance)
    push = on_line(lead - g.contact, g.push_height)
    # Clear behind the cube, or right above the pre-push point: a straight move there cannot hit it.
    at_pre_push = (pusher[:, :2] - pre_push[:, :2]).norm(dim=-1) < g.pre_push_tolerance
    direct = (along < -g.clearance) | at_pre_push
    # Otherwise over the cube at travel height, rising vertically first when low.
    travel = pre_push.clone()
    travel[:, 2] = g.travel_height
    rise = torch.cat([pusher[:, :2], travel[:, 2:]], dim=-1)
    below_travel = pusher[:, 2] < g.travel_height - g.height_tolerance

    target = torch.where(below_travel[:, None], rise, travel)
    target = torch.where(direct[:, None], pre_push, target)
    target = torch.where(pushing[:, None], push, target)
    # Near the goal the cube -> goal heading turns ill-conditioned; stop there and stay put.
    done = remaining < g.done_radius
    target = torch.where(done[:, None], pusher, target)
    return target, heading, done


class _FingerPushExpert(Expert):
    """Push (or pull) the cube with the closed fingertips; the goal's side of the cube sets which."""

    max_translation_per_step = 0.03  # m
    max_rotation_per_step = 0.25  # rad
    # TCP point of the closed fingers, fingers closing across the push line; measured: the cube starts
    # moving at 2.9-3.1 cm from the TCP, and the fingertips reach 1 cm below the TCP.
    geometry = PushGeometry(
        contact=_CUBE_HALF + 0.01,
        clearance=_CUBE_CIRCUMRADIUS + 0.015,
        standoff=0.02,
        push_height=0.02,  # cube mid-height
        travel_height=0.07,  # fingertips 2 cm above the cube
        done_radius=0.05,  # half the goal radius
    )
    # The far goals lie beyond a vertical tool's reach: lean outwards with the distance from the base
    # (upright near the base, where a lean would push joint 6 to its limit).
    lean_start, lean_full, max_lean = 0.55, 0.8, 0.4  # m, m, rad
    straddle_radius = 0.02  # TCP this close to the cube centre (xy) and low: the cube is between the fingers

    def reset(self, mask: torch.Tensor | None = None) -> None:
        """No memory: every decision is re-derived from the state."""

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u = env.unwrapped
        frames = self.base_frame(env)
        n, device = u.num_envs, u.device
        tcp = se3.pose_from_pos_quat(frames.to_base_pose(u.agent.tcp_pose.raw_pose))  # (N, 4, 4) float64
        cube = frames.to_base_position(u.obj.pose.p)
        goal = frames.to_base_position(u.goal_region.pose.p)
        tcp_pos = tcp[:, :3, 3]

        target_pos, heading, done = push_along_line(tcp_pos, cube, goal, self.geometry)
        tcp_yaw = yaw_of(tcp[:, :3, :3])
        yaw = tcp_yaw + wrap_half_turn(heading - tcp_yaw)  # the nearer of the two equivalent yaws
        reach = target_pos[:, :2].norm(dim=-1)
        lean = self.max_lean * ((reach - self.lean_start) / (self.lean_full - self.lean_start)).clamp(0.0, 1.0)
        target_rot = _top_down(yaw, target_pos[:, :2] / reach[:, None].clamp_min(1e-6), lean)
        target_rot = torch.where(done[:, None, None], tcp[:, :3, :3], target_rot)
        command = limit_step(
            tcp, se3.make_pose(target_rot, target_pos), self.max_translation_per_step, self.max_rotation_per_step
        )
        # A cube held between the fingers (e.g. a learner grasped it) is released: the routine then
        # rises vertically, out of the fingers, and the gripper closes again above the cube.
        straddling = ((tcp_pos[:, :2] - cube[:, :2]).norm(dim=-1) < self.straddle_radius) & (
            tcp_pos[:, 2] < cube[:, 2] + self.geometry.travel_height - self.geometry.push_height
        )
        gripper = torch.where(
            straddling,
            torch.full((n,), GRIPPER_OPEN, dtype=torch.float64, device=device),
            torch.full((n,), GRIPPER_CLOSED, dtype=torch.float64, device=device),
        )
        return pose_matrix_to_action(command, gripper)


class PushCubeExpert(_FingerPushExpert):
    name = "pushcube_fingers"

    def __init__(self, task: str = "PushCube-v1"):
        super().__init__(task)


class PullCubeExpert(_FingerPushExpert):
    name = "pullcube_fingers"

    def __init__(self, task: str = "PullCube-v1"):
        super().__init__(task)


class PokeCubeExpert(GraspingExpert):
    name = "pokecube_peg"

    max_translation_per_step = 0.03  # m
    max_rotation_per_step = 0.25  # rad
    peg_half_length = 0.12  # m (PokeCubeEnv.peg_half_length)
    peg_half_width = 0.025
    # Grasp 9 cm behind the peg centre (the fingertips are ~2 cm wide), fingertips leaning towards the
    # head: the head must reach goals up to 1.03 m from the base, which puts the TCP at ~0.78 m.
    grasp_offset = 0.09
    grasp_lean = 0.35  # rad, about the closing axis, so the pads stay flat on the peg's sides
    pregrasp_height = 0.06  # m above the peg centre
    align_xy_tolerance = 0.008
    align_yaw_tolerance = 0.08
    grasp_z_tolerance = 0.008
    close_duration = 6  # steps the gripper needs to close on the 5 cm peg
    open_width = 0.07  # m finger separation counted as "open" (fully open is 0.08)
    # The head face centre is the pusher: flush contact is one cube half-size from the cube centre.
    geometry = PushGeometry(
        contact=_CUBE_HALF,
        clearance=_CUBE_CIRCUMRADIUS + 0.01,
        standoff=0.03,
        push_height=0.03,  # peg 5 mm above the table, so it does not drag on it
        travel_height=0.08,  # peg bottom 1.5 cm above the cube
        done_radius=0.03,  # goal radius 0.05
        lateral_tolerance=0.015,  # the 5 cm head still pushes a 4 cm cube face flat
        lookahead=0.3,  # 0.1 / 0.2 / 0.3 m: head flush with the cube at rest in 63 / 86 / 98 of 100 seeds
    )

    def __init__(self, task: str = "PokeCube-v1"):
        super().__init__(task)

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u, frames, tcp = self.begin(env)  # tcp: (N, 4, 4) float64, base frame
        n, device = u.num_envs, u.device
        peg = se3.pose_from_pos_quat(frames.to_base_pose(u.peg.pose.raw_pose))
        cube = frames.to_base_position(u.cube.pose.p)
        goal = frames.to_base_position(u.goal_region.pose.p)
        finger_width = self.finger_width(u, device)
        tcp_pos, peg_pos = tcp[:, :3, 3], peg[:, :3, 3]
        peg_axis = peg[:, :3, 0]  # from the tail to the head

        # is_grasping's contact forces survive env.reset() (see GraspingExpert.holds): also require closed
        # fingers and the TCP inside the peg's box.
        tcp_in_peg = (se3.pose_inverse(peg) @ tcp)[:, :3, 3].abs()
        in_hand = (
            (tcp_in_peg[:, 0] < self.peg_half_length)
            & (tcp_in_peg[:, 1:] < self.peg_half_width + 0.01).all(-1)
        )
        grasped = u.agent.is_grasping(u.peg).to(device) & (finger_width < self.open_width) & in_hand

        # Grasp: top-down, fingers across the peg, TCP x along its axis (either way round).
        tcp_yaw = yaw_of(tcp[:, :3, :3])
        peg_yaw = torch.atan2(peg_axis[:, 1], peg_axis[:, 0])
        yaw_error = wrap_half_turn(peg_yaw - tcp_yaw)
        up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=device)
        head_dir = torch.nn.functional.normalize(peg_axis * (1 - up), dim=-1)  # horizontal
        grasp_rotation = _top_down(tcp_yaw + yaw_error, head_dir[:, :2], torch.full_like(tcp_yaw, self.grasp_lean))
        grasp_pos = peg_pos - self.grasp_offset * head_dir
        pregrasp_pos = grasp_pos + self.pregrasp_height * up
        xy_error = (tcp_pos[:, :2] - grasp_pos[:, :2]).norm(dim=-1)
        aligned = (xy_error < self.align_xy_tolerance) & (yaw_error.abs() < self.align_yaw_tolerance)
        at_grasp = aligned & ((tcp_pos[:, 2] - grasp_pos[:, 2]).abs() < self.grasp_z_tolerance)

        closing, poking, squeezing = self.advance_grasp(grasped, at_grasp & (finger_width > self.open_width))

        # Reach the grasp.
        target = se3.make_pose(grasp_rotation, pregrasp_pos)
        low_and_off = ~aligned & (tcp_pos[:, 2] < pregrasp_pos[:, 2] - 0.02) & (xy_error > 0.02)
        rise_pos = torch.cat([tcp_pos[:, :2], pregrasp_pos[:, 2:]], dim=-1)  # too low to slide over: rise first
        target[:, :3, 3] = torch.where(low_and_off[:, None], rise_pos, target[:, :3, 3])
        target[:, :3, 3] = torch.where(aligned[:, None], grasp_pos, target[:, :3, 3])
        # Squeezing, or re-opening after a miss: hold the pose.
        reopen = ~closing & ~grasped & (finger_width <= self.open_width)
        target = torch.where((squeezing | reopen)[:, None, None], tcp, target)

        # Poke: place the peg so that its head is at the routine's target and its axis along the push
        # heading; the hand follows through the current peg-in-hand offset.
        head = peg_pos + self.peg_half_length * peg_axis
        head_target, heading, done = push_along_line(head, cube, goal, self.geometry, head_dir[:, :2])
        # Turn the peg about the vertical only: levelling a peg that tilted in the fingers would
        # rotate the hand about the grip, which only makes the peg pivot further.
        turn = torch.remainder(heading - peg_yaw + math.pi, 2 * math.pi) - math.pi  # the head leads: no half turns
        peg_rotation = yaw_rotation(turn) @ peg[:, :3, :3]
        peg_target = se3.make_pose(peg_rotation, head_target - self.peg_half_length * peg_rotation[:, :, 0])
        poke_target = peg_target @ se3.pose_inverse(peg) @ tcp
        poke_target = torch.where(done[:, None, None], tcp, poke_target)
        target = torch.where(poking[:, None, None], poke_target, target)

        command = limit_step(tcp, target, self.max_translation_per_step, self.max_rotation_per_step)
        gripper = torch.where(
            closing | grasped,
            torch.full((n,), GRIPPER_CLOSED, dtype=torch.float64, device=device),
            torch.full((n,), GRIPPER_OPEN, dtype=torch.float64, device=device),
        )
        return pose_matrix_to_action(command, gripper)
