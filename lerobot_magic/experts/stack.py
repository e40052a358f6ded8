"""Scripted stacking experts for ManiSkill StackCube-v1 and StackPyramid-v1 (Franka Panda, pd_ee_pose).

Both are built from one pick-and-place routine that moves a cube so that its centre lands on a target
point. Its phase is re-derived from the state at every call, so it can take over from any state:

  APPROACH   gripper open, TCP at a pre-grasp point above the cube, yaw matched to the cube
  DESCEND    straight down to the grasp point once above it and aligned
  CLOSE      close the gripper for a fixed number of steps while holding the grasp pose
  CARRY      while the cube is grasped: lift it to a carrying height (straight up first when it is low,
             so it does not sweep into other cubes), move it over the target, turn the gripper to the
             placing yaw, then lower it to just above the target
  RELEASE    open the gripper in place once the cube hangs just above the target
  RETREAT    once the task's placement holds and the cube is free, rise with the gripper open and stay

StackCube places the red cube on the green one. StackPyramid is two placements: the red cube beside
the green one (faces aligned, a small gap), then the blue cube on the middle of both.

The only memory is `close_steps` (how long the gripper has been closing), because "closing but not
yet in contact" cannot be told from "open" by the state alone. A failed grasp re-opens and retries.
"""

from __future__ import annotations

import math

import torch

from lerobot_magic import se3
from lerobot_magic.experts.base import TOP_DOWN, GraspingExpert, wrap_half_turn, wrap_quarter_turn, yaw_of, yaw_rotation

CUBE_SIZE = 0.04  # m, edge of every cube in both tasks


