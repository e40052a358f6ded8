"""Augmentations of demo batches: the scene turned about a vertical axis through the hand, or mirrored in a
vertical plane through it.

A 10-demo PickCube Learner fails by not reaching (41 of 43 failures never grasp, DESIGN.md "Making the game
learn"): it has seen the hand-to-cube offset in ten directions. With the translation-invariant representation
(`absolute_xy=False`) where the scene sits on the table is not an input, so turning every position of a demo
window about the decision's TCP by one angle makes a scene the policy can meet, and the expert's commands turned
the same way are what the expert does there (a scripted or human expert moves towards objects, not along the
base's axes). Two modes:

    positions   positions turn (hand, objects, goals, the commanded xyz); orientations stay. Every object keeps
                its orientation in the base frame, so the hand's orientation input and the commanded rotations
                keep the distribution evaluation sees. Exact for scenes whose objects' orientations do not
                relate two objects' positions (PickCube, PushCube, PullCube, StackCube's cubes, whose symmetry
                the representation already folds); not for a peg and its hole.
    rigid       positions and orientations turn together (and `vector` entries): the whole scene as a rigid
                body, valid for every task up to the arm's reach and joint limits, which it ignores.

A turn keeps the cube's yaw relative to the hand, so ten demos still show ten of them (the positions Learners then
fail where the hand must turn further than any demo turned it, DESIGN.md "Mirrored demos"). A mirror in the vertical
plane through the hand (along the base's x axis; after it, a turn makes the plane any vertical one) flips that
relative yaw's sign: M = diag(1, -1, 1) maps positions p -> M p about the hand and orientations R -> M R M, which is
a rotation again (a reflection on both sides), the mirrored hand with its two fingers swapped. Exact for a parallel
gripper whose jaws are mirror images (the Panda's) and mirror-symmetric objects (cubes, pegs, spheres); not for the
SO-101's fixed and moving jaw (the mirror swaps which one moves), a charger's asymmetric plug or a scene with writing.

The arm's joint angles are not turned, so both need `absolute_xy=False` (the configuration refuses otherwise) and
`state_columns` of the gripper only (not checked: a column's name does not say finger or joint), or the joints would
contradict the moved TCP. Images are not turned: state policies only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import ACTION, ENV_STATE_KINDS, OBS_ENV_STATE, OBS_TCP_POSE
from lerobot_magic.segments import canonical_euler

MODES = ("none", "positions", "rigid")
MIRROR = (1.0, -1.0, 1.0)  # diag of the reflection in the vertical x-z plane


class SceneMap(NamedTuple):
    """One map per row: positions p -> pivot + points (p - pivot); orientations R -> left R diag(right), or kept when
    `left` is None; `vector` entries -> points v when orientations move.

    A mirror's map is diagonal, points = left = diag(d) = diag(right) with d = `signs` in {-1, 1}^3, and then every
    part is a sign pattern, applied elementwise (`signs` set): D R D's quaternion is (w, det(D) d * xyz) (for
    det D = -1, D R D = (-D) R (-D)^-1 conjugates by the rotation -D), and its XYZ Euler angles are (d1 d2 a, d0 d2 b,
    d0 d1 c) (each factor conjugated alone, D D = I). The round trip through matrices this replaces was most of a
    game update's D_E preparation (DESIGN.md "Mirrored demos")."""

    points: Tensor  # (B, 3, 3)
    left: Tensor | None = None  # (B, 3, 3)
    right: Tensor | None = None  # (B, 3) diagonal; None: the identity
    signs: Tensor | None = None  # (B, 3): the map is the diagonal one above


def yaw_rotation(angle: Tensor) -> Tensor:
    """Rz(angle), (B,) -> (B, 3, 3)."""
    return se3._axis_rotation("Z", angle)


def turn_map(angle: Tensor, rigid: bool) -> SceneMap:
    Rz = yaw_rotation(angle)
    return SceneMap(Rz, Rz if rigid else None)


def mirror_map(mirrored: Tensor, dtype=torch.float64) -> SceneMap:
    """The reflection M (rows where `mirrored` (B,) is True) or the identity, for positions and orientations."""
    diag = torch.where(mirrored[:, None], torch.tensor(MIRROR, dtype=dtype, device=mirrored.device),
                       torch.ones(3, dtype=dtype, device=mirrored.device))
    M = torch.diag_embed(diag)
    return SceneMap(M, M, diag, diag)


def _map_points(p: Tensor, m: SceneMap, pivot: Tensor) -> Tensor:
    """(B, T, 3) points mapped about pivot (B, 3)."""
    if m.signs is not None:
        return pivot[:, None] + m.signs[:, None] * (p - pivot[:, None])
    return pivot[:, None] + torch.einsum("bij,btj->bti", m.points, p - pivot[:, None])


