"""Rotations and rigid motions in SE(3), batched over leading dimensions, in torch.

Conventions (every other module relies on these):
- Quaternions are (w, x, y, z), as ManiSkill's `tcp_pose` and `obj_pose` report them.
- The 6-D rotation of Zhou et al. (2019) is the first two *columns* of the matrix, [R[:, 0], R[:, 1]].
- Axis-angle is the rotation vector omega = angle * axis (ManiSkill's `pd_ee_delta_pose` rotation).
- Euler angles are intrinsic "XYZ": R = Rx(a) @ Ry(b) @ Rz(c), which is what ManiSkill's `pd_ee_pose`
  controller decodes (it calls `euler_angles_to_matrix(angles, "XYZ")` from its pytorch3d port).
- Poses are 4x4 homogeneous matrices T = [[R, t], [0, 1]]; twists are xi = (v, omega) with the
  translational part first.
"""

from __future__ import annotations

import torch
from torch import Tensor

_EPS = 1e-8


def _check_last(x: Tensor, shape: tuple[int, ...], name: str) -> None:
    if tuple(x.shape[-len(shape) :]) != shape:
        raise ValueError(f"{name} must have trailing shape {shape}; got {tuple(x.shape)}")


def skew(v: Tensor) -> Tensor:
    """(..., 3) -> (..., 3, 3) with skew(v) @ u == cross(v, u)."""
    _check_last(v, (3,), "v")
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(*v.shape[:-1], 3, 3)


# --------------------------------------------------------------------------------------------------
# 6-D rotation (Zhou et al.)
# --------------------------------------------------------------------------------------------------
def matrix_to_rotation_6d(R: Tensor) -> Tensor:
    _check_last(R, (3, 3), "R")
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


def rotation_6d_to_matrix(d6: Tensor) -> Tensor:
    """Gram-Schmidt on the two columns; differentiable and defined for any non-degenerate input."""
    _check_last(d6, (6,), "d6")
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    a2_orth = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2_orth / a2_orth.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


# --------------------------------------------------------------------------------------------------
# Quaternions (w, x, y, z)
# --------------------------------------------------------------------------------------------------
def quaternion_to_matrix(q: Tensor) -> Tensor:
    _check_last(q, (4,), "q")
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    w, x, y, z = q.unbind(-1)
    R = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return R.reshape(*q.shape[:-1], 3, 3)


def matrix_to_quaternion(R: Tensor) -> Tensor:
    """Shepperd's method: pick the largest of (w, x, y, z) to divide by. Returns w >= 0."""
    _check_last(R, (3, 3), "R")
    m = R
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Squared components times 4, each from the diagonal; the largest one is numerically safe.
    sq = torch.stack(
        [
            1 + trace,
            1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
            1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
            1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2],
        ],
        dim=-1,
    )
    # 2 * |component|; clamping before the sqrt keeps its gradient finite in the branches gather drops
    r = sq.clamp_min(1e-12).sqrt()
    cand = torch.stack(
        [
            torch.stack([r[..., 0] ** 2, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1) / (2 * r[..., 0:1]),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], r[..., 1] ** 2, m[..., 1, 0] + m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0]], -1) / (2 * r[..., 1:2]),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1], r[..., 2] ** 2, m[..., 2, 1] + m[..., 1, 2]], -1) / (2 * r[..., 2:3]),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 2, 0] + m[..., 0, 2], m[..., 2, 1] + m[..., 1, 2], r[..., 3] ** 2], -1) / (2 * r[..., 3:4]),
        ],
        dim=-2,
    )
    best = sq.argmax(dim=-1)
    q = torch.gather(cand, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    return torch.where(q[..., :1] < 0, -q, q)


# --------------------------------------------------------------------------------------------------
# Axis-angle (rotation vector) = SO(3) exp / log
# --------------------------------------------------------------------------------------------------
def axis_angle_to_matrix(omega: Tensor) -> Tensor:
    """Rodrigues' formula, with Taylor expansions near zero so gradients stay finite."""
    _check_last(omega, (3,), "omega")
    theta2 = (omega * omega).sum(-1, keepdim=True)[..., None]  # (..., 1, 1)
    theta = theta2.clamp_min(_EPS).sqrt()
    small = theta2 < 1e-8
    A = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    B = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2.clamp_min(_EPS))
    K = skew(omega)
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device).expand_as(K)
    return eye + A * K + B * (K @ K)


def matrix_to_axis_angle(R: Tensor) -> Tensor:
    """Through the quaternion, which stays accurate at angles near pi."""
    q = matrix_to_quaternion(R)
    v = q[..., 1:]
    sin_half = (v * v).sum(-1, keepdim=True).clamp_min(1e-24).sqrt()  # norm with a finite gradient at 0
    angle = 2 * torch.atan2(sin_half, q[..., :1])
    scale = torch.where(sin_half < 1e-8, 2.0 / q[..., :1].clamp_min(_EPS), angle / sin_half.clamp_min(_EPS))
    return v * scale