class _PickAndPlaceExpert(GraspingExpert):
    """The pick-and-place routine shared by the stacking experts; subclasses say which cube goes where."""

    pregrasp_height = 0.06  # m above the cube centre
    # TCP a little above the cube centre, so the fingertips stay clear of the cube it is placed on.
    grasp_height = 0.01
    align_yaw_tolerance = 0.08  # rad
    close_duration = 6  # steps the gripper needs to close on a 4 cm cube
    in_hand_distance = 0.04  # m TCP-to-cube-centre distance of a cube held between the fingers
    fingertip_reach = 0.05  # m from the TCP to the middle of an open finger, along the closing axis
    finger_clearance = 0.05  # m from a fingertip to a neighbouring cube's centre (its corner reaches 0.028)
    carry_height = 0.05  # m above the target at which a held cube travels
    over_target_tolerance = 0.01  # m; close enough in xy to start lowering
    place_yaw_tolerance = 0.04  # rad; a skewed cube would catch its neighbour's corner
    release_clearance = 0.003  # m; the cube's bottom hangs this far above its support when let go
    release_xy_tolerance = 0.004  # m
    release_z_tolerance = 0.004  # m
    wrist_yaw_limit = 1.7  # rad of top-down TCP yaw; the last joint stops near +2.0 in this workspace
    retreat_height = 0.08  # m above the placed cube where the TCP waits

    def _pick_and_place(
        self,
        tcp: torch.Tensor,
        cube: torch.Tensor,
        grasped: torch.Tensor,
        finger_width: torch.Tensor,
        target: torch.Tensor,
        place_yaw: torch.Tensor,
        placed: torch.Tensor,
        obstacles: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """TCP target position (N, 3), rotation (N, 3, 3) and "gripper closed" (N,) that bring `cube` (N, 4, 4) to `target`
        (N, 3, the cube centre) with the TCP at `place_yaw` (N,; modulo a half turn) while placing.
        `placed` (N,) marks envs whose placement already holds: they only retreat. `obstacles`
        (N, K, 3) are the centres of the other cubes, which the fingers must not land on."""
        n, device = tcp.shape[0], tcp.device
        self.ensure_memory(n, device)
        tcp_pos, cube_pos = tcp[:, :3, 3], cube[:, :3, 3]
        tcp_yaw = yaw_of(tcp)
        # Of the four equivalent grasp yaws (cube yaw + k * 90 deg) take the one nearest the current yaw,
        # unless its fingers would come down on a neighbouring cube and the other pair's would not.
        nearest = wrap_quarter_turn(yaw_of(cube) - tcp_yaw)
        other = wrap_half_turn(nearest + math.pi / 2)
        clear_nearest = self._finger_clearance(cube_pos, tcp_yaw + nearest, obstacles)
        clear_other = self._finger_clearance(cube_pos, tcp_yaw + other, obstacles)
        use_other = (clear_nearest < self.finger_clearance) & (clear_other > clear_nearest)
        yaw_error = self._within_wrist(tcp_yaw, torch.where(use_other, other, nearest), math.pi / 2)
        top_down = TOP_DOWN.to(device)
        grasp_rotation = yaw_rotation(tcp_yaw + yaw_error) @ top_down
        level_rotation = yaw_rotation(tcp_yaw) @ top_down  # keep yaw, remove any tilt

        up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=device)
        pregrasp_pos = cube_pos + self.pregrasp_height * up
        grasp_pos = cube_pos + self.grasp_height * up
        xy_error = (tcp_pos[:, :2] - cube_pos[:, :2]).norm(dim=-1)
        aligned = (xy_error < self.align_xy_tolerance) & (yaw_error.abs() < self.align_yaw_tolerance)
        at_grasp = aligned & ((tcp_pos[:, 2] - grasp_pos[:, 2]).abs() < self.grasp_z_tolerance)

        closing, carry, squeezing = self.advance_grasp(grasped, ~placed & at_grasp & (finger_width > self.open_width))

        # Where the held cube should go next: up to the carrying height, over the target, then down.
        release_pos = target + self.release_clearance * up
        carry_z = target[:, 2:] + self.carry_height
        place_yaw_error = self._within_wrist(tcp_yaw, wrap_half_turn(place_yaw - tcp_yaw), math.pi)
        target_xy_error = (cube_pos[:, :2] - target[:, :2]).norm(dim=-1)
        over_target = (target_xy_error < self.over_target_tolerance) & (place_yaw_error.abs() < self.place_yaw_tolerance)
        cube_goal = torch.where(over_target[:, None], release_pos, torch.cat([target[:, :2], carry_z], dim=-1))
        low_and_far = (cube_pos[:, 2:] < carry_z - 0.02) & (target_xy_error[:, None] > 2 * self.over_target_tolerance)
        cube_goal = torch.where(low_and_far, torch.cat([cube_pos[:, :2], carry_z], dim=-1), cube_goal)
        release = carry & (
            ((cube_pos[:, :2] - release_pos[:, :2]).norm(dim=-1) < self.release_xy_tolerance)
            & ((cube_pos[:, 2] - release_pos[:, 2]).abs() < self.release_z_tolerance)
        )

        # Targets per phase, chosen with masks so every env is handled in the same tensor ops.
        target_pos, target_rot = self.approach_targets(tcp, pregrasp_pos, grasp_pos, grasp_rotation, aligned,
                                                       xy_error, squeezing)
        # Carry: the cube-in-hand offset is constant, so shift the TCP by the cube's error.
        target_pos = torch.where(carry[:, None], tcp_pos + (cube_goal - cube_pos), target_pos)
        place_rotation = yaw_rotation(tcp_yaw + place_yaw_error) @ top_down
        target_rot = torch.where(carry[:, None, None], place_rotation, target_rot)
        # Release: open in place, so the cube drops straight down onto its support.
        target_pos = torch.where(release[:, None], tcp_pos, target_pos)
        # Placed and free: rise straight up, level, and wait there.
        retreat_pos = torch.cat([tcp_pos[:, :2], cube_pos[:, 2:] + self.retreat_height], dim=-1)
        target_pos = torch.where(placed[:, None], retreat_pos, target_pos)
        target_rot = torch.where(placed[:, None, None], level_rotation, target_rot)
        # Not grasping and fingers not open (after a release or a miss): open in place before anything else.
        reopen = ~closing & ~grasped & (finger_width <= self.open_width)
        target_pos = torch.where(reopen[:, None], tcp_pos, target_pos)

        return target_pos, target_rot, (closing | grasped) & ~release

    def _within_wrist(self, tcp_yaw: torch.Tensor, yaw_error: torch.Tensor, period: float) -> torch.Tensor:
        """`yaw_error` shifted by one `period` (a symmetry of the grasp) where it would turn the TCP past
        the yaw the Panda's last joint can reach."""
        yaw = tcp_yaw + yaw_error
        shift = torch.where(yaw > self.wrist_yaw_limit, -period, torch.where(yaw < -self.wrist_yaw_limit, period, 0.0))
        return yaw_error + shift

    def _finger_clearance(self, cube_pos: torch.Tensor, grasp_yaw: torch.Tensor, obstacles: torch.Tensor) -> torch.Tensor:
        """(N,) smallest xy distance from an open fingertip of a grasp at `grasp_yaw` to an obstacle centre."""
        closing = torch.stack([torch.sin(grasp_yaw), -torch.cos(grasp_yaw)], dim=-1)  # TCP y of the grasp
        fingers = cube_pos[:, None, :2] + self.fingertip_reach * torch.stack([closing, -closing], dim=1)  # (N, 2, 2)
        return torch.cdist(fingers, obstacles[:, :, :2]).flatten(1).min(dim=-1).values


