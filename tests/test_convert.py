"""magic-convert maniskill: ManiSkill3's own RecordEpisode files -> the dataset magic-collect writes.

The input files are written by ManiSkill's `RecordEpisode` wrapper around a real PickCube-v1 env
driven by the project's scripted expert, so they have ManiSkill's exact layout; the corrupt copies
below change one thing each.
"""

import json
import os
import shutil
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch

from conftest import RGB_DATASET, STATE_DATASET
from lerobot_magic.data.convert_maniskill import ConversionError, convert_maniskill
from lerobot_magic.data.recorder import read_collection_info
from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env
from lerobot_magic.experts.base import make_expert
from lerobot_magic.segments import canonical_euler
from lerobot_magic.scripts.convert import main as convert_main

TASK = "PickCube-v1"
OBS_KEYS = ("observation.state", "observation.tcp_pose", "observation.environment_state")
# (seed, stop): "short" = 3 steps and no success, "success" = until success has held for 2 steps.
EPISODES = ((7, "short"), (0, "success"), (1, "success"))


def load(root, repo_id):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root)


def assert_same_features(features: dict, obs_mode: str, shipped) -> None:
    """Same keys, dtypes and shapes as the shipped magic-collect dataset, and for the project's own
    features exactly what `dataset_features` declares (names included: the shipped datasets may
    predate a column renaming)."""
    from lerobot_magic.data.recorder import dataset_features

    assert set(features) == set(shipped.features)
    for key, spec in shipped.features.items():
        assert (features[key]["dtype"], tuple(features[key]["shape"])) == (spec["dtype"], tuple(spec["shape"])), key
    cameras = {k.split(".")[-1]: tuple(v["shape"]) for k, v in features.items() if v["dtype"] == "image"}
    for key, spec in dataset_features(obs_mode, cameras, TASK).items():
        assert features[key]["names"] == spec["names"] and tuple(features[key]["shape"]) == spec["shape"], key


def _run_expert(step, env, expert, stop: str, max_steps: int = 100):
    held = 0
    for t in range(max_steps):
        info = step(expert.act(env))
        held = held + 1 if bool(info["success"].item()) else 0
        if (stop == "short" and t == 2) or held > 2:
            return


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A pd_ee_pose / state_dict trajectory file; per traj: the adapter's obs before each action."""
    from mani_skill.utils.wrappers.record import RecordEpisode

    folder = tmp_path_factory.mktemp("maniskill")
    env = RecordEpisode(make_maniskill_env(TASK, "state"), str(folder), trajectory_name="trajectory",
                        save_video=False, source_type="test_expert")
    adapter, expert = ObservationAdapter(env, TASK, "state"), make_expert(TASK)
    live = {}
    for i, (seed, stop) in enumerate(EPISODES):
        obs, _ = env.reset(seed=seed)
        expert.reset()
        frames = []

        def step(action):
            frames.append(adapter(obs_box[0]))
            obs_box[0], _, _, _, info = env.step(action)
            return info

        obs_box = [obs]
        _run_expert(step, env, expert, stop)
        live[f"traj_{i}"] = {k: np.concatenate([f[k] for f in frames]) for k in frames[0]}
    env.close()
    return folder / "trajectory.h5", live


@pytest.fixture(scope="module")
def converted(recorded, tmp_path_factory):
    h5_path, _ = recorded
    root = tmp_path_factory.mktemp("out") / "ms_state"
    summary = convert_maniskill(h5_path, root, "local/ms_state", progress=False)
    return root, summary


def _table(root, repo_id):
    ds = load(root, repo_id)
    return ds, ds.hf_dataset.with_format("numpy")


