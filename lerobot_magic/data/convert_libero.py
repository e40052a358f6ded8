"""LIBERO's demonstration files (robomimic-style hdf5) -> a LeRobotDataset in LeRobot's LIBERO layout.

What LeRobot's `libero` env feeds a policy is what the dataset holds, so a policy trained on the result
runs under `lerobot-eval --env.type=libero` as one trained on HuggingFaceVLA/libero would:
    observation.images.image    agentview_rgb, rotated 180 degrees (LeRobot's LiberoProcessorStep flips
    observation.images.image2   eye_in_hand_rgb   height and width of every env frame the same way)
    observation.state (8,)      ee position (3), ee orientation as axis-angle (3), gripper qpos (2)
    action (7,)                 the recorded OSC_POSE command (delta position, delta rotation, gripper)
    next.reward / next.done / next.success, and the task from problem_info's language_instruction.
For MAGIC's Teacher and Muscle, which score SE(3) segments, two more columns derive the end-effector
trajectory that the commands achieved; their names do not start with `observation` or `action`, so LeRobot's
feature typing (`dataset_to_policy_features`) leaves them out of every other policy's inputs and outputs:
    magic.tcp_pose (7,)         ee position + quaternion (w, x, y, z; w >= 0), as observation.tcp_pose elsewhere
    magic.ee_target (7,)        the goal pose the frame's command gave the OSC controller, as a pd_ee_pose
                                target (xyz, Euler XYZ, gripper in [-1, 1] with -1 closed: LIBERO's +1
                                "close" command negated). robosuite's OSC_POSE in delta mode sets its goal
                                to p + 0.05 a_xyz and R(0.5 a_rot) R_ee (world frame, `output_max`), so this
                                target sent to the same controller in absolute mode (LeRobot's LiberoEnv
                                `control_mode="absolute"`, what MAGIC's LIBERO env executes) repeats the
                                demo: tests/test_libero_env.py replays one. The pose reached a frame later
                                lags that goal by about half a step, so it would make a slower policy.
The file's own attrs are checked: frames are rotated only when `macros_image_convention` is "opengl"
(LIBERO's default, rendered upside down); "opencv" frames are kept.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch

from lerobot_magic import se3
from lerobot_magic.data.recorder import NEXT_DONE, NEXT_REWARD, NEXT_SUCCESS

LIBERO_FPS = 20  # LIBERO's control rate: the demos were recorded at 20 Hz
IMAGE_KEYS = {"agentview_rgb": "observation.images.image", "eye_in_hand_rgb": "observation.images.image2"}
STATE_NAMES = ["eef_x", "eef_y", "eef_z", "eef_axis_angle_x", "eef_axis_angle_y", "eef_axis_angle_z",
               "gripper_qpos_left", "gripper_qpos_right"]
ACTION_NAMES = ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]
TCP_POSE, EE_TARGET = "magic.tcp_pose", "magic.ee_target"
OSC_ACTION = "osc_action"  # MAGIC's layout keeps the OSC command here (`to_magic_layout`)


class LiberoFileError(ValueError):
    """A LIBERO hdf5 file that is not in the layout of LIBERO's released demos."""


def _demo_names(data, path: Path) -> list[str]:
    names = [n for n in data.keys() if n.startswith("demo_")]
    if not names:
        raise LiberoFileError(f"{path}: the 'data' group holds no demo_<i> groups (it has {sorted(data.keys())[:8]})")
    try:
        return sorted(names, key=lambda n: int(n.split("_", 1)[1]))
    except ValueError as err:
        raise LiberoFileError(f"{path}: demo group names must be demo_<integer>; got {names[:8]}") from err


def _read(group, key: str, where: str, shape_tail: tuple, length: int | None = None) -> np.ndarray:
    if key not in group:
        raise LiberoFileError(f"{where}: missing {key!r} (has {sorted(group.keys())})")
    value = np.asarray(group[key])
    if value.shape[1:] != shape_tail or (length is not None and len(value) != length):
        expected = ("T",) + shape_tail if length is None else (length,) + shape_tail
        raise LiberoFileError(f"{where}/{key}: shape {value.shape}, expected {expected}")
    if value.dtype.kind == "f" and not np.isfinite(value).all():
        raise LiberoFileError(f"{where}/{key}: holds NaN or inf")
    return value