def _map_matrices(R: Tensor, m: SceneMap) -> Tensor:
    """(B, T, 3, 3) orientations -> left R diag(right)."""
    R = m.left[:, None] @ R
    return R if m.right is None else R * m.right[:, None, None, :]


def _map_quaternions(q: Tensor, m: SceneMap) -> Tensor:
    """(B, T, 4) wxyz orientations mapped (kept when the map keeps orientations), w >= 0 as matrix_to_quaternion gives."""
    if m.left is None:
        return q
    if m.signs is None:
        return se3.matrix_to_quaternion(_map_matrices(se3.quaternion_to_matrix(q), m))
    d = m.signs
    q = q * torch.cat([torch.ones_like(d[:, :1]), d.prod(-1, keepdim=True) * d], -1)[:, None]
    return torch.where(q[..., :1] < 0, -q, q)


def _map_euler(euler: Tensor, m: SceneMap) -> Tensor:
    """(B, T, 3) XYZ Euler angles mapped (kept when the map keeps orientations)."""
    if m.left is None:
        return euler
    if m.signs is None:
        return se3.matrix_to_euler_xyz(_map_matrices(se3.euler_xyz_to_matrix(euler), m))
    d = m.signs
    return euler * torch.stack([d[:, 1] * d[:, 2], d[:, 0] * d[:, 2], d[:, 0] * d[:, 1]], -1)[:, None]


def map_observations(tcp: Tensor, env: Tensor | None, layout: list[tuple[str, str]], m: SceneMap, pivot: Tensor
                     ) -> tuple[Tensor, Tensor | None]:
    """(B, T, 7) TCP poses and (B, T, D) environment states (the layout's raw columns) mapped about pivot."""
    mapped_tcp = torch.cat([_map_points(tcp[..., :3], m, pivot), _map_quaternions(tcp[..., 3:], m)], dim=-1)
    if env is None or not layout:
        return mapped_tcp, env
    parts, col = [], 0
    for key, kind in layout:
        width = ENV_STATE_KINDS[kind]
        raw = env[..., col : col + width]
        col += width
        if kind in ("pose", "cube_pose"):
            parts += [_map_points(raw[..., :3], m, pivot), _map_quaternions(raw[..., 3:], m)]
        elif kind == "position":
            parts.append(_map_points(raw, m, pivot))
        elif kind == "vector" and m.left is not None:
            parts.append(raw * m.signs[:, None] if m.signs is not None else torch.einsum("bij,btj->bti", m.points, raw))
        else:  # sizes and scalars are frame free; a vector keeps its direction with the orientations
            parts.append(raw)
    if col != env.shape[-1]:
        raise ValueError(f"{OBS_ENV_STATE} has {env.shape[-1]} columns; the layout {layout} describes {col}")
    return mapped_tcp, torch.cat(parts, dim=-1)


def map_segments(tau: Tensor, m: SceneMap) -> Tensor:
    """Segments or subgoals (B, ..., 10) in the segment encoding (positions relative to the decision's TCP, the
    pivot): positions mapped, and when orientations move both columns of the 6-D rotation (column j of
    left R diag(right) is right_j left R_j, linear, so a raw un-orthonormalised subgoal maps as its canonical form
    does); the gripper as is."""
    shape = tau.shape
    flat = tau.reshape(shape[0], -1, shape[-1])
    if m.signs is not None:  # entry i of column j of D R D is d_i d_j R_ij
        d = m.signs
        signs = torch.cat([d, d * d[:, :1], d * d[:, 1:2], torch.ones_like(flat[:, 0, 9:])], -1)
        return (flat * signs[:, None]).reshape(shape)
    parts = [torch.einsum("bij,btj->bti", m.points, flat[..., 0:3])]
    if m.left is not None:
        for j, cols in enumerate((slice(3, 6), slice(6, 9))):
            column = torch.einsum("bij,btj->bti", m.left, flat[..., cols])
            parts.append(column if m.right is None else column * m.right[:, None, j : j + 1])
    return torch.cat([*parts, flat[..., 3 * len(parts) :]], dim=-1).reshape(shape)


def map_batch(batch: dict[str, Tensor], layout: list[tuple[str, str]], m: SceneMap) -> dict[str, Tensor]:
    """A LeRobot batch (observations (B, T, D), actions (B, T', 7) pd_ee_pose) with every window mapped by its row's
    map about the vertical through the TCP of the row's first frame. Other keys pass through."""
    pivot = batch[OBS_TCP_POSE][:, 0, :3]
    out = dict(batch)
    out[OBS_TCP_POSE], env = map_observations(batch[OBS_TCP_POSE], batch.get(OBS_ENV_STATE), layout, m, pivot)
    if env is not None:
        out[OBS_ENV_STATE] = env
    actions = batch[ACTION]
    out[ACTION] = canonical_euler(torch.cat([_map_points(actions[..., :3], m, pivot), _map_euler(actions[..., 3:6], m),
                                             actions[..., 6:]], -1))
    return out