def test_converted_dataset_matches_magic_collect(recorded, converted):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    h5_path, live = recorded
    root, summary = converted
    assert summary["demos"] == 2 and summary["skipped_unsuccessful"] == 1 and summary["episodes_in_file"] == 3
    ds, table = _table(root, "local/ms_state")
    with h5py.File(h5_path) as h5:
        lengths = {traj: len(h5[traj]["actions"]) for traj in ("traj_1", "traj_2")}
        actions = {traj: h5[traj]["actions"][()] for traj in lengths}
        success = {traj: h5[traj]["success"][()] for traj in lengths}
    assert ds.num_episodes == 2 and len(ds) == summary["frames"] == sum(lengths.values())
    # Exactly magic-collect's features (keys, dtypes, shapes, names), fps and robot type.
    assert_same_features(ds.meta.features, "state", LeRobotDatasetMetadata("local/pickcube_state", root=STATE_DATASET))
    assert ds.fps == 20 and ds.meta.robot_type == "panda"
    assert ds[0]["task"] == load(STATE_DATASET, "local/pickcube_state")[0]["task"]

    episode = np.asarray(table["episode_index"]).reshape(-1)
    seeds = np.asarray(table["episode_seed"]).reshape(-1)
    done = np.asarray(table["next.done"]).reshape(-1)
    next_success = np.asarray(table["next.success"]).reshape(-1)
    reward = np.asarray(table["next.reward"]).reshape(-1)
    json_seeds = {f"traj_{e['episode_id']}": e["episode_seed"] for e in json.loads(h5_path.with_suffix(".json").read_text())["episodes"]}
    for ep, traj in enumerate(("traj_1", "traj_2")):
        rows = np.flatnonzero(episode == ep)
        assert len(rows) == lengths[traj]  # one frame per action; the last observation is dropped
        assert set(seeds[rows]) == {json_seeds[traj]}
        # Frame t holds the observation the env gave *before* action t, and action t itself.
        for key in OBS_KEYS:
            column = np.stack(table[key][rows])
            assert column.dtype == np.float32, key
            np.testing.assert_allclose(column, live[traj][key], atol=1e-6, err_msg=key)
        action = np.stack(table["action"][rows])
        assert action.dtype == np.float32
        # the recorded command, with the roll on its continuous branch (segments.canonical_euler)
        expected = canonical_euler(torch.as_tensor(actions[traj], dtype=torch.float32)).numpy()
        np.testing.assert_array_equal(action, expected)
        np.testing.assert_array_equal(next_success[rows], success[traj])
        np.testing.assert_array_equal(reward[rows], success[traj].astype(np.float32))
        assert done[rows].tolist() == [False] * (len(rows) - 1) + [True]
    frame = ds[0]
    assert frame["observation.state"].dtype == torch.float32 and frame["action"].dtype == torch.float32

    info = read_collection_info(root)
    collect_keys = {"env_id", "control_mode", "obs_mode", "expert", "variant", "variant_seed", "sim_backend", "num_envs",
                    "hold_steps", "max_episode_steps", "frame", "seed_replay", "seeds_tried", "expert_success_rate",
                    "episodes"}  # what magic-collect writes
    assert collect_keys | set(read_collection_info(STATE_DATASET)) <= set(info)
    assert info["env_id"] == TASK and info["control_mode"] == "pd_ee_pose" and info["obs_mode"] == "state"
    assert info["expert"] == "maniskill:test_expert" and info["frame"] == "robot base"
    assert info["source"]["episode_ids"] == [1, 2] and info["source"]["recorded_obs_mode"] == "state_dict"
    assert info["source"]["action_conversion"] is None
    assert info["episodes"] == [{"episode_index": 0, "seed": 0, "success": True}, {"episode_index": 1, "seed": 1, "success": True}]
    assert info["seeds_tried"] == 3 and info["expert_success_rate"] == pytest.approx(2 / 3)