def read_libero_file(path: str | Path) -> dict:
    """The file's task and its demos, validated: {task, image_convention, demos: [{key: array}]}."""
    import h5py

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"LIBERO demo file {path} does not exist")
    with h5py.File(path, "r") as f:
        if "data" not in f:
            raise LiberoFileError(f"{path}: no 'data' group; LIBERO's demo files hold data/demo_<i>")
        data = f["data"]
        try:
            problem = json.loads(data.attrs["problem_info"])
            task = problem["language_instruction"]
        except KeyError as err:
            raise LiberoFileError(f"{path}: data attrs lack {err} (problem_info JSON with language_instruction)") from err
        except json.JSONDecodeError as err:
            raise LiberoFileError(f"{path}: data.attrs['problem_info'] is not JSON: {err}") from err
        convention = data.attrs.get("macros_image_convention", "opengl")
        convention = convention.decode() if isinstance(convention, bytes) else str(convention)
        if convention not in ("opengl", "opencv"):
            raise LiberoFileError(f"{path}: macros_image_convention must be 'opengl' or 'opencv'; got {convention!r}")
        demos = []
        for name in _demo_names(data, path):
            group, where = data[name], f"{path}:data/{name}"
            actions = _read(group, "actions", where, (7,))
            T = len(actions)
            if T < 2:
                raise LiberoFileError(f"{where}: {T} frames; a demo needs at least 2")
            if "obs" not in group:
                raise LiberoFileError(f"{where}: missing 'obs' group")
            obs, obs_where = group["obs"], f"{where}/obs"
            demo = {"actions": actions,
                    "rewards": _read(group, "rewards", where, (), T),
                    "dones": _read(group, "dones", where, (), T),
                    "gripper_states": _read(obs, "gripper_states", obs_where, (2,), T)}
            if "ee_states" in obs:
                demo["ee_states"] = _read(obs, "ee_states", obs_where, (6,), T)
            else:  # the same six numbers, stored apart in some files
                demo["ee_states"] = np.concatenate([_read(obs, "ee_pos", obs_where, (3,), T),
                                                    _read(obs, "ee_ori", obs_where, (3,), T)], axis=1)
            for key in IMAGE_KEYS:
                frames = _read(obs, key, obs_where, obs[key].shape[1:] if key in obs else (), T)
                if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
                    raise LiberoFileError(f"{obs_where}/{key}: expected (T, H, W, 3) uint8; got {frames.shape} {frames.dtype}")
                demo[key] = frames
            demos.append(demo)
    return {"task": task, "image_convention": convention, "demos": demos}


# robosuite's OSC_POSE `output_max` in LIBERO's controller config: metres and radians per unit of a delta command.
OSC_POSITION_SCALE, OSC_ROTATION_SCALE = 0.05, 0.5


def osc_goal(ee_pos, ee_rot, command):
    """The goal OSC_POSE (delta mode) sets for a command in [-1, 1]^7: p + 0.05 a_xyz, R(0.5 a_rot) R_ee.
    Torch (..., 3), (..., 3, 3), (..., 7) float64 -> goal position (..., 3), rotation (..., 3, 3)."""
    command = command.clamp(-1, 1)  # robosuite clips to input_max before scaling
    position = ee_pos + OSC_POSITION_SCALE * command[..., :3]
    rotation = se3.axis_angle_to_matrix(OSC_ROTATION_SCALE * command[..., 3:6]) @ ee_rot
    return position, rotation


def ee_columns(ee_states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 6) ee position + axis-angle, (T, 7) LIBERO OSC_POSE delta commands (gripper +1 close) ->
    magic.tcp_pose (T, 7) and magic.ee_target (T, 7): frame t's target is the goal its command set (`osc_goal`)."""
    pos = torch.as_tensor(ee_states[:, :3], dtype=torch.float64)
    R = se3.axis_angle_to_matrix(torch.as_tensor(ee_states[:, 3:6], dtype=torch.float64))
    quat = se3.matrix_to_quaternion(R)
    quat = torch.where(quat[:, :1] < 0, -quat, quat)  # one of q, -q: w >= 0
    tcp_pose = torch.cat([pos, quat], dim=1)
    command = torch.as_tensor(actions, dtype=torch.float64)
    goal_pos, goal_rot = osc_goal(pos, R, command)
    gripper = -command[:, 6:7].clamp(-1, 1)
    target = torch.cat([goal_pos, se3.matrix_to_euler_xyz(goal_rot), gripper], dim=1)
    return tcp_pose.float().numpy(), target.float().numpy()


