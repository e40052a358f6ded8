"""ManiSkill3 demonstration files (RecordEpisode's `.h5` + sibling `.json`) -> LeRobotDataset v3.

The result has exactly the features, keys, frames and metadata sidecar that `magic-collect` writes
(`dataset_features`, `DemoRecorder`), so a converted dataset and a collected one are interchangeable.

How a trajectory `traj_<i>` becomes an episode:

* its L actions become L frames; frame t holds the observation *before* action t (ManiSkill stores
  L+1 observations / env states, the last one, after the final action, is dropped), the action, and
  `next.success` (the recorded `success[t]`), `next.reward` (1.0 at success, as magic-collect
  writes it; ManiSkill's own `rewards` are not carried over) and `next.done` (last frame);
* observations are never copied from the file: each recorded `env_states[t]` is restored into a
  `make_maniskill_env(task, obs_mode)` env and read through `ObservationAdapter`, so keys, base
  frame and units are this project's whatever obs mode the file was recorded in (and `--obs rgb`
  renders the project's cameras even from a state-only file). Where the file does hold
  observations (qpos, qvel, tcp_pose, task extras) the restored ones are checked against them, so a
  file recorded with a different robot / scene is refused instead of written;
* the action must be a `pd_ee_pose` target. A file in another control mode is refused unless
  `replay_control_mode=True`, which first runs ManiSkill's own replay tool
  (`mani_skill.trajectory.replay_trajectory -c pd_ee_pose`, from pd_joint_pos only) into a
  temporary folder and converts its output. The tool re-simulates each episode on the CPU sim from
  its seed, stepping a pd_ee_pose env towards the pose the original joint targets reach (forward
  kinematics through SAPIEN's pinocchio model; it needs no mplib, so it runs beside numpy 2 and
  LeRobot), so states, success and actions then come from that replay;
* each episode is `reset(seed=episode_seed)` before its states are restored (scene geometry that a
  task randomises at reconfiguration follows the seed); `episode_seed` comes from the json; floats
  are stored as float32.

Every malformed input raises `ConversionError` naming the file, the trajectory and the key, and
all checks that need no simulator run before the (slow) env start. The dataset is written through
`DemoRecorder`, so an error at any point leaves nothing at the output root.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from lerobot_magic.envs.maniskill import (
    ACTION,
    CONTROL_MODE,
    OBS_IMAGES_PREFIX,
    TASKS,
    ObservationAdapter,
    ensure_vulkan_icd,
    make_maniskill_env,
    state_dense_reward,
    task_spec,
)

# ManiSkill's replay tool can reach pd_ee_pose only from these control modes
# (`action_conversion.from_pd_joint_delta_pos` targets pd_joint_pos only).
REPLAYABLE_CONTROL_MODES = ("pd_joint_pos",)
# Restored observations must match recorded ones this closely (both float32 from the same state).
STATE_CHECK_ATOL = 1e-4
_KNOWN_CONTROL_MODES = (
    "pd_joint_pos", "pd_joint_delta_pos", "pd_joint_target_delta_pos", "pd_joint_vel", "pd_joint_pos_vel",
    "pd_joint_delta_pos_vel", "pd_ee_pose", "pd_ee_delta_pose", "pd_ee_delta_pos", "pd_ee_target_delta_pos",
    "pd_ee_target_delta_pose",
)


class ConversionError(ValueError):
    """A ManiSkill trajectory file that cannot be converted; the message names file, trajectory and key."""


@dataclass
class _Episode:
    traj: str  # "traj_<episode_id>"
    episode_id: int
    seed: int
    reset_options: dict | None
    actions: np.ndarray  # (L, A) float32
    success: np.ndarray  # (L,) bool
    env_states: dict  # nested dict of (L+1, D) float32 arrays
    recorded_obs: dict[str, np.ndarray]  # "agent/qpos" / "extra/tcp_pose" / "flat" -> (L+1, D) float32

    @property
    def length(self) -> int:
        return len(self.actions)


def sibling_json(trajectory: str | Path) -> Path:
    """ManiSkill keeps a trajectory's metadata next to it: foo.h5 -> foo.json."""
    return Path(trajectory).with_suffix(".json")