def test_cli_rgb_all_episodes_float64_input(recorded, tmp_path, capsys):
    """--obs=rgb renders the project's cameras from a state-only file; --only_success=false keeps the
    failed first trajectory, --max-episodes 1 stops there; float64 input is stored as float32."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    h5_path, live = recorded
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(h5_path, src / h5_path.name)
    shutil.copy(h5_path.with_suffix(".json"), src / "trajectory.json")
    with h5py.File(src / h5_path.name, "r+") as h5:
        for key in ("traj_0/actions", "traj_0/env_states/articulations/panda", "traj_0/obs/agent/qpos"):
            _replace(h5, key, lambda a: a.astype(np.float64))
        recorded_actions = h5["traj_0/actions"][()]
    root = tmp_path / "ms_rgb"
    convert_main(["maniskill", f"--trajectory={src / h5_path.name}", f"--output={root}", "--repo_id=local/ms_rgb", "--obs=rgb",
                  "--only_success=false", "--max_episodes=1", "--progress=false"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["demos"] == 1 and summary["frames"] == 3
    ds, table = _table(root, "local/ms_rgb")
    assert_same_features(ds.meta.features, "rgb", LeRobotDatasetMetadata("local/pickcube_rgb", root=RGB_DATASET))
    assert ds.num_episodes == 1 and len(ds) == len(live["traj_0"]["observation.state"]) == 3
    assert set(np.asarray(table["episode_seed"]).reshape(-1)) == {7}
    assert not np.asarray(table["next.success"]).any()
    action = np.stack(table["action"])
    assert action.dtype == np.float32
    np.testing.assert_allclose(action, canonical_euler(torch.as_tensor(recorded_actions, dtype=torch.float32)).numpy(), atol=1e-6)
    np.testing.assert_allclose(np.stack(table["observation.state"]), live["traj_0"]["observation.state"], atol=1e-6)
    image = ds[0]["observation.images.base_camera"]
    assert image.shape == (3, 128, 128) and image.dtype == torch.float32 and image.std() > 0.01
    info = read_collection_info(root)
    assert info["obs_mode"] == "rgb" and info["source"]["only_success"] is False and not (root / "images").exists()


def _edit_h5(fn):
    def edit(h5_path: Path, meta: dict):
        with h5py.File(h5_path, "r+") as h5:
            fn(h5)
    return edit


def _edit_json(fn):
    def edit(h5_path: Path, meta: dict):
        fn(meta)
        h5_path.with_suffix(".json").write_text(json.dumps(meta))
    return edit


def _replace(h5, key, fn):
    data = fn(h5[key][()])
    del h5[key]
    h5.create_dataset(key, data=data)


def _nan(index, value=np.nan):
    def fn(a):
        a = a.astype(np.float32)
        a[index] = value
        return a
    return fn


def _set_control_mode(meta):
    meta["env_info"]["env_kwargs"]["control_mode"] = "pd_joint_pos"
    for ep in meta["episodes"]:
        ep["control_mode"] = "pd_joint_pos"


CORRUPTIONS = {
    "missing_dataset": (_edit_h5(lambda h5: h5.__delitem__("traj_1/actions")), ["traj_1", "traj_1/actions"]),
    "missing_group": (_edit_h5(lambda h5: h5.__delitem__("traj_2")), ["traj_2", "missing from the .h5"]),
    "truncated_actions": (_edit_h5(lambda h5: _replace(h5, "traj_1/actions", lambda a: a[:-1])),
                          ["traj_1", "traj_1/actions", "length mismatch"]),
    "obs_length": (_edit_h5(lambda h5: _replace(h5, "traj_1/obs/agent/qpos", lambda a: a[:-2])),
                   ["traj_1", "traj_1/obs/agent/qpos", "length mismatch"]),
    "nan_action": (_edit_h5(lambda h5: _replace(h5, "traj_2/actions", _nan((5, 0)))), ["traj_2", "traj_2/actions", "NaN"]),
    "inf_state": (_edit_h5(lambda h5: _replace(h5, "traj_1/env_states/actors/cube", _nan((4, 1), np.inf))),
                  ["traj_1", "traj_1/env_states/actors/cube", "NaN/inf"]),
    "unknown_env": (_edit_json(lambda m: m["env_info"].update(env_id="PushT-v1")), ["env_info.env_id", "PushT-v1"]),
    "no_json": (lambda h5_path, meta: h5_path.with_suffix(".json").unlink(), ["trajectory.json", "not found"]),
    "control_mode_mismatch": (_edit_json(lambda m: m["episodes"][2].update(control_mode="pd_joint_pos")),
                              ["traj_2", "control mode mismatch", "pd_joint_pos"]),
    "not_pd_ee_pose": (_edit_json(_set_control_mode), ["pd_joint_pos", "--replay_control_mode=true"]),
    # Caught only after traj_1 was written: the restored state disagrees with the recorded tcp_pose.
    "state_mismatch": (_edit_h5(lambda h5: _replace(h5, "traj_2/obs/extra/tcp_pose", lambda a: a + 0.05)),
                       ["traj_2", "traj_2/obs/extra/tcp_pose", "env_states[0]"]),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_malformed_input_is_a_clear_error_and_leaves_nothing(recorded, tmp_path, name):
    h5_path, _ = recorded
    corrupt, fragments = CORRUPTIONS[name]
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(h5_path, src / h5_path.name)
    shutil.copy(h5_path.with_suffix(".json"), src / "trajectory.json")
    corrupt(src / h5_path.name, json.loads(h5_path.with_suffix(".json").read_text()))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as err:
        convert_main(["maniskill", f"--trajectory={src / h5_path.name}", f"--output={out / 'ds'}", "--repo_id=local/bad",
                      "--progress=false"])
    message = str(err.value)
    assert message.startswith("magic-convert: ")
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert not (out / "ds").exists()
    assert not out.exists() or list(out.iterdir()) == [], "no temporary folder may be left behind"


def test_existing_output_is_refused(recorded, tmp_path):
    h5_path, _ = recorded
    (tmp_path / "taken").mkdir()
    with pytest.raises(SystemExit, match="already exists"):
        convert_main(["maniskill", f"--trajectory={h5_path}", f"--output={tmp_path / 'taken'}", "--repo_id=local/x"])
    with pytest.raises(ConversionError, match="trajectory file not found"):
        convert_maniskill(tmp_path / "nope.h5", tmp_path / "fresh", "local/x")


@pytest.fixture(scope="module")
def joint_pos_file(tmp_path_factory):
    """A pd_joint_pos trajectory: the expert drives a pd_ee_pose twin env and the recorded env gets
    the joint targets the twin's IK computed, in lock-step (same seed, so the same motion)."""
    from mani_skill.utils.wrappers.record import RecordEpisode

    folder = tmp_path_factory.mktemp("maniskill_jp")
    twin = make_maniskill_env(TASK, "state")
    env = RecordEpisode(gym.make(TASK, obs_mode="state", control_mode="pd_joint_pos", sim_backend="physx_cpu",
                                 max_episode_steps=100), str(folder), trajectory_name="trajectory", save_video=False)
    expert = make_expert(TASK)
    twin.reset(seed=0)
    env.reset(seed=0)
    expert.reset()
    commanded = []

    def step(action):
        twin.step(action)
        commanded.append(action[0].numpy())
        target = twin.unwrapped.agent.controller.controllers["arm"]._target_qpos[0].float()
        return env.step(torch.cat([target, action[0, 6:]]))[4]

    _run_expert(step, twin, expert, "success")
    twin.close()
    env.close()
    return folder / "trajectory.h5", np.stack(commanded)