# --------------------------------------------------------------------------------------------------
# Euler "XYZ" (intrinsic), ManiSkill's pd_ee_pose convention
# --------------------------------------------------------------------------------------------------
def _axis_rotation(axis: str, angle: Tensor) -> Tensor:
    c, s = torch.cos(angle), torch.sin(angle)
    o, i = torch.zeros_like(angle), torch.ones_like(angle)
    rows = {
        "X": (i, o, o, o, c, -s, o, s, c),
        "Y": (c, o, s, o, i, o, -s, o, c),
        "Z": (c, -s, o, s, c, o, o, o, i),
    }[axis]
    return torch.stack(rows, dim=-1).reshape(*angle.shape, 3, 3)


def euler_xyz_to_matrix(angles: Tensor) -> Tensor:
    _check_last(angles, (3,), "angles")
    a, b, c = angles.unbind(-1)
    return _axis_rotation("X", a) @ _axis_rotation("Y", b) @ _axis_rotation("Z", c)


def matrix_to_euler_xyz(R: Tensor) -> Tensor:
    """Inverse of `euler_xyz_to_matrix`, with the middle angle in [-pi/2, pi/2]."""
    _check_last(R, (3, 3), "R")
    b = torch.asin(R[..., 0, 2].clamp(-1.0, 1.0))
    a = torch.atan2(-R[..., 1, 2], R[..., 2, 2])
    c = torch.atan2(-R[..., 0, 1], R[..., 0, 0])
    return torch.stack([a, b, c], dim=-1)


# --------------------------------------------------------------------------------------------------
# SE(3)
# --------------------------------------------------------------------------------------------------
def make_pose(R: Tensor, t: Tensor) -> Tensor:
    _check_last(R, (3, 3), "R")
    _check_last(t, (3,), "t")
    T = torch.zeros(*R.shape[:-2], 4, 4, dtype=R.dtype, device=R.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1
    return T


def pose_from_pos_quat(pos_quat: Tensor) -> Tensor:
    """(..., 7) position + quaternion wxyz, ManiSkill's pose layout, -> (..., 4, 4)."""
    _check_last(pos_quat, (7,), "pos_quat")
    return make_pose(quaternion_to_matrix(pos_quat[..., 3:]), pos_quat[..., :3])


def pose_to_pos_quat(T: Tensor) -> Tensor:
    return torch.cat([T[..., :3, 3], matrix_to_quaternion(T[..., :3, :3])], dim=-1)


def pose_inverse(T: Tensor) -> Tensor:
    R_t = T[..., :3, :3].transpose(-1, -2)
    return make_pose(R_t, -(R_t @ T[..., :3, 3:]).squeeze(-1))


def so3_left_jacobian(omega: Tensor) -> Tensor:
    """V(omega) = I + B K + C K^2 with K = skew(omega): maps a twist's v to the pose's translation."""
    theta2 = (omega * omega).sum(-1, keepdim=True)[..., None]
    theta = theta2.clamp_min(_EPS).sqrt()
    small = theta2 < 1e-8
    B = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2.clamp_min(_EPS))
    C = torch.where(small, 1.0 / 6 - theta2 / 120, (theta - torch.sin(theta)) / (theta2 * theta).clamp_min(_EPS))
    K = skew(omega)
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device).expand_as(K)
    return eye + B * K + C * (K @ K)


def se3_exp(xi: Tensor) -> Tensor:
    """Twist (v, omega) -> pose, with translation V(omega) v."""
    _check_last(xi, (6,), "xi")
    v, omega = xi[..., :3], xi[..., 3:]
    return make_pose(axis_angle_to_matrix(omega), (so3_left_jacobian(omega) @ v[..., None]).squeeze(-1))


def se3_log(T: Tensor) -> Tensor:
    _check_last(T, (4, 4), "T")
    omega = matrix_to_axis_angle(T[..., :3, :3])
    v = torch.linalg.solve(so3_left_jacobian(omega), T[..., :3, 3:]).squeeze(-1)
    return torch.cat([v, omega], dim=-1)


def se3_interpolate(T0: Tensor, T1: Tensor, s: Tensor | float) -> Tensor:
    """Geodesic T0 exp(s log(T0^-1 T1)); s = 0 gives T0, s = 1 gives T1. s broadcasts over batch."""
    delta = se3_log(pose_inverse(T0) @ T1)
    s = torch.as_tensor(s, dtype=T0.dtype, device=T0.device)
    return T0 @ se3_exp(s[..., None] * delta if s.ndim else s * delta)


def rotation_geodesic_distance(R0: Tensor, R1: Tensor) -> Tensor:
    """Angle in radians of R0^T R1."""
    return matrix_to_axis_angle(R0.transpose(-1, -2) @ R1).norm(dim=-1)