def convert_maniskill(
    trajectory: str | Path,
    output: str | Path,
    repo_id: str,
    obs_mode: str = "state",
    only_success: bool = True,
    max_episodes: int | None = None,
    replay_control_mode: bool = False,
    progress: bool = True,
) -> dict:
    """Convert a ManiSkill RecordEpisode file into a LeRobotDataset at `output` (must not exist).

    only_success: keep only trajectories whose recorded `success` is true at their last step.
    max_episodes: stop after this many episodes are kept (in the json's episode order).
    replay_control_mode: convert a non-pd_ee_pose file with ManiSkill's replay tool first.
    Returns a summary: demos, frames, episodes in the file, skipped ones, seconds, root.
    """
    started = time.time()
    trajectory = Path(trajectory)
    root = Path(output)
    if root.exists():
        raise FileExistsError(
            f"Output dataset root {str(root.resolve())!r} already exists; LeRobotDataset.create needs a fresh folder."
        )
    if obs_mode not in ("state", "rgb"):
        raise ValueError(f"obs_mode must be 'state' or 'rgb'; got {obs_mode!r}")
    if max_episodes is not None and max_episodes < 1:
        raise ValueError(f"max_episodes must be >= 1; got {max_episodes}")
    if not trajectory.is_file():
        raise ConversionError(f"{trajectory}: trajectory file not found")
    meta = _read_json(trajectory)
    control_mode = meta["control_mode"]

    if control_mode != CONTROL_MODE:
        if not replay_control_mode:
            raise ConversionError(
                f"{trajectory}: recorded in control mode {control_mode!r} (json env_info.env_kwargs.control_mode), "
                f"but this project's action is a {CONTROL_MODE} target. Pass --replay_control_mode=true to convert the "
                f"actions with ManiSkill's replay tool first (supports {', '.join(REPLAYABLE_CONTROL_MODES)})."
            )
        if control_mode not in REPLAYABLE_CONTROL_MODES:
            raise ConversionError(
                f"{trajectory}: control mode {control_mode!r} cannot be converted to {CONTROL_MODE}: ManiSkill's "
                f"replay tool converts to {CONTROL_MODE} only from {', '.join(REPLAYABLE_CONTROL_MODES)}"
            )
        # Validate the original first so a broken file gets its own, precise error. Without
        # --only_success the first max_episodes replays are all kept, so only those are replayed.
        count = None if only_success else max_episodes
        with _open_h5(trajectory) as h5:
            _select_episodes(trajectory, h5, meta, only_success=False, max_episodes=count, action_dim=None)
        with tempfile.TemporaryDirectory(prefix="magic-convert-replay-") as tmp:
            replayed = _replay_to_ee_pose(trajectory, meta, Path(tmp), count=count)
            replayed_meta = _read_json(replayed)
            replayed_meta["max_episode_steps"] = meta["max_episode_steps"]  # the tool's env uses the task default
            try:
                summary = _convert_checked(
                    replayed, replayed_meta, root, repo_id, obs_mode, only_success, max_episodes, progress,
                    source_overrides=dict(
                        trajectory=str(trajectory.resolve()),
                        recorded_control_mode=control_mode,
                        recorded_obs_mode=meta["obs_mode"],
                        source_type=meta["source_type"],
                        source_desc=meta["source_desc"],
                        episodes_in_file=meta["num_episodes"],
                        action_conversion=f"mani_skill.trajectory.replay_trajectory {control_mode} -> {CONTROL_MODE}",
                    ),
                    # The tool replays the json's episodes in order and numbers its output 0, 1, ...
                    original_ids=[record["episode_id"] for record in meta["episodes"]],
                )
            except ConversionError as err:
                raise ConversionError(
                    f"{trajectory}: after converting it to {CONTROL_MODE} with ManiSkill's replay tool "
                    f"(trajectory numbers are the replay's, 0, 1, ... in the json's episode order): {err}"
                ) from err
        summary["episodes_in_file"] = meta["num_episodes"]
    else:
        summary = _convert_checked(trajectory, meta, root, repo_id, obs_mode, only_success, max_episodes, progress)
    summary["seconds"] = time.time() - started
    return summary