def test_joint_pos_file_is_converted_with_maniskill_replay(joint_pos_file, tmp_path):
    h5_path, commanded = joint_pos_file
    before = sorted(os.listdir(h5_path.parent))
    with pytest.raises(SystemExit, match="--replay_control_mode=true"):
        convert_main(["maniskill", f"--trajectory={h5_path}", f"--output={tmp_path / 'no'}", "--repo_id=local/jp"])
    assert not (tmp_path / "no").exists()
    # The same file with a json that claims pd_ee_pose: its 8-wide joint actions give it away.
    lie = tmp_path / "lie"
    lie.mkdir()
    shutil.copy(h5_path, lie / h5_path.name)
    meta = json.loads(h5_path.with_suffix(".json").read_text())
    meta["env_info"]["env_kwargs"]["control_mode"] = meta["episodes"][0]["control_mode"] = "pd_ee_pose"
    (lie / "trajectory.json").write_text(json.dumps(meta))
    with pytest.raises(SystemExit, match="traj_0: control mode mismatch: traj_0/actions has 8 columns"):
        convert_main(["maniskill", f"--trajectory={lie / h5_path.name}", f"--output={tmp_path / 'no'}", "--repo_id=local/jp"])
    assert not (tmp_path / "no").exists()

    root = tmp_path / "ms_jp"
    convert_main(["maniskill", f"--trajectory={h5_path}", f"--output={root}", "--repo_id=local/jp",
                  "--replay_control_mode=true", "--progress=false"])
    assert sorted(os.listdir(h5_path.parent)) == before, "the replay must not write next to the input"
    ds, table = _table(root, "local/jp")
    assert ds.num_episodes == 1 and len(ds) == len(commanded)
    action = np.stack(table["action"])
    assert action.dtype == np.float32 and action.shape == commanded.shape
    # The replayed pd_ee_pose targets are the poses the joint targets reach: the expert's targets.
    np.testing.assert_allclose(action[:, :3], commanded[:, :3], atol=5e-3)
    np.testing.assert_array_equal(action[:, 6], commanded[:, 6])
    info = read_collection_info(root)
    assert info["control_mode"] == "pd_ee_pose" and info["source"]["recorded_control_mode"] == "pd_joint_pos"
    assert "replay_trajectory" in info["source"]["action_conversion"]
    assert info["source"]["trajectory"] == str(h5_path.resolve()) and info["max_episode_steps"] == 100
