"""InMemoryBatches gives MagicPolicy exactly what lerobot-train's DataLoader gives it; magic-train
writes a checkpoint LeRobot loads; bad data is refused by name; old datasets migrate."""

import json
import shutil

import numpy as np
import pytest
import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from conftest import TINY_POLICY
from lerobot_magic.data.in_memory import InMemoryBatches
from lerobot_magic.segments import canonical_euler
from lerobot_policy_magic import MagicConfig, MagicPolicy

REPO = "local/pickcube_state"


def _delta(cfg):
    delta = {k: cfg.observation_delta_indices for k in cfg.input_features}
    delta["action"] = cfg.action_delta_indices
    delta["next.reward"] = cfg.reward_delta_indices
    return delta


def test_batches_equal_lerobot_dataset_items(state_dataset_root):
    meta = LeRobotDatasetMetadata(REPO, root=state_dataset_root)
    cfg = MagicConfig(**TINY_POLICY)
    make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    reference = LeRobotDataset(REPO, root=state_dataset_root, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    memory = InMemoryBatches(LeRobotDataset(REPO, root=state_dataset_root), _delta(cfg), preprocessor=pre)
    assert len(memory) == len(reference) and memory.num_episodes == meta.total_episodes
    ends = np.cumsum([meta.episodes[i]["length"] for i in range(3)])
    index = torch.tensor([0, 5, int(ends[0]) - 3, int(ends[0]), int(ends[1]) - 1, len(reference) - 1])
    ours = memory.batch(index)
    theirs = pre(torch.utils.data.default_collate([reference[int(i)] for i in index]))
    for key in [*_delta(cfg), *(f"{k}_is_pad" for k in _delta(cfg))]:
        assert ours[key].shape == theirs[key].shape, key
        torch.testing.assert_close(ours[key].to(theirs[key].dtype), theirs[key], atol=1e-5, rtol=1e-5, msg=key)
    assert ours["action_is_pad"][-1, 1:].all() and not ours["action_is_pad"][1].any()


def test_non_finite_feature_is_named_with_its_frame(state_dataset_root, tmp_path):
    meta = LeRobotDatasetMetadata(REPO, root=state_dataset_root)
    cfg = MagicConfig(**TINY_POLICY)
    make_policy(cfg, ds_meta=meta)
    dataset = LeRobotDataset(REPO, root=state_dataset_root)
    bad = dataset.hf_dataset.with_format("torch")[:]
    bad["observation.environment_state"][17, 2] = float("nan")

    class Patched:  # the same dataset with one corrupted value
        root = dataset.root
        meta = dataset.meta
        hf_dataset = type("H", (), {"with_format": lambda self, _: type("C", (), {"__getitem__": lambda s, _k: bad})()})()

    with pytest.raises(ValueError, match=r"'observation.environment_state' is not finite at frame 17 \(episode 0\)"):
        InMemoryBatches(Patched(), _delta(cfg))


def test_magic_train_writes_a_loadable_checkpoint(state_dataset_root, tmp_path):
    from lerobot_magic.scripts.train import TrainConfig, train

    out = tmp_path / "run"
    cfg = TrainConfig(dataset_root=state_dataset_root, output_dir=out, steps=6, batch_size=8, log_freq=3,
                      num_demos=5, progress=False, policy=MagicConfig(**TINY_POLICY, push_to_hub=False))
    summary = train(cfg)
    assert summary["steps"] == 6 and summary["num_episodes"] == 5
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [3, 6] and all(np.isfinite(r["loss"]) for r in rows)
    model_dir = out / "checkpoints" / "last" / "pretrained_model"
    policy = MagicPolicy.from_pretrained(model_dir)
    assert policy.config.env_state_layout == [["obj_pose", "cube_pose"], ["goal_pos", "position"]]
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model_dir))
    obs = {"observation.state": torch.zeros(18), "observation.tcp_pose": torch.tensor([0.5, 0, 0.2, 0, 1, 0, 0.0]),
           "observation.environment_state": torch.tensor([0.6, 0, 0.02, 1, 0, 0, 0, 0.6, 0, 0.2])}
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (1, 7) and 0 <= action[0, 3] < 2 * np.pi