def _convert_checked(
    trajectory: Path,
    meta: dict,
    root: Path,
    repo_id: str,
    obs_mode: str,
    only_success: bool,
    max_episodes: int | None,
    progress: bool,
    source_overrides: dict | None = None,
    original_ids: list[int] | None = None,
) -> dict:
    """Convert a pd_ee_pose file: validate everything readable, then restore states and write."""
    from tqdm import tqdm

    from lerobot_magic.data.recorder import (
        NEXT_DONE,
        NEXT_REWARD,
        NEXT_SUCCESS,
        DemoRecorder,
        dataset_features,
    )

    task = meta["env_id"]
    spec = task_spec(task)
    action_dim = dataset_features("state", task=task)[ACTION]["shape"][0]
    with _open_h5(trajectory) as h5:
        episodes, skipped = _select_episodes(trajectory, h5, meta, only_success, max_episodes, action_dim)
    if not episodes:
        raise ConversionError(
            f"{trajectory}: none of its {meta['num_episodes']} trajectories ends in success "
            "(recorded `success` at the last step); pass --only_success=false to convert them anyway"
        )

    source = dict(
        format="ManiSkill RecordEpisode .h5 + .json",
        trajectory=str(trajectory.resolve()),
        recorded_control_mode=meta["control_mode"],
        recorded_obs_mode=meta["obs_mode"],
        source_type=meta["source_type"],
        source_desc=meta["source_desc"],
        action_conversion=None,
        episodes_in_file=meta["num_episodes"],
        episode_ids=[original_ids[ep.episode_id] if original_ids else ep.episode_id for ep in episodes],
        skipped_unsuccessful=skipped,
        only_success=only_success,
        observations="env_states restored into make_maniskill_env and read through ObservationAdapter",
    )
    source.update(source_overrides or {})
    num_envs = int(meta["env_kwargs"].get("num_envs") or 1)
    examined = len(episodes) + skipped
    successes = sum(bool(ep.success[-1]) for ep in episodes)
    # magic-collect's keys, filled in for a recording this project did not make, plus `source`.
    extra_info = {
        "env_id": task,
        "control_mode": CONTROL_MODE,
        "obs_mode": obs_mode,
        "expert": f"maniskill:{source['source_type']}" if source["source_type"] else "maniskill_demo",
        "variant": None,  # not one of this project's teacher variants
        "variant_seed": None,
        "sim_backend": meta["env_kwargs"].get("sim_backend") or "physx_cpu",
        "num_envs": num_envs,
        "hold_steps": None,  # the recording decided where episodes end
        "max_episode_steps": meta["max_episode_steps"],
        "frame": "robot base",
        "seed_replay": "gym reset(seed=episode_seed)" if num_envs == 1 else f"batch reset(seed=list) of {num_envs}",
        "seeds_tried": examined,  # trajectories of the file looked at
        "expert_success_rate": successes / max(examined, 1),
        "episodes": [
            {"episode_index": i, "seed": ep.seed, "success": bool(ep.success[-1])} for i, ep in enumerate(episodes)
        ],
        "source": source,
    }

    env = make_maniskill_env(task, obs_mode)
    adapter = ObservationAdapter(env, task, obs_mode)
    frames_written = 0
    try:
        obs, _ = env.reset(seed=episodes[0].seed)
        camera_shapes = {
            key[len(OBS_IMAGES_PREFIX):]: shape
            for key, shape in adapter.feature_shapes(obs).items()
            if key.startswith(OBS_IMAGES_PREFIX)
        }
        features = dataset_features(obs_mode, camera_shapes, task)
        with DemoRecorder(root, repo_id, features, spec.description, extra_info=extra_info) as recorder:
            for ep in tqdm(episodes, desc=f"{trajectory.name} -> {task} {obs_mode}", unit="episode", disable=not progress):
                episode = _restore_episode(trajectory, env, adapter, ep)
                success = ep.success.reshape(-1, 1)
                done = np.zeros((ep.length, 1), dtype=bool)
                done[-1] = True
                episode.update({
                    ACTION: ep.actions,
                    NEXT_SUCCESS: success,
                    NEXT_REWARD: success.astype(np.float32),
                    NEXT_DONE: done,
                })
                recorder.add_episode(episode, ep.seed)
                frames_written += ep.length
    finally:
        env.close()
    return {
        "demos": len(episodes),
        "frames": frames_written,
        "episodes_in_file": meta["num_episodes"],
        "skipped_unsuccessful": skipped,
        "replayed": source["action_conversion"] is not None,
        "root": str(root.resolve()),
    }


