"""Scripted LIBERO-Object demos (clean and noisy_high) recorded from LeRobot's `libero` env into LeRobot's LIBERO
layout plus MAGIC's columns (lerobot_magic/data/collect_libero.py). About 40 s: two env builds, three episodes."""

import json

import numpy as np
import pytest
import torch

from lerobot_magic.data.convert_libero import EE_TARGET, TCP_POSE, ee_columns
from lerobot_magic.experts.variants import VARIANTS

STATE, ENV_STATE, ACTION = "observation.state", "observation.environment_state", "action"
VECTORS = {STATE: 8, ENV_STATE: 10, ACTION: 7, TCP_POSE: 7, EE_TARGET: 7, "next.reward": 1}
FLAGS = ("next.success", "next.done")


def _as_json(value):
    return json.loads(json.dumps(value))  # tuples become lists


def _episodes(root, repo_id):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root)
    columns = dataset.hf_dataset.with_format("numpy")
    arrays = {k: np.stack(columns[k]) for k in (*VECTORS, *FLAGS)}
    index = np.asarray(columns["episode_index"]).reshape(-1)
    return dataset, [{k: v[index == e] for k, v in arrays.items()} for e in np.unique(index)]


def test_the_state_is_libero_s_ee_states_and_gripper_states():
    """observation.state, computed by LeRobot's own preprocess_observation + LiberoProcessorStep (what a policy sees
    under lerobot-eval), is LIBERO's hdf5 definition that convert_libero reads: eef_pos, robosuite's
    quat2axisangle(eef_quat) (LIBERO's create_dataset.py), gripper qpos. Quaternions include w < 0 (angles > pi)
    and LIBERO's top-down grasp (angle near pi)."""
    pytest.importorskip("robosuite")
    from robosuite.utils import transform_utils

    from lerobot_magic.envs.libero import agent_state

    rng = np.random.default_rng(0)
    quats = rng.standard_normal((50, 4))
    quats[:5] = [[1.0, 0.0, 0.0, 1e-3], [0.0, 1.0, 0.0, -2e-3], [0.7, 0.7, 0.0, 0.05], [0, 0, 1, 0.3], [0, 0, 1, -0.3]]
    for quat in quats / np.linalg.norm(quats, axis=1, keepdims=True):
        pos, qpos = rng.normal(0, 0.3, 3), rng.uniform(-0.04, 0.04, 2)
        obs = {"robot_state": {"eef": {"pos": pos, "quat": quat}, "gripper": {"qpos": qpos}}}
        libero = np.concatenate([pos, transform_utils.quat2axisangle(quat.copy()), qpos])
        np.testing.assert_allclose(agent_state(obs), libero, atol=2e-6)
        assert agent_state(obs).dtype == np.float32


@pytest.mark.timeout(240)
def test_scripted_clean_and_noisy_demos_in_lerobots_libero_layout(libero_meshes, tmp_path):
    from lerobot_magic.data.collect_libero import ENV_STATE_NAMES, collect_libero_object

    summary = collect_libero_object(0, 2, tmp_path / "clean", "local/clean", progress=False)
    assert summary["episodes"] == 2 and summary["attempts"] == 2 and summary["init_states"] == [0, 1]
    dataset, episodes = _episodes(tmp_path / "clean", "local/clean")

    # layout: LeRobot's LIBERO keys (state-only: no images), MAGIC's columns, the privileged environment state
    features = dataset.meta.features
    for key, size in VECTORS.items():
        assert features[key]["dtype"] == "float32" and tuple(features[key]["shape"]) == (size,), key
    for key in FLAGS:
        assert features[key]["dtype"] == "bool", key
    assert features[ENV_STATE]["names"] == ENV_STATE_NAMES
    assert not any(k.startswith("observation.images") for k in features)
    assert dataset.fps == 20 and dataset.meta.robot_type == "panda"
    item = dataset[0]
    assert item[STATE].shape == (8,) and item[STATE].dtype == torch.float32
    assert item["task"] == "pick up the alphabet soup and place it in the basket"

    info = json.loads((tmp_path / "clean" / "meta" / "magic_collection.json").read_text())
    assert info["demonstrator"] == "scripted" and "human" in info["stand_in_for"]
    assert "Not LIBERO's released demos" in info["label"]
    assert info["variant"] == _as_json(VARIANTS["clean"].to_dict()) and info["init_states"] == [0, 1]
    assert [e["success"] for e in info["episodes"]] == [True, True]

    hold = info["hold_steps"]
    for ep in episodes:
        T = len(ep[ACTION])
        success, done = ep["next.success"].reshape(-1), ep["next.done"].reshape(-1)
        # ends once success has held `hold` more frames; done only on the last frame; reward 1 on success frames
        assert success[-(hold + 1):].all() and not success[: -(hold + 1)].any() and T < 200
        assert done[-1] and not done[:-1].any()
        np.testing.assert_array_equal(ep["next.reward"].reshape(-1), success.astype(np.float32))
        assert np.abs(ep[ACTION]).max() <= 1.0 and set(np.unique(ep[ACTION][:, 6])) == {-1.0, 1.0}

        # magic columns: exactly convert_libero's derivation from the stored state and the command
        tcp_pose, ee_target = ee_columns(ep[STATE][:, :6], ep[ACTION])
        np.testing.assert_array_equal(ep[TCP_POSE], tcp_pose)
        np.testing.assert_array_equal(ep[EE_TARGET], ee_target)
        assert (ep[TCP_POSE][:, 3] >= 0).all()
        # frame t's target is the goal its command set: 0.05 m per unit from the pose of frame t
        np.testing.assert_allclose(ep[EE_TARGET][:, :3], ep[TCP_POSE][:, :3] + 0.05 * ep[ACTION][:, :3], atol=1e-6)
        np.testing.assert_array_equal(ep[EE_TARGET][:, 6], -ep[ACTION][:, 6])
        # the state's position is the tcp position; the grip site went down to the object and up to the carry height
        np.testing.assert_array_equal(ep[TCP_POSE][:, :3], ep[STATE][:, :3])
        assert ep[STATE][:, 2].min() < 0.1 and ep[STATE][:, 2].max() > 0.28

        # environment state: unit object quaternion with w >= 0; the object starts on the floor, ends over the basket
        env_state = ep[ENV_STATE]
        np.testing.assert_allclose(np.linalg.norm(env_state[:, 3:7], axis=1), 1.0, atol=1e-5)
        assert (env_state[:, 3] >= 0).all()
        assert env_state[0, 2] < 0.08 and np.abs(env_state[-1, :2] - env_state[-1, 7:9]).max() < 0.061
        assert np.linalg.norm(env_state[0, :2] - env_state[0, 7:9]) > 0.1

    # noisy_high (keep_failed false): from the same init state the same start, different executed actions
    variant = VARIANTS["noisy_high"]
    assert not variant.keep_failed
    noisy = collect_libero_object(0, 1, tmp_path / "noisy", "local/noisy", variant="noisy_high", progress=False)
    noisy_info = json.loads((tmp_path / "noisy" / "meta" / "magic_collection.json").read_text())
    assert noisy_info["variant"] == _as_json(variant.to_dict()) and noisy_info["variant_seed"] == 0
    kept = noisy_info["episodes"][0]
    assert kept["init_state"] in (0, 1), "noisy_high seed 0 failed on init states 0 and 1 (it succeeds here)"
    assert kept["success"] and noisy["attempts"] == kept["attempt"] + 1 == len(noisy_info["skipped"]) + 1
    _, (noisy_ep,) = _episodes(tmp_path / "noisy", "local/noisy")
    clean_ep = episodes[kept["init_state"]]
    np.testing.assert_allclose(noisy_ep[STATE][0], clean_ep[STATE][0], atol=1e-6)  # the init state is reproduced
    np.testing.assert_allclose(noisy_ep[ENV_STATE][0], clean_ep[ENV_STATE][0], atol=1e-6)
    n = min(len(noisy_ep[ACTION]), len(clean_ep[ACTION]))
    difference = np.abs(noisy_ep[ACTION][:n, :6] - clean_ep[ACTION][:n, :6])
    assert difference[0].max() > 0.01 and difference.mean() > 0.05  # 1 cm / 0.1 rad noise: 0.2 units per axis
    assert noisy_ep["next.success"][-1] and noisy_ep["next.done"][-1]


