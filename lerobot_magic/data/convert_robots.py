"""Datasets recorded on real arms with `lerobot-record`, consumed as they were recorded, made MAGIC-ready.

MAGIC's Teacher and Muscle need `observation.tcp_pose` and pd_ee_pose actions. Each conversion adds what is
missing and changes nothing else, with LeRobot's own dataset tools (`modify_features`, `recompute_stats`),
so videos are copied, not re-encoded; the result is written beside `output` and renamed into place only
when complete.

`convert_so101`: an SO-101 follower recording (`<motor>.pos` in degrees, joint-position actions, video).
- `observation.tcp_pose` (7): FK of `observation.state`, xyz + wxyz in the arm's base frame;
- `action` (7): the pd_ee_pose target that the recorded joint targets reach (FK of `action`, Euler XYZ on
  the project's roll branch) plus the gripper mapped from 0-100 to [-1, 1];
- `joint_action` (6): the recorded joint targets, kept for replay and for comparing IK against them.
`observation.state` (the joints, which the Eye reads) and the cameras are copied as they are.

`convert_ur3e`: a recording of the `ur3e` robot, whose actions already are pd_ee_pose targets and whose
`observation.state` holds joints, TCP pose and gripper (`hw_to_dataset_features` puts every scalar
there): the `tcp.*` columns move to `observation.tcp_pose`, the rest stays the state.

Both add `next.reward`, `next.success`, `next.done` when the recording has no reward: a teleoperated episode
is one the operator kept (lerobot-record re-records the ones they reject), so it ends in success and its
last frame carries the sparse reward, as the project's collected demos do. `episodes_succeed=False`
refuses such a recording instead.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch

from lerobot_magic.data.recorder import NEXT_DONE, NEXT_REWARD, NEXT_SUCCESS
from lerobot_magic.envs.maniskill import ACTION, OBS_STATE, OBS_TCP_POSE

JOINT_ACTION = "joint_action"
TCP_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]
EE_ACTION_NAMES = ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
CONVERSION_INFO = "meta/magic_conversion.json"  


def _check_layout(features: dict, root: Path, motor_keys: tuple[str, ...]) -> None:
    for key in (OBS_STATE, ACTION):
        if key not in features:
            raise KeyError(f"{root}: no {key!r} feature; an SO-101 recording has {key!r} with names {list(motor_keys)}")
        names = list(features[key].get("names") or [])
        if names != list(motor_keys):
            raise ValueError(f"{root}: {key!r} has names {names}; an SO-101 follower recording (lerobot-record "
                             f"--robot.type=so101_follower) has {list(motor_keys)}")
    if OBS_TCP_POSE in features or JOINT_ACTION in features:
        raise ValueError(f"{root}: already has {OBS_TCP_POSE!r} / {JOINT_ACTION!r}: it was converted before")


def _open(root: str | Path, output: str | Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_magic.runtime import video_backend

    root, output = Path(root).resolve(), Path(output).resolve()
    if not (root / "meta" / "info.json").exists():
        raise FileNotFoundError(f"no LeRobotDataset at {root} (meta/info.json missing)")
    if output.exists():
        raise FileExistsError(f"--output {str(output)!r} already exists; choose a fresh folder")
    info = json.loads((root / "meta" / "info.json").read_text())
    source = LeRobotDataset(info.get("repo_id") or f"local/{root.name}", root=root, video_backend=video_backend())
    return root, output, info, source


def _success_rewards(info: dict, source, root: Path, episodes_succeed: bool) -> dict:
    """next.reward / next.success / next.done on each episode's last frame, when the recording has none."""
    if NEXT_REWARD in info["features"]:
        return {}
    if not episodes_succeed:
        raise ValueError(f"{root}: no {NEXT_REWARD!r} column; pass episodes_succeed=True if every recorded "
                         "episode ends in success (its last frame then carries the reward)")
    episode = np.asarray(source.hf_dataset["episode_index"]).reshape(-1)
    last = np.append(episode[1:] != episode[:-1], True)  # the last frame of each episode
    flag = {"dtype": "bool", "shape": (1,), "names": None}
    return {NEXT_REWARD: (last.astype(np.float32)[:, None], {"dtype": "float32", "shape": (1,), "names": None}),
            NEXT_SUCCESS: (last[:, None], flag), NEXT_DONE: (last[:, None], flag)}


