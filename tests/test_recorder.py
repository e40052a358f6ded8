"""Expert demos recorded into a LeRobotDataset v3 and read back through LeRobot."""

import json

import numpy as np
import pytest
import torch

from lerobot_magic.data.collection import CollectionPlan, collect_demos
from lerobot_magic.data.recorder import DemoRecorder, dataset_features, read_collection_info
from lerobot_magic.scripts.collect import main as collect_main

TASK = "PickCube-v1"


def load(root, repo_id):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root)


@pytest.fixture(scope="module")
def state_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos") / "pickcube_state"
    summary = collect_demos(CollectionPlan(TASK, 2, "state", "local/test_state"), root, progress=False)
    return root, summary


def test_state_demos_load_with_lerobot(state_dataset):
    root, summary = state_dataset
    assert summary["demos"] == 2 and summary["attempts"] == 2
    ds = load(root, "local/test_state")
    assert ds.num_episodes == 2 and len(ds) == summary["frames"]
    assert ds.fps == 20 and ds.meta.robot_type == "panda"
    expected = {
        "observation.state": ("float32", (18,)),
        "observation.tcp_pose": ("float32", (7,)),
        "observation.environment_state": ("float32", (10,)),
        "action": ("float32", (7,)),
        "next.reward": ("float32", (1,)),
        "next.dense_reward": ("float32", (1,)),
        "next.done": ("bool", (1,)),
        "next.success": ("bool", (1,)),
        "episode_seed": ("int64", (1,)),
    }
    for key, (dtype, shape) in expected.items():
        assert ds.meta.features[key]["dtype"] == dtype, key
        assert tuple(ds.meta.features[key]["shape"]) == shape, key
    assert ds.meta.features["action"]["names"] == ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
    assert not any(k.startswith("observation.images.") for k in ds.meta.features)
    frame = ds[0]
    assert frame["observation.state"].dtype == torch.float32 and frame["observation.state"].shape == (18,)
    assert frame["task"] == "Pick up the red cube and move it to the green goal position."
    info = read_collection_info(root)
    assert info["env_id"] == TASK and info["control_mode"] == "pd_ee_pose" and info["obs_mode"] == "state"
    assert info["variant"]["name"] == "clean"
    assert [e["seed"] for e in info["episodes"]] == [0, 1] and all(e["success"] for e in info["episodes"])
    names = ds.meta.features["observation.environment_state"]["names"]
    assert names[:3] == ["obj_pose_x", "obj_pose_y", "obj_pose_z"] and names[-1] == "goal_pos_z"


def test_episode_flags_seeds_and_frames(state_dataset):
    root, _ = state_dataset
    ds = load(root, "local/test_state")
    table = ds.hf_dataset.with_format("numpy")
    episode = np.asarray(table["episode_index"]).reshape(-1)
    done = np.asarray(table["next.done"]).reshape(-1)
    success = np.asarray(table["next.success"]).reshape(-1)
    reward = np.asarray(table["next.reward"]).reshape(-1)
    seeds = np.asarray(table["episode_seed"]).reshape(-1)
    tcp = np.stack(table["observation.tcp_pose"])
    env_state = np.stack(table["observation.environment_state"])
    np.testing.assert_array_equal(reward, success.astype(np.float32))
    # ManiSkill's normalized dense reward beside the sparse one: 1 exactly where the task succeeds, below it
    # before; the hand first reaches the cube, so it climbs from the start.
    dense = np.asarray(table["next.dense_reward"]).reshape(-1)
    np.testing.assert_allclose(dense[success], 1.0, atol=1e-6)
    assert (dense[~success] < 1.0).all() and (dense >= 0.0).all()
    for ep, seed in zip(range(2), (0, 1)):
        rows = np.flatnonzero(episode == ep)
        assert done[rows].tolist() == [False] * (len(rows) - 1) + [True]
        assert success[rows[-1]] and not success[rows[0]]
        # Recording stops once success has held for 5 more steps.
        assert success[rows[-6:]].all()
        assert set(seeds[rows]) == {seed}
        assert dense[rows[:5]].mean() < dense[rows[20:25]].mean() < 1.0  # reaching, then grasped
        # Base frame: the robot base is at world x = -0.615, so the cube (world |x| <= 0.1, z = 0.02
        # on the table) sits ~0.6 m in front of the base, and the TCP starts ~0.18 m up.
        cube0 = env_state[rows[0]]
        assert 0.5 < cube0[0] < 0.73 and abs(cube0[1]) < 0.11 and abs(cube0[2] - 0.02) < 2e-3
        assert 0.5 < tcp[rows[0], 0] < 0.75 and abs(tcp[rows[0], 2] - 0.18) < 0.03
        # At the end the cube is at the goal (goal_pos = last 3 entries) and lifted.
        cube_end, goal = env_state[rows[-1], :3], env_state[rows[-1], 7:]
        assert np.linalg.norm(cube_end - goal) < 0.025
        # Observation t is the one *before* action t: the first action moves away from the first tcp.
        assert np.linalg.norm(tcp[rows[0], :3] - tcp[rows[1], :3]) > 1e-3