def test_bad_arguments_are_refused_before_anything_is_built(libero_meshes, tmp_path):
    from lerobot_magic.data.collect_libero import collect_libero_object
    from lerobot_magic.scripts.collect import main

    with pytest.raises(ValueError, match=r"task_id must be an integer in \[0, 9\]"):
        collect_libero_object(10, 1, tmp_path / "x")
    with pytest.raises(ValueError, match="Unknown teacher variant 'sloppy'"):
        collect_libero_object(0, 1, tmp_path / "x", variant="sloppy")
    with pytest.raises(ValueError, match="'perturbed' records the expert's intended command"):
        collect_libero_object(0, 1, tmp_path / "x", variant="perturbed")
    with pytest.raises(ValueError, match="num_demos"):
        collect_libero_object(0, 0, tmp_path / "x")
    (tmp_path / "exists").mkdir()
    with pytest.raises(FileExistsError):
        collect_libero_object(0, 1, tmp_path / "exists")
    with pytest.raises(SystemExit, match="--output"):
        main(["--task=libero_object/0"])
    with pytest.raises(SystemExit, match="libero_object/<task id 0-9>"):
        main(["--task=libero_object/soup", "--output=x", "--repo_id=local/x"])
    with pytest.raises(SystemExit, match="one LIBERO env"):
        main(["--task=libero_object/0", "--workers=2", "--output=x", "--repo_id=local/x"])
    with pytest.raises(SystemExit, match="--num_demos=2"):
        main(["--num-demos", "2"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists"]


def test_a_failure_mid_collection_leaves_nothing_behind(libero_meshes, tmp_path, monkeypatch):
    """The dataset is staged: an error after one episode has been written leaves neither the root nor the staging
    folder (the env and the episodes are faked here; the writer is the real one)."""
    import lerobot_magic.envs.libero as libero_env
    from lerobot_magic.data import collect_libero

    class FakeEnv:
        _init_states = [0] * 50
        task, task_description = "fake", "pick up the fake and place it in the basket"

        def _ensure_env(self):
            pass

        def close(self):
            self.closed = True

    env = FakeEnv()
    monkeypatch.setattr(libero_env, "make_libero_object_env", lambda *a, **k: env)
    calls = []

    def episode(*args):
        calls.append(args)
        if len(calls) > 1:
            raise RuntimeError("simulated crash")
        T = 4
        state = np.zeros((T, 8), np.float32)
        state[:, 3] = np.pi
        return {"observation.state": state, "observation.environment_state": np.zeros((T, 10), np.float32),
                "action": np.zeros((T, 7), np.float32), "next.success": np.array([0, 0, 1, 1], bool), "success": True}

    monkeypatch.setattr(collect_libero, "run_episode", episode)
    with pytest.raises(RuntimeError, match="simulated crash"):
        collect_libero.collect_libero_object(0, 3, tmp_path / "out", progress=False)
    assert list(tmp_path.iterdir()) == [] and env.closed and len(calls) == 2