SEGMENT_KEYS = ("tau", "subgoal", "tau_shifted", "tau_expert")


def map_rows(rows: dict[str, Tensor], layout: list[tuple[str, str]], m: SceneMap) -> dict[str, Tensor]:
    """Replay rows (game/replay.py's layout: raw `obs/` and `next_obs/` observations, segments relative to the
    decision's TCP) mapped as `map_batch` maps a LeRobot batch: the game's D_E rows, augmented as offline."""
    tcp_key, env_key = f"obs/{OBS_TCP_POSE}", f"obs/{OBS_ENV_STATE}"
    pivot = rows[tcp_key][:, :3]
    out = dict(rows)
    tcp = torch.stack([rows[tcp_key], rows[f"next_{tcp_key}"]], 1)
    env = torch.stack([rows[env_key], rows[f"next_{env_key}"]], 1) if env_key in rows else None
    tcp, env = map_observations(tcp, env, layout, m, pivot)
    out[tcp_key], out[f"next_{tcp_key}"] = tcp[:, 0], tcp[:, 1]
    if env is not None:
        out[env_key], out[f"next_{env_key}"] = env[:, 0], env[:, 1]
    for key in SEGMENT_KEYS:
        if key in rows:
            out[key] = map_segments(rows[key], SceneMap(*(t if t is None else t.to(rows[key].dtype) for t in m)))
    return out


def _check_mode(mode: str) -> bool:
    if mode not in MODES[1:]:
        raise ValueError(f"yaw augmentation mode must be one of {MODES[1:]}; got {mode!r}")
    return mode == "rigid"


def turn_batch(batch: dict[str, Tensor], layout: list[tuple[str, str]], angle: Tensor, mode: str) -> dict[str, Tensor]:
    """`map_batch` with every window turned by its row's `angle` (B,) about the vertical through its hand."""
    rigid = _check_mode(mode)
    return map_batch(batch, layout, turn_map(angle.to(batch[ACTION].dtype), rigid))


def turn_rows(rows: dict[str, Tensor], layout: list[tuple[str, str]], angle: Tensor, mode: str) -> dict[str, Tensor]:
    """`map_rows` with every row turned by its `angle` (B,) about the vertical through its hand."""
    rigid = _check_mode(mode)
    return map_rows(rows, layout, turn_map(angle.to(rows[f"obs/{OBS_TCP_POSE}"].dtype), rigid))


def mirror_batch(batch: dict[str, Tensor], layout: list[tuple[str, str]], mirrored: Tensor) -> dict[str, Tensor]:
    """`map_batch` with the windows where `mirrored` (B,) is True mirrored in the vertical x-z plane through the hand."""
    return map_batch(batch, layout, mirror_map(mirrored, batch[ACTION].dtype))


def mirror_rows(rows: dict[str, Tensor], layout: list[tuple[str, str]], mirrored: Tensor) -> dict[str, Tensor]:
    """`map_rows` with the rows where `mirrored` (B,) is True mirrored in the vertical x-z plane through the hand."""
    return map_rows(rows, layout, mirror_map(mirrored, rows[f"obs/{OBS_TCP_POSE}"].dtype))


def random_mirrors(batch_size: int, device=None, generator: torch.Generator | None = None) -> Tensor:
    """Each row mirrored with probability 1/2."""
    return torch.rand(batch_size, device=device, generator=generator) < 0.5


def random_angles(batch_size: int, max_angle: float, device=None, generator: torch.Generator | None = None) -> Tensor:
    """Uniform in [-max_angle, max_angle] (radians), one per row."""
    return (torch.rand(batch_size, device=device, generator=generator) * 2 - 1) * max_angle


def check_augmentation(mode: str, max_angle: float, absolute_xy: bool, mirror: bool = False) -> None:
    """The configuration's rules for yaw and mirror augmentation (MagicConfig.__post_init__)."""
    if mode not in MODES:
        raise ValueError(f"yaw_augmentation must be one of {MODES}; got {mode!r}")
    for name, on in (("yaw_augmentation", mode != "none"), ("mirror_augmentation", mirror)):
        if on and absolute_xy:
            raise ValueError(f"{name} moves the scene about the hand, which moves its absolute x, y: it needs "
                             "--policy.absolute_xy=false (and state_columns of the gripper only)")
    if not 0 < max_angle <= math.pi:
        raise ValueError(f"yaw_augmentation_max must be in (0, pi] radians; got {max_angle}")
