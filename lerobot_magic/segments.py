"""Trajectory segments tau and subgoals g: the one representation the Muscle generates, the Teacher
scores and the coupling differentiates through.

A segment is H (default 16) end-effector targets in the robot base frame, each encoded as 10 numbers
    [ (p_k - p_now) / position_scale  (3),  6-D rotation of R_k (6),  gripper_k (1) ]
- positions are relative to the current TCP position, so a segment means the same motion wherever the
  arm starts (translation invariance), and are divided by `position_scale` (metres per unit) so they
  are O(1) like the other entries;
- rotations stay absolute (grasp yaw must match the object's yaw, which is absolute) and use the
  continuous 6-D representation of Zhou et al., whose columns keep their geometric meaning: we never
  normalise them per coordinate (see DESIGN.md);
- the subgoal g in R^10 is the *last* pose of the segment in the same encoding.

Robot commands are `pd_ee_pose` actions (x, y, z, Euler XYZ, gripper); `segment_to_actions` is the
exact inverse of `actions_to_segment` up to Gram-Schmidt of the 6-D part.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_magic import se3

POSE_DIM = 10  # xyz (3) + 6-D rotation (6) + gripper (1)
SUBGOAL_DIM = POSE_DIM
ACTION_DIM = 7  # pd_ee_pose: xyz (3) + Euler XYZ (3) + gripper (1)
# Recorded and emitted actions keep roll in [ROLL_LOW, ROLL_LOW + 2 pi). A top-down grasp has roll near
# +-pi, where atan2's branch (-pi, pi] makes the recorded roll jump between +pi and -pi from frame to
# frame, so a mean/std normalised policy (ACT, Diffusion) averages the two to 0 and turns the gripper
# over. Centred on pi the roll is continuous there; pd_ee_pose decodes the same rotation matrix.
ROLL_LOW = 0.0


def canonical_euler(actions: Tensor) -> Tensor:
    """pd_ee_pose actions (..., 7) with roll wrapped into [ROLL_LOW, ROLL_LOW + 2 pi); nothing else changes."""
    out = actions.clone()
    out[..., 3] = torch.remainder(actions[..., 3] - ROLL_LOW, 2 * torch.pi) + ROLL_LOW
    return out


def actions_to_segment(actions: Tensor, tcp_pose: Tensor, position_scale: float) -> Tensor:
    """(B, H, 7) pd_ee_pose actions + (B, 7) current TCP pose (xyz, wxyz) -> tau (B, H, 10)."""
    if actions.shape[-1] != ACTION_DIM:
        raise ValueError(f"actions must have last dim {ACTION_DIM} (pd_ee_pose); got {tuple(actions.shape)}")
    if tcp_pose.shape[-1] != 7:
        raise ValueError(f"tcp_pose must have last dim 7 (xyz + wxyz); got {tuple(tcp_pose.shape)}")
    rel_pos = (actions[..., :3] - tcp_pose[:, None, :3]) / position_scale
    rot6 = se3.matrix_to_rotation_6d(se3.euler_xyz_to_matrix(actions[..., 3:6]))
    return torch.cat([rel_pos, rot6, actions[..., 6:7]], dim=-1)


def segment_to_actions(tau: Tensor, tcp_pose: Tensor, position_scale: float) -> Tensor:
    """Inverse of `actions_to_segment`: tau (B, H, 10) -> (B, H, 7) commands; gripper clipped to [-1, 1]."""
    if tau.shape[-1] != POSE_DIM:
        raise ValueError(f"tau must have last dim {POSE_DIM}; got {tuple(tau.shape)}")
    pos = tcp_pose[:, None, :3] + tau[..., :3] * position_scale
    euler = se3.matrix_to_euler_xyz(se3.rotation_6d_to_matrix(tau[..., 3:9]))
    return canonical_euler(torch.cat([pos, euler, tau[..., 9:10].clamp(-1.0, 1.0)], dim=-1))


def subgoal_of(tau: Tensor) -> Tensor:
    """The subgoal a segment reaches: its last pose, (B, H, 10) -> (B, 10)."""
    return tau[:, -1]


def interpolation_prior(tcp_pose: Tensor, g: Tensor, horizon: int) -> Tensor:
    """The straight way from the current TCP pose to subgoal g in H steps, (B, H, 10).

    Translation is interpolated linearly, rotation along the SO(3) geodesic (slerp), both reaching g
    at the last step; the gripper holds g's command. The Muscle learns only the residual of the
    expert's segment from this path, which is small and smooth. Differentiable in g.
    """
    B = g.shape[0]
    frac = torch.arange(1, horizon + 1, device=g.device, dtype=g.dtype) / horizon  # (H,)
    R_now = se3.quaternion_to_matrix(tcp_pose[:, 3:])
    R_goal = se3.rotation_6d_to_matrix(g[:, 3:9])
    omega = se3.matrix_to_axis_angle(R_now.transpose(-1, -2) @ R_goal)  # (B, 3), in the TCP frame
    R_path = R_now[:, None] @ se3.axis_angle_to_matrix(frac[None, :, None] * omega[:, None])
    pos = frac[None, :, None] * g[:, None, :3]  # relative positions: the TCP is the origin
    grip = g[:, None, 9:10].expand(B, horizon, 1)
    return torch.cat([pos, se3.matrix_to_rotation_6d(R_path), grip], dim=-1)


TANGENT_DIM = 7  # translation (3), rotation so(3) (3), gripper (1): the directions a subgoal can move
# Which parts of a subgoal the task critic's action gradient is read in (`critic_gradient_parts`): its rotation
# gradient pointed against the expert's on the Learner's states (cosine -0.35 on PickCube, DESIGN.md).
CRITIC_GRADIENT_PARTS = {"all": ("translation", "rotation", "gripper"), "translation_gripper": ("translation", "gripper")}
TANGENT_PARTS = {"translation": slice(0, 3), "rotation": slice(3, 6), "gripper": slice(6, 7)}
SUBGOAL_PARTS = {"translation": slice(0, 3), "rotation": slice(3, 9), "gripper": slice(9, 10)}


def _parts_of(parts: str) -> tuple[str, ...]:
    if parts not in CRITIC_GRADIENT_PARTS:
        raise ValueError(f"critic_gradient_parts must be one of {sorted(CRITIC_GRADIENT_PARTS)}; got {parts!r}")
    return CRITIC_GRADIENT_PARTS[parts]


def tangent_parts(covector: Tensor, parts: str) -> Tensor:
    """A 7-D tangent covector with the parts outside `parts` set to 0, so a cosine compares only those."""
    keep = torch.zeros(TANGENT_DIM, dtype=torch.bool, device=covector.device)
    for name in _parts_of(parts):
        keep[TANGENT_PARTS[name]] = True
    return covector * keep


def tangent_parts_dim(parts: str) -> int:
    return sum(TANGENT_PARTS[name].stop - TANGENT_PARTS[name].start for name in _parts_of(parts))


def subgoal_with_gradient_in(g: Tensor, parts: str) -> Tensor:
    """g unchanged in value, with the gradient stopped in the parts outside `parts`: a critic climbed at it moves
    only those parts, and the others follow the actor's other terms (the flow's distillation)."""
    keep = set(_parts_of(parts))
    return torch.cat([g[..., sl] if name in keep else g[..., sl].detach() for name, sl in SUBGOAL_PARTS.items()], -1)


def canonical_subgoal(g: Tensor) -> Tensor:
    """g as the robot executes it: the 6-D rotation orthonormalised (Gram-Schmidt) and the gripper
    binarised to +-1. Demo subgoals are exact; a Brain sample is not, and critics that saw raw samples
    beside exact demo subgoals could tell the two apart by that alone. The gripper's sign passes the
    gradient straight through, so Q(s, canonical_subgoal(g)) still has a gripper derivative."""
    rot6 = se3.matrix_to_rotation_6d(se3.rotation_6d_to_matrix(g[..., 3:9]))
    grip = g[..., 9:10]
    grip = grip + (torch.where(grip >= 0, 1.0, -1.0) - grip).detach()
    return torch.cat([g[..., :3], rot6, grip], dim=-1)


def tangent_covector(g: Tensor, covector: Tensor) -> Tensor:
    """A covector of the 10-D subgoal (a gradient, or a direction pulled back through the Muscle)
    expressed in the 7-D tangent chart at g: g(delta) = (x + delta_x, R exp(delta_w), grip + delta_grip),
    covector_delta = (d g / d delta)^T covector at delta = 0. The three 6-D directions that Gram-Schmidt
    ignores do not exist in this chart, so cosines between covectors compare only real motions."""
    g = g.detach()
    delta = torch.zeros(*g.shape[:-1], TANGENT_DIM, dtype=g.dtype, device=g.device, requires_grad=True)
    with torch.enable_grad():
        R = se3.rotation_6d_to_matrix(g[..., 3:9]) @ se3.axis_angle_to_matrix(delta[..., 3:6])
        moved = torch.cat([g[..., :3] + delta[..., :3], se3.matrix_to_rotation_6d(R), g[..., 9:10] + delta[..., 6:7]], -1)
        (out,) = torch.autograd.grad(moved, delta, grad_outputs=covector.detach())
    return out