def test_existing_output_is_a_clear_error(tmp_path):
    root = tmp_path / "taken"
    root.mkdir()
    with pytest.raises(FileExistsError, match="taken"):
        collect_demos(CollectionPlan(TASK, 1, "state", "local/x"), root, progress=False)
    with pytest.raises(SystemExit, match="already exists"):
        collect_main(["--num_demos=1", f"--output={root}", "--repo_id=local/x", "--progress=false"])


def test_failure_midway_leaves_nothing(tmp_path):
    root = tmp_path / "never"
    features = dataset_features("state")
    T = 3
    episode = {key: np.zeros((T, *spec["shape"]), dtype=np.float32) for key, spec in features.items()}
    episode["next.done"] = np.zeros((T, 1), dtype=bool)
    episode["next.success"] = np.zeros((T, 1), dtype=bool)
    with pytest.raises(RuntimeError, match="boom"):
        with DemoRecorder(root, "local/never", features, "a task") as recorder:
            recorder.add_episode(episode, seed=7)
            raise RuntimeError("boom")
    assert not root.exists()
    assert list(tmp_path.iterdir()) == [], "the temporary sibling folder must be removed"


def test_rgb_demo_has_float_images(tmp_path):
    root = tmp_path / "pickcube_rgb"
    summary = collect_demos(CollectionPlan(TASK, 1, "rgb", "local/test_rgb"), root, progress=False)
    ds = load(root, "local/test_rgb")
    assert len(ds) == summary["frames"] and ds.num_episodes == 1
    assert ds.meta.features["observation.images.base_camera"]["dtype"] == "image"
    assert tuple(ds.meta.features["observation.images.base_camera"]["shape"]) == (128, 128, 3)
    assert "observation.environment_state" not in ds.meta.features
    image = ds[0]["observation.images.base_camera"]
    assert image.dtype == torch.float32 and image.shape == (3, 128, 128)
    assert 0.0 <= image.min() and image.max() <= 1.0 and image.std() > 0.01  # a real picture, not blank
    assert not (root / "images").exists()
    assert json.loads((root / "meta" / "info.json").read_text())["features"]["observation.images.base_camera"]


@pytest.mark.parametrize(
    "folder, repo_id, image_key",
    [("pickcube_state", "local/pickcube_state", None), ("pickcube_rgb", "local/pickcube_rgb", "observation.images.base_camera")],
)
def test_shipped_datasets_load(folder, repo_id, image_key):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "datasets" / folder
    ds = load(root, repo_id)
    assert ds.num_episodes >= 4 and len(ds) > 40 * ds.num_episodes
    assert ds.meta.features["action"]["shape"] in ((7,), [7])
    if image_key:
        assert ds[0][image_key].shape == (3, 128, 128) and ds[0][image_key].dtype == torch.float32
    else:
        assert ds[0]["observation.environment_state"].shape == (10,)