def test_canonical_euler_keeps_the_rotation_and_removes_the_jump():
    from lerobot_magic import se3

    actions = torch.tensor([[0.5, 0, 0.2, 3.1, 0.01, 0.2, 1.0], [0.5, 0, 0.2, -3.1, 0.01, 0.2, 1.0]])
    out = canonical_euler(actions)
    assert (out[:, 3] >= 0).all() and abs(out[0, 3] - out[1, 3]) < 0.1
    torch.testing.assert_close(se3.euler_xyz_to_matrix(out[:, 3:6]), se3.euler_xyz_to_matrix(actions[:, 3:6]), atol=1e-6, rtol=0)
    torch.testing.assert_close(out[:, [0, 1, 2, 4, 5, 6]], actions[:, [0, 1, 2, 4, 5, 6]])


def _old_style_dataset(shipped, root, episodes=3):
    """A copy of the first episodes of a shipped dataset written as before issue 9: roll on atan2's
    branch (-pi, pi], so a top-down grasp's roll flips between +pi and -pi."""
    info = json.loads((shipped / "meta" / "info.json").read_text())
    features = {k: {**v, "shape": tuple(v["shape"])} for k, v in info["features"].items()
                if k not in ("timestamp", "frame_index", "episode_index", "index", "task_index")}
    rows = LeRobotDataset("l/shipped", root=shipped).hf_dataset.with_format("numpy")
    old = LeRobotDataset.create("local/old", fps=info["fps"], features=features, root=root, use_videos=False)
    episode_index = np.asarray(rows["episode_index"])
    for e in range(episodes):
        for i in np.nonzero(episode_index == e)[0]:
            frame = {k: np.asarray(rows[int(i)][k], dtype={"float32": np.float32, "int64": np.int64, "bool": np.bool_}[features[k]["dtype"]]).reshape(features[k]["shape"])
                     for k in features}
            frame["action"][3] = np.float32(np.remainder(frame["action"][3] + np.pi, 2 * np.pi) - np.pi)
            frame["task"] = "Pick up the red cube and move it to the green goal position."
            old.add_frame(frame)
        old.save_episode()
    old.finalize()
    return root


def test_migration_rewraps_roll_and_copies_everything_else(state_dataset_root, tmp_path):
    from lerobot_magic.data.migrate import canonicalise_roll

    root = _old_style_dataset(state_dataset_root, tmp_path / "old")
    before = LeRobotDataset("l/a", root=root).hf_dataset.with_format("numpy")
    before_actions = np.stack(before["action"])
    summary = canonicalise_roll(root, progress=False)
    after = LeRobotDataset("l/b", root=root).hf_dataset.with_format("numpy")
    after_actions = np.stack(after["action"])
    assert summary["frames"] == len(before_actions) and summary["rolls_rewrapped"] > 0
    assert after_actions[:, 3].std() < 0.05 < before_actions[:, 3].std()  # the +-pi jump is gone
    np.testing.assert_allclose(np.cos(after_actions[:, 3]), np.cos(before_actions[:, 3]), atol=1e-6)
    np.testing.assert_allclose(np.sin(after_actions[:, 3]), np.sin(before_actions[:, 3]), atol=1e-6)
    for key in ("observation.state", "observation.environment_state", "next.success", "episode_seed"):
        np.testing.assert_array_equal(np.stack(after[key]), np.stack(before[key]), err_msg=key)
    info = json.loads((root / "meta" / "magic_collection.json").read_text())
    assert info["action_roll_range"] == pytest.approx([0.0, 2 * np.pi])
    assert not list(tmp_path.glob(".*"))  # no temporary folder left behind
    with pytest.raises(FileNotFoundError, match="meta/info.json"):
        canonicalise_roll(tmp_path / "nowhere")
