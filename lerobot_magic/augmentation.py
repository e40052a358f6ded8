"""Yaw augmentation of demo batches: the scene turned about a vertical axis through the hand.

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

The arm's joint angles are not turned, so both modes need `absolute_xy=False` (the configuration refuses
otherwise) and `state_columns` of the gripper only (not checked: a column's name does not say finger or joint),
or the joints would contradict the turned TCP. Images are not turned: state policies only.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from lerobot_magic import se3
from lerobot_magic.envs.maniskill import ACTION, ENV_STATE_KINDS, OBS_ENV_STATE, OBS_TCP_POSE
from lerobot_magic.segments import canonical_euler

MODES = ("none", "positions", "rigid")


def yaw_rotation(angle: Tensor) -> Tensor:
    """Rz(angle), (B,) -> (B, 3, 3)."""
    return se3._axis_rotation("Z", angle)


def _turn_points(p: Tensor, Rz: Tensor, pivot: Tensor) -> Tensor:
    """(B, T, 3) points turned by Rz (B, 3, 3) about pivot (B, 3)."""
    return pivot[:, None] + torch.einsum("bij,btj->bti", Rz, p - pivot[:, None])


def _turn_quaternions(q: Tensor, Rz: Tensor) -> Tensor:
    """(B, T, 4) wxyz orientations R -> Rz R."""
    return se3.matrix_to_quaternion(Rz[:, None] @ se3.quaternion_to_matrix(q))


def turn_observations(tcp: Tensor, env: Tensor | None, layout: list[tuple[str, str]], Rz: Tensor, pivot: Tensor,
                      rigid: bool) -> tuple[Tensor, Tensor | None]:
    """(B, T, 7) TCP poses and (B, T, D) environment states (the layout's raw columns) turned by Rz about pivot."""
    turned_tcp = torch.cat([_turn_points(tcp[..., :3], Rz, pivot),
                            _turn_quaternions(tcp[..., 3:], Rz) if rigid else tcp[..., 3:]], dim=-1)
    if env is None or not layout:
        return turned_tcp, env
    parts, col = [], 0
    for key, kind in layout:
        width = ENV_STATE_KINDS[kind]
        raw = env[..., col : col + width]
        col += width
        if kind in ("pose", "cube_pose"):
            parts += [_turn_points(raw[..., :3], Rz, pivot), _turn_quaternions(raw[..., 3:], Rz) if rigid else raw[..., 3:]]
        elif kind == "position":
            parts.append(_turn_points(raw, Rz, pivot))
        elif kind == "vector" and rigid:
            parts.append(torch.einsum("bij,btj->bti", Rz, raw))
        else:  # sizes and scalars are frame free; a vector keeps its direction with the orientations
            parts.append(raw)
    if col != env.shape[-1]:
        raise ValueError(f"{OBS_ENV_STATE} has {env.shape[-1]} columns; the layout {layout} describes {col}")
    return turned_tcp, torch.cat(parts, dim=-1)


def turn_segments(tau: Tensor, Rz: Tensor, rigid: bool) -> Tensor:
    """Segments or subgoals (B, ..., 10) in the segment encoding (positions relative to the decision's TCP, the
    pivot): positions turned, and with `rigid` both columns of the 6-D rotation (R -> Rz R); the gripper as is."""
    shape = tau.shape
    flat = tau.reshape(shape[0], -1, shape[-1])
    columns = [flat[..., 0:3], flat[..., 3:6], flat[..., 6:9]] if rigid else [flat[..., 0:3]]
    turned = [torch.einsum("bij,btj->bti", Rz, c) for c in columns]
    return torch.cat([*turned, flat[..., len(turned) * 3 :]], dim=-1).reshape(shape)


def _check_mode(mode: str) -> bool:
    if mode not in MODES[1:]:
        raise ValueError(f"yaw augmentation mode must be one of {MODES[1:]}; got {mode!r}")
    return mode == "rigid"


def turn_batch(batch: dict[str, Tensor], layout: list[tuple[str, str]], angle: Tensor, mode: str) -> dict[str, Tensor]:
    """A LeRobot batch (observations (B, T, D), actions (B, T', 7) pd_ee_pose) with every window turned by its
    row's `angle` (B,) about the vertical through the TCP of the row's first frame. Other keys pass through."""
    rigid = _check_mode(mode)
    Rz = yaw_rotation(angle.to(batch[ACTION].dtype))
    pivot = batch[OBS_TCP_POSE][:, 0, :3]
    out = dict(batch)
    out[OBS_TCP_POSE], env = turn_observations(batch[OBS_TCP_POSE], batch.get(OBS_ENV_STATE), layout, Rz, pivot, rigid)
    if env is not None:
        out[OBS_ENV_STATE] = env
    actions = batch[ACTION]
    euler = actions[..., 3:6]
    if rigid:
        euler = se3.matrix_to_euler_xyz(Rz[:, None] @ se3.euler_xyz_to_matrix(euler))
    out[ACTION] = canonical_euler(torch.cat([_turn_points(actions[..., :3], Rz, pivot), euler, actions[..., 6:]], -1))
    return out


SEGMENT_KEYS = ("tau", "subgoal", "tau_shifted", "tau_expert")


def turn_rows(rows: dict[str, Tensor], layout: list[tuple[str, str]], angle: Tensor, mode: str) -> dict[str, Tensor]:
    """Replay rows (game/replay.py's layout: raw `obs/` and `next_obs/` observations, segments relative to the
    decision's TCP) turned as `turn_batch` turns a LeRobot batch: the game's D_E rows, augmented as offline."""
    rigid = _check_mode(mode)
    tcp_key, env_key = f"obs/{OBS_TCP_POSE}", f"obs/{OBS_ENV_STATE}"
    Rz = yaw_rotation(angle.to(rows[tcp_key].dtype))
    pivot = rows[tcp_key][:, :3]
    out = dict(rows)
    tcp = torch.stack([rows[tcp_key], rows[f"next_{tcp_key}"]], 1)
    env = torch.stack([rows[env_key], rows[f"next_{env_key}"]], 1) if env_key in rows else None
    tcp, env = turn_observations(tcp, env, layout, Rz, pivot, rigid)
    out[tcp_key], out[f"next_{tcp_key}"] = tcp[:, 0], tcp[:, 1]
    if env is not None:
        out[env_key], out[f"next_{env_key}"] = env[:, 0], env[:, 1]
    for key in SEGMENT_KEYS:
        if key in rows:
            out[key] = turn_segments(rows[key], Rz.to(rows[key].dtype), rigid)
    return out


def random_angles(batch_size: int, max_angle: float, device=None, generator: torch.Generator | None = None) -> Tensor:
    """Uniform in [-max_angle, max_angle] (radians), one per row."""
    return (torch.rand(batch_size, device=device, generator=generator) * 2 - 1) * max_angle


def check_augmentation(mode: str, max_angle: float, absolute_xy: bool) -> None:
    """The configuration's rules for yaw augmentation (MagicConfig.__post_init__)."""
    if mode not in MODES:
        raise ValueError(f"yaw_augmentation must be one of {MODES}; got {mode!r}")
    if mode != "none" and absolute_xy:
        raise ValueError("yaw_augmentation turns the scene about the hand, which moves its absolute x, y: it needs "
                         "--policy.absolute_xy=false (and state_columns of the gripper only)")
    if not 0 < max_angle <= math.pi:
        raise ValueError(f"yaw_augmentation_max must be in (0, pi] radians; got {max_angle}")