# ----------------------------------------------------------------------------- reading and checks


def _open_h5(trajectory: Path) -> h5py.File:
    try:
        return h5py.File(trajectory, "r")
    except OSError as err:
        raise ConversionError(f"{trajectory}: not a readable HDF5 file ({err})") from err


def _read_json(trajectory: Path) -> dict:
    """The sibling json's facts, checked: env id in TASKS, one control mode, per-episode records."""
    path = sibling_json(trajectory)
    if not path.is_file():
        raise ConversionError(
            f"{trajectory}: sibling metadata {path.name} not found; ManiSkill's RecordEpisode writes env id, "
            "control mode and seeds there, next to the .h5"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ConversionError(f"{path}: not valid JSON ({err})") from err

    def need(obj, key, where):
        if not isinstance(obj, dict) or key not in obj:
            raise ConversionError(f"{path}: missing key {where}")
        return obj[key]

    env_info = need(data, "env_info", "env_info")
    env_id = need(env_info, "env_id", "env_info.env_id")
    if env_id not in TASKS:
        raise ConversionError(
            f"{path}: unknown env id {env_id!r} (env_info.env_id); supported: {sorted(TASKS)}"
        )
    env_kwargs = env_info.get("env_kwargs") or {}
    episodes = need(data, "episodes", "episodes")
    if not isinstance(episodes, list) or not episodes:
        raise ConversionError(f"{path}: 'episodes' lists no trajectory")
    modes = {}
    for i, ep in enumerate(episodes):
        episode_id = need(ep, "episode_id", f"episodes[{i}].episode_id")
        modes[f"traj_{episode_id}"] = need(ep, "control_mode", f"episodes[{i}].control_mode (traj_{episode_id})")
    control_mode = env_kwargs.get("control_mode")
    if control_mode is None:
        distinct = sorted(set(modes.values()))
        if len(distinct) != 1:
            raise ConversionError(f"{path}: episodes use several control modes {distinct}")
        control_mode = distinct[0]
    for traj, mode in modes.items():
        if mode != control_mode:
            raise ConversionError(
                f"{path}: control mode mismatch: {traj} (episodes[].control_mode) is {mode!r} but "
                f"env_info.env_kwargs.control_mode is {control_mode!r}"
            )
    # ManiSkill names converted files <name>.<obs_mode>.<control_mode>.<sim_backend>.h5.
    named = [part for part in trajectory.name.split(".") if part in _KNOWN_CONTROL_MODES]
    if named and named[-1] != control_mode:
        raise ConversionError(
            f"{trajectory}: control mode mismatch: the file name says {named[-1]!r} but the json "
            f"(env_info.env_kwargs.control_mode) says {control_mode!r}"
        )
    return {
        "path": path,
        "env_id": env_id,
        "control_mode": control_mode,
        "obs_mode": env_kwargs.get("obs_mode"),
        "env_kwargs": env_kwargs,
        "max_episode_steps": env_info.get("max_episode_steps"),
        "episodes": episodes,
        "num_episodes": len(episodes),
        "source_type": data.get("source_type"),
        "source_desc": data.get("source_desc"),
    }


def _select_episodes(
    trajectory: Path, h5: h5py.File, meta: dict, only_success: bool, max_episodes: int | None, action_dim: int | None
) -> tuple[list[_Episode], int]:
    """Read and check the json's episodes in order until `max_episodes` are kept."""
    kept: list[_Episode] = []
    skipped = 0
    for record in meta["episodes"]:
        if max_episodes is not None and len(kept) >= max_episodes:
            break
        episode = _read_episode(trajectory, h5, record, meta, action_dim)
        if only_success and not bool(episode.success[-1]):
            skipped += 1
            continue
        kept.append(episode)
    return kept, skipped


def _read_episode(trajectory: Path, h5: h5py.File, record: dict, meta: dict, action_dim: int | None) -> _Episode:
    episode_id = record["episode_id"]
    traj = f"traj_{episode_id}"
    where = f"{trajectory}: {traj}"
    if traj not in h5:
        raise ConversionError(f"{where} is listed in {meta['path'].name} (episodes[].episode_id) but missing from the .h5")
    group = h5[traj]

    def dataset(key: str) -> h5py.Dataset:
        if key not in group or not isinstance(group[key], h5py.Dataset):
            raise ConversionError(f"{where}: missing dataset {traj}/{key}")
        return group[key]

    actions = _finite(dataset("actions")[()], f"{traj}/actions", where)
    if actions.ndim != 2 or len(actions) == 0:
        raise ConversionError(f"{where}: {traj}/actions must be a non-empty (L, action_dim) array; has shape {actions.shape}")
    L = len(actions)
    if action_dim is not None and actions.shape[1] != action_dim:
        raise ConversionError(
            f"{where}: control mode mismatch: {traj}/actions has {actions.shape[1]} columns but the json's control "
            f"mode {meta['control_mode']!r} takes {action_dim}"
        )
    elapsed = record.get("elapsed_steps")
    if elapsed is not None and int(elapsed) != L:
        raise ConversionError(
            f"{where}: length mismatch: {traj}/actions has {L} rows but the json's elapsed_steps is {elapsed}"
        )
    success = dataset("success")[()]
    if success.shape != (L,):
        raise ConversionError(
            f"{where}: length mismatch: {traj}/success has shape {success.shape} but {traj}/actions has {L} rows"
        )
    if "env_states" not in group or not isinstance(group["env_states"], h5py.Group):
        raise ConversionError(
            f"{where}: missing group {traj}/env_states (recorded with record_env_state=False?); the converter "
            "restores each state to read the observation"
        )
    env_states = _read_tree(group["env_states"], f"{traj}/env_states", L + 1, where, check_finite=True)
    if not env_states:
        raise ConversionError(f"{where}: {traj}/env_states holds no data")

    recorded_obs: dict[str, np.ndarray] = {}
    if "obs" in group:
        obs = group["obs"]
        if isinstance(obs, h5py.Dataset):  # obs_mode "state": one flat vector, agent (qpos, qvel) first
            recorded_obs["flat"] = _rows(obs, f"{traj}/obs", L + 1, where, check_finite=True)
        else:
            _check_lengths(obs, f"{traj}/obs", L + 1, where)  # images are only length-checked, never read
            for part in ("agent", "extra"):
                if part in obs and isinstance(obs[part], h5py.Group):
                    for key, item in obs[part].items():
                        if isinstance(item, h5py.Dataset) and np.issubdtype(item.dtype, np.floating):
                            recorded_obs[f"{part}/{key}"] = _rows(item, f"{traj}/obs/{part}/{key}", L + 1, where, True)
            if "state" in obs and isinstance(obs["state"], h5py.Dataset):  # e.g. rgb+state
                recorded_obs["flat"] = _rows(obs["state"], f"{traj}/obs/state", L + 1, where, check_finite=True)

    seed = record.get("episode_seed")
    if isinstance(seed, list) and len(seed) == 1:
        seed = seed[0]
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConversionError(f"{where}: the json's episode_seed must be an integer; got {seed!r}")
    reset_kwargs = record.get("reset_kwargs") or {}
    reset_seed = reset_kwargs.get("seed")
    if isinstance(reset_seed, list) and len(reset_seed) == 1:
        reset_seed = reset_seed[0]
    if reset_seed is not None and reset_seed != seed:
        raise ConversionError(f"{where}: the json's reset_kwargs.seed {reset_seed!r} differs from episode_seed {seed!r}")
    options = reset_kwargs.get("options")
    if isinstance(options, dict):
        options = {k: v for k, v in options.items() if k != "env_idx"} or None
    else:
        options = None
    return _Episode(traj, int(episode_id), int(seed), options, actions.astype(np.float32), success.astype(bool),
                    env_states, recorded_obs)


def _finite(array: np.ndarray, key: str, where: str) -> np.ndarray:
    if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
        bad = np.argwhere(~np.isfinite(array))[0]
        raise ConversionError(f"{where}: {key} contains NaN/inf (first at index {tuple(int(i) for i in bad)})")
    if np.issubdtype(array.dtype, np.floating):
        return array.astype(np.float32)
    return array


def _rows(item: h5py.Dataset, key: str, rows: int, where: str, check_finite: bool) -> np.ndarray:
    if item.shape[:1] != (rows,):
        raise ConversionError(
            f"{where}: length mismatch: {key} has {item.shape[0] if item.shape else 0} rows but {rows} are needed "
            f"(ManiSkill stores L+1 observations / states for L = {rows - 1} actions)"
        )
    array = item[()]
    array = _finite(array, key, where) if check_finite else array
    return array.reshape(rows, -1)


def _read_tree(group: h5py.Group, key: str, rows: int, where: str, check_finite: bool) -> dict:
    out = {}
    for name, item in group.items():
        if isinstance(item, h5py.Group):
            out[name] = _read_tree(item, f"{key}/{name}", rows, where, check_finite)
        else:
            out[name] = _rows(item, f"{key}/{name}", rows, where, check_finite).astype(np.float32)
    return out


def _check_lengths(group: h5py.Group, key: str, rows: int, where: str) -> None:
    for name, item in group.items():
        if name == "sensor_param":  # camera matrices: per step too, but not used
            continue
        if isinstance(item, h5py.Group):
            _check_lengths(item, f"{key}/{name}", rows, where)
        elif item.shape[:1] != (rows,):
            raise ConversionError(
                f"{where}: length mismatch: {key}/{name} has {item.shape[0] if item.shape else 0} rows but "
                f"{rows} are needed (L+1 observations for L = {rows - 1} actions)"
            )


# ----------------------------------------------------------------------------- restoring


def _index_tree(tree: dict, t: int) -> dict:
    return {k: _index_tree(v, t) if isinstance(v, dict) else v[t] for k, v in tree.items()}


def _tree_keys(tree: dict, prefix: str = "") -> set[str]:
    keys = set()
    for k, v in tree.items():
        keys |= _tree_keys(v, f"{prefix}{k}/") if isinstance(v, dict) else {prefix + k}
    return keys


def _tree_length(tree: dict) -> int:
    leaf = next(iter(tree.values()))
    return _tree_length(leaf) if isinstance(leaf, dict) else len(leaf)


def _dense_reward(base) -> np.ndarray:
    return state_dense_reward(base, base.get_info())[:1].cpu().numpy()


def _restore_episode(trajectory: Path, env, adapter: ObservationAdapter, ep: _Episode) -> dict[str, np.ndarray]:
    """Observation arrays (L, ...) for frames 0..L-1, read from the restored env states, and each frame's
    next.dense_reward from the state after it (ManiSkill records L + 1 states; with L, the last repeats)."""
    from lerobot_magic.data.recorder import NEXT_DENSE_REWARD

    where = f"{trajectory}: {ep.traj}"
    base = env.unwrapped
    env.reset(seed=ep.seed, options=ep.reset_options)
    expected = _tree_keys(base.get_state_dict())
    recorded = _tree_keys(ep.env_states)
    if expected != recorded:
        raise ConversionError(
            f"{where}: {ep.traj}/env_states does not fit {base.spec.id if base.spec else 'the env'}: "
            f"missing {sorted(expected - recorded)}, unexpected {sorted(recorded - expected)}"
        )
    steps: list[dict[str, np.ndarray]] = []
    potentials: list[np.ndarray] = []
    for t in range(ep.length):
        try:
            base.set_state_dict(_index_tree(ep.env_states, t))
        except Exception as err:  # shapes that do not fit the scene
            raise ConversionError(f"{where}: cannot restore {ep.traj}/env_states[{t}]: {err}") from err
        obs = base.get_obs()
        _check_recorded_obs(where, ep, t, obs)
        steps.append({k: v[0] for k, v in adapter(obs).items()})
        potentials.append(_dense_reward(base))
    if _tree_length(ep.env_states) > ep.length:
        base.set_state_dict(_index_tree(ep.env_states, ep.length))
        potentials.append(_dense_reward(base))
    else:
        potentials.append(potentials[-1])
    episode = {key: np.stack([s[key] for s in steps]) for key in steps[0]}
    episode[NEXT_DENSE_REWARD] = np.stack(potentials[1:]).astype(np.float32)
    return episode


def _check_recorded_obs(where: str, ep: _Episode, t: int, obs: dict) -> None:
    """The restored env's (world-frame) state observations must equal the file's recorded ones."""
    if not ep.recorded_obs:
        return
    live = {}
    for part in ("agent", "extra"):
        for key, value in (obs.get(part) or {}).items():
            if hasattr(value, "shape") and value.dtype.is_floating_point:
                live[f"{part}/{key}"] = value[0].reshape(-1).cpu().numpy()
    comparisons = [(f"obs/{k}", v[t], live[k]) for k, v in ep.recorded_obs.items() if k != "flat" and k in live]
    if "flat" in ep.recorded_obs and "agent/qpos" in live and "agent/qvel" in live:
        proprio = np.concatenate([live["agent/qpos"], live["agent/qvel"]])
        flat = ep.recorded_obs["flat"][t]
        if len(flat) >= len(proprio):
            comparisons.append(("obs (qpos, qvel entries)", flat[: len(proprio)], proprio))
    for key, recorded, restored in comparisons:
        if recorded.shape != restored.shape:
            raise ConversionError(
                f"{where}: {ep.traj}/{key} has width {recorded.shape[-1]} but the restored env gives {restored.shape[-1]}; "
                "the file was recorded with a different robot or scene"
            )
        diff = float(np.abs(recorded - restored).max())
        if diff > STATE_CHECK_ATOL:
            raise ConversionError(
                f"{where}: restoring {ep.traj}/env_states[{t}] does not reproduce the recorded {ep.traj}/{key} "
                f"(max abs difference {diff:.3g} > {STATE_CHECK_ATOL}); the file was recorded with a different "
                "env configuration, or its states and observations disagree"
            )


# ----------------------------------------------------------------------------- control-mode replay


def _replay_to_ee_pose(trajectory: Path, meta: dict, workdir: Path, count: int | None) -> Path:
    """Run ManiSkill's replay tool (pd_joint_pos -> pd_ee_pose) on a linked copy in `workdir`.

    The tool writes next to its input, so the input is symlinked into `workdir` and the source folder
    is never touched. `allow_failure=True` keeps every replayed episode (with its own `success`), so
    `--only_success` filters on how the *converted* actions did. It replays on the CPU sim, one env.
    """
    ensure_vulkan_icd()
    try:
        from mani_skill.trajectory import replay_trajectory
    except Exception as err:  # e.g. a missing optional dependency of the tool
        raise ConversionError(
            f"{trajectory}: --replay_control_mode needs ManiSkill's replay tool "
            f"(mani_skill.trajectory.replay_trajectory), which cannot be imported here: {err!r}"
        ) from err
    linked = workdir / "trajectory.h5"
    os.symlink(trajectory.resolve(), linked)
    os.symlink(meta["path"].resolve(), workdir / "trajectory.json")
    args = replay_trajectory.Args(
        traj_path=str(linked),
        sim_backend="physx_cpu",
        obs_mode="state_dict",  # cheap; observations are re-read from the states anyway
        target_control_mode=CONTROL_MODE,
        save_traj=True,
        allow_failure=True,
        count=count,
        num_envs=1,
        render_mode="rgb_array",
    )
    try:
        replay_trajectory.main(args)
    except Exception as err:
        raise ConversionError(
            f"{trajectory}: ManiSkill's replay tool failed converting {meta['control_mode']} -> {CONTROL_MODE}: {err!r}"
        ) from err
    out = sorted(p for p in workdir.glob(f"trajectory.*.{CONTROL_MODE}.*.h5"))
    if len(out) != 1:
        raise ConversionError(f"{trajectory}: ManiSkill's replay tool wrote no {CONTROL_MODE} trajectory ({sorted(os.listdir(workdir))})")
    return out[0]