def _rewrite(source, output: Path, repo_id: str, replace: dict, add: dict, info: dict,
             keep_meta: tuple[str, ...] = (), remove: tuple[str, ...] = ()) -> None:
    """`source` with the features in `replace` (name -> (values, spec)) replaced and those in `add` added,
    written to `output` atomically, statistics recomputed, `info` saved as CONVERSION_INFO; the files `keep_meta`
    (paths under the dataset root, e.g. meta/magic_collection.json) copied when the source has them, and the
    features `remove` dropped."""
    from lerobot.datasets.dataset_tools import modify_features, recompute_stats

    staging = output.parent / f".{output.name}.converting"
    shutil.rmtree(staging, ignore_errors=True)
    staged = staging / "final"
    try:
        if replace:  # LeRobot's tools cannot replace a feature in one pass: move the old ones away, then add the new
            renamed = {f"_magic_new_{k}": v for k, v in replace.items()}
            step = modify_features(source, add_features={**add, **renamed}, remove_features=[*replace, *remove],
                                   output_dir=staging / "step", repo_id=repo_id)
            result = modify_features(step, add_features=replace, remove_features=list(renamed),
                                     output_dir=staged, repo_id=repo_id)
        else:
            result = modify_features(source, add_features=add, remove_features=list(remove) or None,
                                     output_dir=staged, repo_id=repo_id)
        recompute_stats(result)
        (staged / CONVERSION_INFO).write_text(json.dumps(info, indent=2))
        for name in keep_meta:
            if (Path(source.root) / name).exists():
                shutil.copyfile(Path(source.root) / name, staged / name)
        staged.rename(output)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def convert_so101(root: str | Path, output: str | Path, repo_id: str | None = None, urdf: str | Path | None = None,
                  episodes_succeed: bool = True, tcp_link: str | None = None,
                  tcp_offset: tuple[float, float, float] | None = None) -> dict:
    """`root` (an SO-101 follower recording) -> a MAGIC-ready dataset at `output`. Returns a summary."""
    from lerobot_magic.robots.so101.arm import MOTOR_KEYS, TCP_LINK, URDF, joints_to_ee_action, joints_to_tcp_pose, so101_kinematics

    root, output, info, source = _open(root, output)
    _check_layout(info["features"], root, MOTOR_KEYS)
    tcp_link = tcp_link or TCP_LINK
    kinematics = so101_kinematics(urdf or URDF, tcp_link=tcp_link, tcp_offset=tcp_offset)
    columns = source.hf_dataset.with_format("torch", columns=[OBS_STATE, ACTION])[:]
    state, joint_action = columns[OBS_STATE].float(), columns[ACTION].float()
    if not (torch.isfinite(state).all() and torch.isfinite(joint_action).all()):
        raise ValueError(f"{root}: non-finite joint positions in {OBS_STATE!r} or {ACTION!r}")
    rewards = _success_rewards(info, source, root, episodes_succeed)
    tcp_pose = joints_to_tcp_pose(kinematics, state).numpy().astype(np.float32)
    ee_action = joints_to_ee_action(kinematics, joint_action).numpy().astype(np.float32)
    _rewrite(source, output, repo_id or f"local/{output.name}",
             replace={ACTION: (ee_action, {"dtype": "float32", "shape": (7,), "names": EE_ACTION_NAMES})},
             add={OBS_TCP_POSE: (tcp_pose, {"dtype": "float32", "shape": (7,), "names": TCP_NAMES}),
                  JOINT_ACTION: (joint_action.numpy(), {"dtype": "float32", "shape": (len(MOTOR_KEYS),), "names": list(MOTOR_KEYS)}),
                  **rewards},
             info={"source": str(root), "robot": "so101", "urdf": str(Path(urdf or URDF).name),
                   "tcp_link": tcp_link, "tcp_offset": tcp_offset, "joints": list(kinematics.joint_names),
                   "gripper": "0-100 (0 closed) -> [-1, 1] (-1 closed)", "action_roll_range": [0.0, 2 * float(np.pi)]})
    return {"root": str(output), "frames": int(len(state)), "episodes": int(source.meta.total_episodes),
            "rewards_added": bool(rewards), "tcp_z_range_m": [float(tcp_pose[:, 2].min()), float(tcp_pose[:, 2].max())]}


def convert_ur3e(root: str | Path, output: str | Path, repo_id: str | None = None, episodes_succeed: bool = True) -> dict:
    """`root` (a `--robot.type=ur3e` recording) -> a MAGIC-ready dataset at `output`. Returns a summary."""
    from lerobot_magic.robots.ur3e.ur3e import ACTION_KEYS, TCP_KEYS

    root, output, info, source = _open(root, output)
    features = info["features"]
    names = list((features.get(OBS_STATE) or {}).get("names") or [])
    missing = [k for k in TCP_KEYS if k not in names]
    if missing:
        raise ValueError(f"{root}: {OBS_STATE!r} has names {names}; a ur3e recording holds {list(TCP_KEYS)} there")
    if list((features.get(ACTION) or {}).get("names") or []) != list(ACTION_KEYS):
        raise ValueError(f"{root}: {ACTION!r} must be the ur3e's pd_ee_pose {list(ACTION_KEYS)}; has "
                         f"{(features.get(ACTION) or {}).get('names')}")
    if OBS_TCP_POSE in features:
        raise ValueError(f"{root}: already has {OBS_TCP_POSE!r}: it was converted before")
    state = source.hf_dataset.with_format("torch", columns=[OBS_STATE])[:][OBS_STATE].float()
    tcp_columns = [names.index(k) for k in TCP_KEYS]
    keep = [i for i, n in enumerate(names) if n not in TCP_KEYS]
    tcp_pose = state[:, tcp_columns].numpy()
    tcp_pose[:, 3:] *= np.sign(tcp_pose[:, 3:4] + 1e-12)  # one sign per rotation (w >= 0), as FK writes it
    rewards = _success_rewards(info, source, root, episodes_succeed)
    _rewrite(source, output, repo_id or f"local/{output.name}",
             replace={OBS_STATE: (state[:, keep].numpy(), {"dtype": "float32", "shape": (len(keep),), "names": [names[i] for i in keep]})},
             add={OBS_TCP_POSE: (tcp_pose, {"dtype": "float32", "shape": (7,), "names": TCP_NAMES}), **rewards},
             info={"source": str(root), "robot": "ur3e", "tcp_columns": list(TCP_KEYS)})
    return {"root": str(output), "frames": int(len(state)), "episodes": int(source.meta.total_episodes),
            "rewards_added": bool(rewards)}