def convert_libero(files: list[str | Path], output: str | Path, repo_id: str | None = None, fps: int = LIBERO_FPS,
                   use_videos: bool = True, progress: bool = True) -> dict:
    """One LeRobotDataset from LIBERO demo files (one task each, as LIBERO ships them). Staged beside
    `output` and renamed into place; nothing is left behind on failure."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tqdm.auto import tqdm

    output = Path(output)
    if output.exists():
        raise FileExistsError(f"{output} already exists")
    if not files:
        raise ValueError("libero needs at least one demo file (--files='[a.hdf5, ...]')")
    contents = [read_libero_file(p) for p in files]  # every file validated before anything is written
    first = contents[0]["demos"][0]
    vector = lambda n, names: {"dtype": "float32", "shape": (n,), "names": names}  # noqa: E731
    flag = {"dtype": "bool", "shape": (1,), "names": None}
    features = {IMAGE_KEYS[k]: {"dtype": "video" if use_videos else "image", "shape": first[k].shape[1:],
                                "names": ["height", "width", "channel"]} for k in IMAGE_KEYS}
    features.update({"observation.state": vector(8, STATE_NAMES), "action": vector(7, ACTION_NAMES),
                     TCP_POSE: vector(7, ["x", "y", "z", "qw", "qx", "qy", "qz"]),
                     EE_TARGET: vector(7, ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]),
                     NEXT_REWARD: vector(1, None), NEXT_SUCCESS: dict(flag), NEXT_DONE: dict(flag)})
    for c, path in zip(contents, files):
        for i, demo in enumerate(c["demos"]):
            shapes = {k: demo[k].shape[1:] for k in IMAGE_KEYS}
            if shapes != {k: features[IMAGE_KEYS[k]]["shape"] for k in IMAGE_KEYS}:
                raise LiberoFileError(f"{path}:data/demo {i}: image shapes {shapes} differ from the first demo's")
    staging = output.parent / f".{output.name}.converting"
    shutil.rmtree(staging, ignore_errors=True)
    repo_id = repo_id or f"local/{output.name}"
    total = sum(len(c["demos"]) for c in contents)
    bar = tqdm(total=total, desc="libero demos", disable=not progress)
    try:
        dataset = LeRobotDataset.create(repo_id=repo_id, fps=fps, features=features, root=staging,
                                        robot_type="panda", use_videos=use_videos)
        frames = 0
        for c in contents:
            rotate = c["image_convention"] == "opengl"
            for demo in c["demos"]:
                state = np.concatenate([demo["ee_states"], demo["gripper_states"]], axis=1).astype(np.float32)
                tcp_pose, ee_target = ee_columns(state[:, :6], demo["actions"])  # from what the dataset holds
                success = demo["rewards"] > 0
                for t in range(len(state)):
                    frame = {IMAGE_KEYS[k]: np.ascontiguousarray(demo[k][t, ::-1, ::-1] if rotate else demo[k][t])
                             for k in IMAGE_KEYS}
                    frame.update({"observation.state": state[t], "action": demo["actions"][t].astype(np.float32),
                                  TCP_POSE: tcp_pose[t], EE_TARGET: ee_target[t],
                                  NEXT_REWARD: np.array([float(demo["rewards"][t])], dtype=np.float32),
                                  NEXT_SUCCESS: np.array([bool(success[t])]), NEXT_DONE: np.array([bool(demo["dones"][t])]),
                                  "task": c["task"]})
                    dataset.add_frame(frame)
                dataset.save_episode()
                frames += len(state)
                bar.update(1)
        dataset.finalize()
        staging.rename(output)
    finally:
        bar.close()
        shutil.rmtree(staging, ignore_errors=True)
    return {"root": str(output), "episodes": total, "frames": frames, "fps": fps,
            "tasks": [c["task"] for c in contents], "rotated_180": [c["image_convention"] == "opengl" for c in contents]}


def _open_lerobot_libero(root, output, already: tuple[str, ...], already_says: str):
    """Open a LeRobot-format LIBERO dataset for a conversion to `output`: its layout checked, refused when it has
    any of the features `already`; the per-frame magic.tcp_pose and magic.ee_target derived per episode from the
    state and the command (`ee_columns`). Returns (root, output, info, source, state, action, tcp_pose, ee_target)."""
    from lerobot_magic.data.convert_robots import _open

    root, output, info, source = _open(root, output)
    features = info["features"]
    for key, size in (("observation.state", 8), ("action", 7)):
        shape = tuple(features.get(key, {}).get("shape", ()))
        if shape != (size,):
            raise ValueError(f"{root}: {key!r} has shape {shape or 'none'}; LeRobot's LIBERO layout has ({size},)")
    if any(k in features for k in already):
        raise ValueError(f"{root}: already has {' / '.join(map(repr, already))}: {already_says}")
    columns = source.hf_dataset.with_format("numpy")
    state, action = np.stack(columns["observation.state"]), np.stack(columns["action"])
    episode = np.asarray(columns["episode_index"]).reshape(-1)
    tcp_pose = np.zeros((len(state), 7), dtype=np.float32)
    ee_target = np.zeros((len(state), 7), dtype=np.float32)
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        tcp_pose[rows], ee_target[rows] = ee_columns(state[rows, :6], action[rows])
    return root, output, info, source, state, action, tcp_pose, ee_target


def add_magic_columns(root: str | Path, output: str | Path, repo_id: str | None = None,
                      episodes_succeed: bool = True) -> dict:
    """A LeRobot-format LIBERO dataset (HuggingFaceVLA/libero's layout: 8-D state of ee position, axis-angle
    and gripper qpos; 7-D OSC actions) -> the same dataset plus magic.tcp_pose and magic.ee_target, derived
    per episode exactly as `convert_libero` derives them from the hdf5 files; videos copied, not re-encoded.
    A dataset without rewards gets the sparse success reward on each episode's last frame (LIBERO's human
    demos all succeed; `episodes_succeed=False` refuses it instead)."""
    from lerobot_magic.data.convert_robots import _rewrite, _success_rewards

    root, output, info, source, state, _, tcp_pose, ee_target = _open_lerobot_libero(
        root, output, (TCP_POSE, EE_TARGET), "it was converted before")
    vector = {"dtype": "float32", "shape": (7,)}
    add = {TCP_POSE: (tcp_pose, {**vector, "names": ["x", "y", "z", "qw", "qx", "qy", "qz"]}),
           EE_TARGET: (ee_target, {**vector, "names": ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]}),
           **_success_rewards(info, source, root, episodes_succeed)}
    _rewrite(source, output, repo_id or f"local/{output.name}", replace={}, add=add,
             info={"source": str(root), "added": sorted(add)})
    return {"root": str(output), "frames": len(state), "episodes": int(source.meta.total_episodes), "added": sorted(add)}


def to_magic_layout(root: str | Path, output: str | Path, repo_id: str | None = None,
                    episodes_succeed: bool = True) -> dict:
    """A LeRobot-format LIBERO dataset (LeRobot's layout, with or without the magic.* columns) -> the layout MAGIC
    trains on and its LIBERO env executes, as the SO-101 and UR3e conversions make theirs:
        action (7,)                 the pd_ee_pose target: magic.ee_target (the goal each command set, `osc_goal`)
        observation.tcp_pose (7,)   magic.tcp_pose
        osc_action (7,)             the recorded OSC_POSE delta command, kept
    The magic.* columns go (they became these two). Everything else is copied (videos not re-encoded),
    meta/magic_collection.json included, so magic-train and
    magic-finetune find the task (`libero_object/<i>`) there. The target and pose are derived per episode from the
    state and the command (`ee_columns`), whether or not the dataset has magic.* columns."""
    from lerobot_magic.data.convert_robots import _rewrite, _success_rewards
    from lerobot_magic.data.recorder import COLLECTION_INFO
    from lerobot_magic.envs.maniskill import OBS_TCP_POSE

    root, output, info, source, state, action, tcp_pose, ee_target = _open_lerobot_libero(
        root, output, (OBS_TCP_POSE, OSC_ACTION), "it is in MAGIC's layout already")
    features = info["features"]
    vector = {"dtype": "float32", "shape": (7,)}
    _rewrite(source, output, repo_id or f"local/{output.name}",
             replace={"action": (ee_target.astype(np.float32),
                                 {**vector, "names": ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]})},
             add={OBS_TCP_POSE: (tcp_pose.astype(np.float32), {**vector, "names": ["x", "y", "z", "qw", "qx", "qy", "qz"]}),
                  OSC_ACTION: (action.astype(np.float32), {**vector, "names": ACTION_NAMES}),
                  **_success_rewards(info, source, root, episodes_succeed)},
             info={"source": str(root), "layout": "magic", "action": f"{EE_TARGET} (osc_goal of the command)",
                   OBS_TCP_POSE: TCP_POSE, OSC_ACTION: "the recorded OSC_POSE delta command"},
             keep_meta=(COLLECTION_INFO,), remove=tuple(k for k in (TCP_POSE, EE_TARGET) if k in features))
    return {"root": str(output), "frames": len(state), "episodes": int(source.meta.total_episodes)}