class StackCubeExpert(_PickAndPlaceExpert):
    name = "stackcube_pick_place"

    stacked_xy_tolerance = 0.02  # m; cube A counts as on cube B (success allows 0.033)
    stacked_z_tolerance = 0.005  # m

    def __init__(self, task: str = "StackCube-v1"):
        super().__init__(task)

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u = env.unwrapped
        frames = self.base_frame(env)
        tcp = se3.pose_from_pos_quat(frames.to_base_pose(u.agent.tcp_pose.raw_pose))  # (N, 4, 4) float64
        cube_a = se3.pose_from_pos_quat(frames.to_base_pose(u.cubeA.pose.raw_pose))
        cube_b = frames.to_base_position(u.cubeB.pose.p)
        finger_width = self.finger_width(u, tcp.device)
        pos_a = cube_a[:, :3, 3]
        grasped = self.holds(u, u.cubeA, tcp[:, :3, 3], pos_a, finger_width, self.in_hand_distance)

        target = cube_b + torch.tensor([0.0, 0.0, CUBE_SIZE], dtype=torch.float64, device=tcp.device)
        offset = pos_a - target
        placed = (
            ~grasped
            & (offset[:, :2].norm(dim=-1) < self.stacked_xy_tolerance)
            & (offset[:, 2].abs() < self.stacked_z_tolerance)
        )
        return self.command(tcp, *self._pick_and_place(tcp, cube_a, grasped, finger_width, target, yaw_of(tcp), placed,
                                                       cube_b[:, None]))


