"""LIBERO's demo files -> LeRobot's LIBERO layout (+ MAGIC's end-effector trajectory), on hdf5 files written
here in the exact layout of LIBERO's released demos (the human demos cannot be downloaded here)."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from lerobot_magic import se3
from lerobot_magic.data.convert_libero import EE_TARGET, TCP_POSE, LiberoFileError, convert_libero, read_libero_file

TASK = "pick up the ketchup and place it in the basket"


def write_libero_file(path: Path, num_demos: int = 2, T: int = 12, size: int = 16, task: str = TASK,
                      convention: str = "opengl", seed: int = 0, drop: str | None = None) -> Path:
    """A LIBERO demo file: data attrs (env_name, problem_info, bddl_file_name, env_args, macros_image_convention)
    and data/demo_i/{actions, states, robot_states, rewards, dones, obs/...}; `drop` removes one obs key."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_name"] = "Libero_Tabletop_Manipulation"
        data.attrs["problem_info"] = json.dumps({"problem_name": "libero_tabletop_manipulation",
                                                 "domain_name": "robosuite", "language_instruction": task})
        data.attrs["bddl_file_name"] = "libero_object/pick_up_the_ketchup_and_place_it_in_the_basket.bddl"
        data.attrs["env_args"] = json.dumps({"type": 1, "env_name": "Libero_Tabletop_Manipulation", "env_kwargs": {}})
        data.attrs["macros_image_convention"] = convention
        for i in range(num_demos):
            g = data.create_group(f"demo_{i}")
            t = np.linspace(0, 1, T)[:, None]
            pos = np.array([-0.1, 0.0, 1.1]) + t * np.array([0.2, 0.1 * (i + 1), -0.15])
            axis_angle = np.array([np.pi, 0.0, 0.0]) + t * np.array([0.0, 0.2, 0.3 * (i + 1)])
            ee = np.concatenate([pos, axis_angle], 1)
            actions = np.clip(rng.normal(0, 0.3, (T, 7)), -1, 1)
            actions[:, 6] = np.where(np.arange(T) < T // 2, -1.0, 1.0)  # open, then close on the object
            g.create_dataset("actions", data=actions)
            g.create_dataset("states", data=rng.normal(size=(T, 79)))
            g.create_dataset("robot_states", data=rng.normal(size=(T, 9)))
            rewards = np.zeros(T, dtype=np.uint8)
            rewards[-1] = 1
            g.create_dataset("rewards", data=rewards)
            g.create_dataset("dones", data=rewards.copy())
            obs = g.create_group("obs")
            for key in ("agentview_rgb", "eye_in_hand_rgb"):
                ramp = np.linspace(0, 200, size)  # smooth (videos compress it) and not symmetric under rotation
                frames = np.broadcast_to(ramp[None, :, None, None] + ramp[None, None, :, None] / 4, (T, size, size, 3))
                frames = (frames + rng.integers(0, 8, (T, size, size, 3))).astype(np.uint8)
                frames[:, 0, 0] = 255  # a marker in the top-left corner of the stored frame
                frames[:, -1, -1] = 0
                obs.create_dataset(key, data=frames)
            obs.create_dataset("gripper_states", data=np.stack([0.04 - 0.03 * t[:, 0], -0.04 + 0.03 * t[:, 0]], 1))
            obs.create_dataset("joint_states", data=rng.normal(size=(T, 7)))
            obs.create_dataset("ee_states", data=ee)
            obs.create_dataset("ee_pos", data=pos)
            obs.create_dataset("ee_ori", data=axis_angle)
            if drop is not None:
                del obs[drop]
    return path


def load(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root)


def test_demos_become_lerobots_libero_layout_with_the_end_effector_trajectory(tmp_path):
    from lerobot.utils.feature_utils import dataset_to_policy_features

    a = write_libero_file(tmp_path / "ketchup_demo.hdf5", num_demos=2, T=12)
    b = write_libero_file(tmp_path / "soup_demo.hdf5", num_demos=1, T=9, task="pick up the soup and place it in the basket",
                          seed=1)
    summary = convert_libero([a, b], tmp_path / "libero", use_videos=False, progress=False)
    assert summary["episodes"] == 3 and summary["frames"] == 33 and summary["rotated_180"] == [True, True]
    dataset = load(tmp_path / "libero")
    assert dataset.meta.fps == 20 and dataset.meta.total_episodes == 3
    assert sorted(dataset.meta.tasks.index) == sorted([TASK, "pick up the soup and place it in the basket"])
    # other policies see exactly LeRobot's LIBERO features: two cameras, an 8-D state, a 7-D action
    typed = dataset_to_policy_features(dataset.meta.features)
    assert set(typed) == {"observation.images.image", "observation.images.image2", "observation.state", "action"}
    assert typed["observation.state"].shape == (8,) and typed["action"].shape == (7,)

    raw = read_libero_file(a)["demos"][0]
    frame = dataset[3]  # demo 0, t = 3
    np.testing.assert_allclose(frame["observation.state"].numpy(),
                               np.concatenate([raw["ee_states"][3], raw["gripper_states"][3]]), atol=1e-6)
    np.testing.assert_allclose(frame["action"].numpy(), raw["actions"][3], atol=1e-6)
    assert frame["task"] == TASK
    # the stored frame rotated 180 degrees, as LeRobot's LiberoProcessorStep turns the env's frames
    image = (frame["observation.images.image"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(image, raw["agentview_rgb"][3, ::-1, ::-1])
    assert (image[-1, -1] == 255).all() and (image[0, 0] == 0).all()
    # MAGIC's columns: the pose (quaternion w, x, y, z) and, as the target, the goal frame 3's command gave OSC:
    # p + 0.05 a_xyz and R(0.5 a_rot) R (robosuite's delta mode, world frame; commands clipped to [-1, 1])
    R = se3.axis_angle_to_matrix(torch.tensor(raw["ee_states"][3, 3:], dtype=torch.float64))
    tcp = frame[TCP_POSE].double()
    np.testing.assert_allclose(tcp[:3].numpy(), raw["ee_states"][3, :3], atol=1e-6)
    np.testing.assert_allclose(se3.quaternion_to_matrix(tcp[3:][None])[0].numpy(), R.numpy(), atol=1e-5)
    command = np.clip(raw["actions"][3], -1, 1)
    target = frame[EE_TARGET].double()
    np.testing.assert_allclose(target[:3].numpy(), raw["ee_states"][3, :3] + 0.05 * command[:3], atol=1e-6)
    turn = se3.axis_angle_to_matrix(torch.tensor(0.5 * command[3:6], dtype=torch.float64))
    np.testing.assert_allclose(se3.euler_xyz_to_matrix(target[3:6][None])[0].numpy(), (turn @ R).numpy(), atol=1e-5)
    assert float(target[6]) == -raw["actions"][3, 6]  # LIBERO's -1 open is MAGIC's +1 open
    last = dataset[11]
    assert bool(last["next.success"]) and float(last["next.reward"]) == 1.0 and not bool(dataset[10]["next.success"])


def test_opencv_frames_are_kept_and_videos_decode(tmp_path):
    path = write_libero_file(tmp_path / "demo.hdf5", num_demos=1, T=6, size=32, convention="opencv")
    summary = convert_libero([path], tmp_path / "libero", progress=False)  # videos, LeRobot's default
    assert summary["rotated_180"] == [False]
    frame = load(tmp_path / "libero")[2]
    raw = read_libero_file(path)["demos"][0]["eye_in_hand_rgb"][2].astype(np.float32)
    decoded = frame["observation.images.image2"].permute(1, 2, 0).numpy() * 255
    assert np.abs(decoded - raw).mean() < 10  # lossy video: the same orientation ...
    assert np.abs(decoded - raw[::-1, ::-1]).mean() > 50  # ... not rotated


@pytest.mark.parametrize("break_it, message", [
    (lambda f: f["data/demo_0"].__delitem__("actions"), "data/demo_0: missing 'actions'"),
    (lambda f: f["data"].attrs.__delitem__("problem_info"), "problem_info"),
    (lambda f: f["data/demo_1/obs"].__delitem__("ee_states") or f["data/demo_1/obs"].__delitem__("ee_pos"),
     "data/demo_1/obs: missing 'ee_pos'"),
    (lambda f: f["data/demo_0/obs/gripper_states"].__setitem__((0, 0), np.nan), "gripper_states: holds NaN"),
])
def test_malformed_files_are_refused_naming_the_key_and_nothing_is_written(tmp_path, break_it, message):
    path = write_libero_file(tmp_path / "demo.hdf5")
    with h5py.File(path, "a") as f:
        break_it(f)
    with pytest.raises(LiberoFileError, match=message):
        convert_libero([path], tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out*"))


def test_a_wrongly_shaped_action_and_a_missing_camera_are_named(tmp_path):
    path = write_libero_file(tmp_path / "demo.hdf5", drop="eye_in_hand_rgb")
    with pytest.raises(LiberoFileError, match="obs: missing 'eye_in_hand_rgb'"):
        read_libero_file(path)
    path = write_libero_file(tmp_path / "demo2.hdf5")
    with h5py.File(path, "a") as f:
        del f["data/demo_0/actions"]
        f["data/demo_0"].create_dataset("actions", data=np.zeros((12, 6)))
    with pytest.raises(LiberoFileError, match=r"actions: shape \(12, 6\), expected \('T', 7\)"):
        read_libero_file(path)
    with pytest.raises(FileNotFoundError, match="nowhere.hdf5"):
        read_libero_file(tmp_path / "nowhere.hdf5")


def test_magic_convert_libero_takes_the_files_as_arguments(tmp_path):
    from lerobot_magic.scripts.convert import main

    path = write_libero_file(tmp_path / "demo.hdf5", num_demos=1, T=5)
    main(["libero", str(path), f"--output={tmp_path / 'libero'}", "--use_videos=false"])
    assert load(tmp_path / "libero").meta.total_episodes == 1
    assert json.loads((tmp_path / "libero" / "meta" / "magic_convert_config.json").read_text())["files"] == [str(path)]
    with pytest.raises(SystemExit, match="already exists"):
        main(["libero", str(path), f"--output={tmp_path / 'libero'}"])


def test_a_lerobot_format_libero_dataset_gets_the_same_end_effector_columns(tmp_path):
    """The two ways in agree: a LeRobot-format LIBERO dataset (the hdf5 conversion with MAGIC's columns and the
    reward removed, as HuggingFaceVLA/libero has neither) gets back exactly the columns the hdf5 path wrote."""
    from lerobot.datasets.dataset_tools import modify_features

    from lerobot_magic.data.convert_libero import add_magic_columns
    from lerobot_magic.scripts.convert import main

    path = write_libero_file(tmp_path / "demo.hdf5", num_demos=2, T=7)
    convert_libero([path], tmp_path / "direct", use_videos=False, progress=False)
    direct = load(tmp_path / "direct")
    modify_features(direct, remove_features=[TCP_POSE, EE_TARGET, "next.reward", "next.success", "next.done"],
                    output_dir=tmp_path / "lerobot_libero", repo_id="local/lerobot_libero")
    main(["libero_lerobot", f"--root={tmp_path / 'lerobot_libero'}", f"--output={tmp_path / 'again'}"])
    again = load(tmp_path / "again")
    for key in (TCP_POSE, EE_TARGET):
        np.testing.assert_allclose(np.stack(again.hf_dataset[key]), np.stack(direct.hf_dataset[key]), atol=1e-6, err_msg=key)
    success = np.stack(again.hf_dataset["next.success"]).reshape(-1)
    assert success.tolist() == [False] * 6 + [True] + [False] * 6 + [True]  # each episode's last frame
    with pytest.raises(ValueError, match="converted before"):
        add_magic_columns(tmp_path / "again", tmp_path / "twice")
    with pytest.raises(ValueError, match=r"'observation.state' has shape \(18,\)"):
        add_magic_columns(Path(__file__).parents[1] / "datasets" / "pickcube_state", tmp_path / "not_libero")


def test_magic_layout_puts_the_targets_in_action_and_keeps_the_osc_command(tmp_path):
    """`magic-convert libero_magic`: action = the pd_ee_pose target (magic.ee_target, re-derived), observation.tcp_pose,
    the OSC command kept as osc_action, the magic.* columns gone; the policy reads it as any MAGIC dataset; a second
    conversion and a dataset that is not LIBERO's are refused by name."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from lerobot_magic.data.convert_libero import OSC_ACTION
    from lerobot_magic.scripts.convert import main

    path = write_libero_file(tmp_path / "demo.hdf5", num_demos=2, T=7)
    convert_libero([path], tmp_path / "libero", use_videos=False, progress=False)
    main(["libero_magic", f"--root={tmp_path / 'libero'}", f"--output={tmp_path / 'magic'}"])
    libero, magic = load(tmp_path / "libero"), load(tmp_path / "magic")
    features = magic.meta.features
    assert TCP_POSE not in features and EE_TARGET not in features
    assert features["action"]["names"] == ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
    column = lambda d, k: np.stack(d.hf_dataset[k])  # noqa: E731
    np.testing.assert_allclose(column(magic, "action"), column(libero, EE_TARGET), atol=1e-6)
    np.testing.assert_allclose(column(magic, "observation.tcp_pose"), column(libero, TCP_POSE), atol=1e-6)
    np.testing.assert_array_equal(column(magic, OSC_ACTION), column(libero, "action"))
    np.testing.assert_array_equal(column(magic, "observation.state"), column(libero, "observation.state"))
    stats = LeRobotDatasetMetadata("local/magic", root=tmp_path / "magic").stats
    np.testing.assert_allclose(stats["action"]["mean"], column(libero, EE_TARGET).mean(0), atol=1e-5)
    with pytest.raises(SystemExit, match="MAGIC's layout already"):
        main(["libero_magic", f"--root={tmp_path / 'magic'}", f"--output={tmp_path / 'twice'}"])
    with pytest.raises(SystemExit, match=r"'observation.state' has shape \(18,\)"):
        main(["libero_magic", f"--root={Path(__file__).parents[1] / 'datasets' / 'pickcube_state'}",
              f"--output={tmp_path / 'not_libero'}"])
    assert not (tmp_path / "twice").exists() and not (tmp_path / "not_libero").exists()


# ---------------------------------------------------------------------------- LeRobot's libero env, assets from PyPI
def test_missing_or_partial_libero_assets_name_the_fix(monkeypatch, tmp_path):
    import importlib.util
    from types import SimpleNamespace

    from lerobot_magic.envs import libero_assets as assets

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(assets.LiberoAssetsMissing, match=r"not installed .*pip install -e '\.\[libero\]'"):
        assets.libero_assets()
    (tmp_path / "assets" / "scenes").mkdir(parents=True)  # one wheel of five
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: SimpleNamespace(submodule_search_locations=[str(tmp_path)]))
    with pytest.raises(assets.LiberoAssetsMissing, match=r"lacks \['articulated_objects', 'stable_hope_objects'"):
        assets.libero_assets()


def test_each_libero_install_gets_its_own_config_folder(monkeypatch, tmp_path):
    """hf-libero writes absolute paths into its config on first import and reads them back ever after: a second
    virtual environment must not inherit the first one's (a deleted clone's files)."""
    import importlib.util
    from types import SimpleNamespace

    from lerobot_magic.envs import libero_assets as assets

    installed = assets.libero_config_dir()
    assert installed.parent == Path.home() / ".cache" / "lerobot_magic" / "libero"
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name: SimpleNamespace(submodule_search_locations=[str(tmp_path / "other_venv" / name)]))
    other = assets.libero_config_dir()
    assert other != installed and other.parent == installed.parent
    assert assets.libero_config_dir() == other  # the same install, the same folder


@pytest.mark.timeout(600)
def test_a_libero_object_task_builds_resets_and_steps_with_the_installed_assets():
    """LeRobot's own libero env on libero_object task 0, its meshes from the `[libero]` extra's wheels (no Hub):
    it builds, resets to its first init state, renders both cameras and steps."""
    from lerobot_magic.envs.libero_assets import use_libero_assets

    root = use_libero_assets()
    from lerobot.envs.libero import LiberoEnv, _get_suite

    suite = _get_suite("libero_object")
    env = LiberoEnv(suite, 0, "libero_object", obs_type="pixels_agent_pos", observation_width=64, observation_height=64)
    try:
        obs, _ = env.reset(seed=0)
        assert {k: v.shape for k, v in obs["pixels"].items()} == {"image": (64, 64, 3), "image2": (64, 64, 3)}
        assert obs["pixels"]["image"].std() > 1.0  # a rendered scene, not a blank frame
        assert "basket" in env.task_description
        for _ in range(3):
            obs, reward, terminated, _, info = env.step(np.zeros(7))
        assert reward == 0.0 and not terminated and not info["is_success"]
        assert env._env.env.custom_asset_dir == str(root)  # the scene was built from the installed tree
    finally:
        env.close()