class StackPyramidExpert(_PickAndPlaceExpert):
    name = "stackpyramid_pick_place"

    side_gap = 0.008  # m between the faces of the red and green cubes
    beside_distance = 0.058  # m; red-to-green centre distance that counts as "beside" (success allows 0.062)
    on_table_height = 0.03  # m; a cube centre below this rests on the table
    slot_clearance = 0.09  # m; a slot this close to the blue cube is taken (the fingers come down beside it)
    top_xy_tolerance = 0.05  # m; blue cube over each of the others (success allows 0.062)

    def __init__(self, task: str = "StackPyramid-v1"):
        super().__init__(task)

    @torch.no_grad()
    def act(self, env) -> torch.Tensor:
        u = env.unwrapped
        frames = self.base_frame(env)
        tcp = se3.pose_from_pos_quat(frames.to_base_pose(u.agent.tcp_pose.raw_pose))
        cube_a = se3.pose_from_pos_quat(frames.to_base_pose(u.cubeA.pose.raw_pose))
        cube_b = se3.pose_from_pos_quat(frames.to_base_pose(u.cubeB.pose.raw_pose))
        cube_c = se3.pose_from_pos_quat(frames.to_base_pose(u.cubeC.pose.raw_pose))
        finger_width = self.finger_width(u, tcp.device)
        tcp_pos = tcp[:, :3, 3]
        pos_a, pos_b, pos_c = cube_a[:, :3, 3], cube_b[:, :3, 3], cube_c[:, :3, 3]
        grasped_a = self.holds(u, u.cubeA, tcp_pos, pos_a, finger_width, self.in_hand_distance)
        grasped_c = self.holds(u, u.cubeC, tcp_pos, pos_c, finger_width, self.in_hand_distance)

        # Stage 1: red beside green. Of green's four face normals, take the one pointing most towards
        # red whose slot is not covered by blue; red goes there with its faces aligned to green's.
        yaw_b = yaw_of(cube_b)
        normals_yaw = yaw_b[:, None] + torch.arange(4, device=tcp.device) * (math.pi / 2)  # (N, 4)
        normals = torch.stack([torch.cos(normals_yaw), torch.sin(normals_yaw)], dim=-1)  # (N, 4, 2)
        slots = pos_b[:, None, :2] + (CUBE_SIZE + self.side_gap) * normals
        to_a = pos_a[:, None, :2] - pos_b[:, None, :2]
        score = (normals * to_a).sum(-1)
        free = (slots - pos_c[:, None, :2]).norm(dim=-1) > self.slot_clearance
        score = torch.where(free, score, score - 10.0)
        best = score.argmax(dim=-1)
        slot = slots[torch.arange(slots.shape[0], device=tcp.device), best]
        slot_yaw = normals_yaw.gather(1, best[:, None]).squeeze(1)
        beside = (
            ~grasped_a
            & ((pos_a[:, :2] - pos_b[:, :2]).norm(dim=-1) < self.beside_distance)
            & (pos_a[:, 2] < self.on_table_height)
        )

        # Stage 2: blue on the middle of both; the fingers close across the red-green line so that
        # neither fingertip comes down on the cubes below.
        middle = 0.5 * (pos_a + pos_b)
        top_target = torch.cat([middle[:, :2], torch.maximum(pos_a[:, 2:], pos_b[:, 2:]) + CUBE_SIZE], dim=-1)
        along = pos_a[:, :2] - pos_b[:, :2]
        along_yaw = torch.atan2(along[:, 1], along[:, 0])
        on_top = (
            ~grasped_c
            & ((pos_c[:, :2] - pos_a[:, :2]).norm(dim=-1) < self.top_xy_tolerance)
            & ((pos_c[:, :2] - pos_b[:, :2]).norm(dim=-1) < self.top_xy_tolerance)
            & (pos_c[:, 2] > top_target[:, 2] - 0.01)
        )

        # Red in place (and let go): the active cube is blue, otherwise red.
        cube = torch.where(beside[:, None, None], cube_c, cube_a)
        grasped = torch.where(beside, grasped_c, grasped_a)
        table_target = torch.cat([slot, pos_b[:, 2:]], dim=-1)
        target = torch.where(beside[:, None], top_target, table_target)
        place_yaw = torch.where(beside, along_yaw, slot_yaw)
        placed = beside & on_top
        obstacles = torch.where(beside[:, None, None], torch.stack([pos_a, pos_b], 1), torch.stack([pos_b, pos_c], 1))
        return self.command(tcp, *self._pick_and_place(tcp, cube, grasped, finger_width, target, place_yaw, placed,
                                                       obstacles))
