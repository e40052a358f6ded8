"""magic-collect's orchestration in real ManiSkill: shards, worker processes, trimming, resume after kill -9."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lerobot_magic.data.collection import CollectionPlan, ShardCollector, collect_demos, parts_dir
from lerobot_magic.data.recorder import read_collection_info

TASK = "PickCube-v1"


def load(root, repo_id):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root)


def episodes_of(root, repo_id) -> tuple[list[int], np.ndarray, np.ndarray]:
    table = load(root, repo_id).hf_dataset.with_format("numpy")
    seeds = np.asarray(table["episode_seed"]).reshape(-1)
    episode = np.asarray(table["episode_index"]).reshape(-1)
    first_rows = [int(np.flatnonzero(episode == e)[0]) for e in np.unique(episode)]
    return [int(seeds[r]) for r in first_rows], episode, np.stack(table["action"])


def assert_same_actions(actual: np.ndarray, desired: np.ndarray, atol: float = 1e-5) -> None:
    """Equal pd_ee_pose actions; Euler angles compared modulo 2 pi (roll sits at +-pi for a top-down grasp,
    where a last-bit difference flips its sign)."""
    assert actual.shape == desired.shape
    np.testing.assert_allclose(actual[:, [0, 1, 2, 6]], desired[:, [0, 1, 2, 6]], atol=atol)
    angle_error = np.remainder(actual[:, 3:6] - desired[:, 3:6] + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(angle_error, 0.0, atol=atol)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Three demos in one process, shards of one seed: what every other way of collecting must reproduce."""
    root = tmp_path_factory.mktemp("ref") / "ref"
    plan = CollectionPlan(TASK, 3, "state", "local/ref", shard_size=1)
    summary = collect_demos(plan, root, progress=False)
    return root, summary


def test_shards_merge_in_seed_order(reference):
    root, summary = reference
    seeds, episode, _ = episodes_of(root, "local/ref")
    assert seeds == [0, 1, 2] and summary["demos"] == 3 and summary["frames"] == len(episode)
    assert not parts_dir(root).exists(), "the parts folder is removed once merged"
    assert not [p for p in root.parent.iterdir() if p.name.startswith(".")], "no temporary folder left"
    info = read_collection_info(root)
    assert [e["seed"] for e in info["episodes"]] == [0, 1, 2] and info["seeds_tried"] == 3


def test_overshooting_shard_is_trimmed(tmp_path, reference):
    """Shards of 2 seeds hold 4 episodes; only the first 3 are kept, identical to the reference."""
    root = tmp_path / "trim"
    collect_demos(CollectionPlan(TASK, 3, "state", "local/trim", shard_size=2), root, progress=False)
    seeds, episode, actions = episodes_of(root, "local/trim")
    ref_seeds, ref_episode, ref_actions = episodes_of(reference[0], "local/ref")
    assert seeds == ref_seeds
    np.testing.assert_array_equal(episode, ref_episode)
    assert_same_actions(actions, ref_actions)
    assert load(root, "local/trim").meta.total_episodes == 3


def test_two_worker_processes_give_the_same_dataset(tmp_path, reference):
    root = tmp_path / "workers"
    summary = collect_demos(CollectionPlan(TASK, 3, "state", "local/w", shard_size=1), root, workers=2, progress=False)
    assert summary["workers"] == 2
    seeds, episode, actions = episodes_of(root, "local/w")
    _, ref_episode, ref_actions = episodes_of(reference[0], "local/ref")
    assert seeds == [0, 1, 2]
    np.testing.assert_array_equal(episode, ref_episode)
    # Not bitwise: PhysX CPU keeps solver caches across resets, and here seed 1 runs first in its process
    # rather than after seed 0, which moves the trajectory by a fraction of a millimetre.
    assert_same_actions(actions, ref_actions, atol=2e-3)


def test_resume_after_kill_9(tmp_path, reference):
    """Kill the CLI at a random moment once it has completed a shard, resume, get the reference dataset."""
    root = tmp_path / "killed"
    cmd = [sys.executable, "-m", "lerobot_magic.scripts.collect", f"--task={TASK}", "--num_demos=3",
           "--shard_size=1", f"--output={root}", "--repo_id=local/ref", "--progress=false"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    parts = parts_dir(root)
    deadline = time.time() + 120
    while time.time() < deadline and not list(parts.glob("shard-*.json")):
        assert proc.poll() is None, "the collection ended before it could be killed"
        time.sleep(0.05)
    time.sleep(np.random.default_rng().uniform(0.0, 0.4))  # somewhere inside the next shard
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not root.exists(), "nothing may appear at the output root before the merge"
    done_before = sorted(p.name for p in parts.glob("shard-*.json"))
    assert done_before, "at least one shard was complete"

    plan = CollectionPlan(TASK, 3, "state", "local/ref", shard_size=1)
    with pytest.raises(FileExistsError, match="--resume"):
        collect_demos(plan, root, progress=False)
    with pytest.raises(ValueError, match="num_demos: stored 3 vs requested 4"):
        collect_demos(CollectionPlan(TASK, 4, "state", "local/ref", shard_size=1), root, resume=True, progress=False)
    summary = collect_demos(plan, root, resume=True, progress=False)
    assert summary["resumed_demos"] == len(done_before), "complete shards are kept, not re-collected"
    seeds, episode, actions = episodes_of(root, "local/ref")
    ref_seeds, ref_episode, ref_actions = episodes_of(reference[0], "local/ref")
    assert seeds == ref_seeds == [0, 1, 2], "no duplicated or missing episode"
    np.testing.assert_array_equal(episode, ref_episode)
    assert_same_actions(actions, ref_actions, atol=2e-3)  # a fresh process: see the two-worker test
    assert not parts.exists()


def test_leftovers_of_an_interrupted_shard_are_discarded(tmp_path, reference):
    """A shard renamed into place without its result file, and a temp folder, are redone, not merged."""
    root = tmp_path / "left"
    plan = CollectionPlan(TASK, 2, "state", "local/ref", shard_size=1)
    parts = parts_dir(root)
    parts.mkdir()
    (parts / "plan.json").write_text(json.dumps(dataclasses.asdict(plan)))
    collector = ShardCollector(plan)
    try:
        collector.collect_shard(0, parts)
        collector.collect_shard(1, parts)
    finally:
        collector.close()
    (parts / "shard-00001.json").unlink()  # died between the rename and the result file
    (parts / ".shard-00002.tmp-123").mkdir()
    collect_demos(plan, root, resume=True, progress=False)
    seeds, _, actions = episodes_of(root, "local/ref")
    assert seeds == [0, 1]
    n = len(actions)
    assert_same_actions(actions, episodes_of(reference[0], "local/ref")[2][:n], atol=2e-3)


def test_bad_plans_are_refused():
    with pytest.raises(ValueError, match="Unknown ManiSkill task"):
        CollectionPlan("NoSuchTask-v1", 1, "state", "local/x")
    with pytest.raises(ValueError, match="Unknown teacher variant 'sloppy'"):
        CollectionPlan(TASK, 1, "state", "local/x", variant="sloppy")
    with pytest.raises(ValueError, match="physx_cpu simulates one env"):
        CollectionPlan(TASK, 1, "state", "local/x", num_envs=4)
    with pytest.raises(ValueError, match="multiple of num_envs"):
        CollectionPlan(TASK, 1, "state", "local/x", sim_backend="gpu", num_envs=4, shard_size=6)
    with pytest.raises(ValueError, match="num_demos must be >= 1"):
        CollectionPlan(TASK, 0, "state", "local/x")


def test_failing_expert_stops_with_a_clear_error(tmp_path):
    # Success would have to hold 200 more steps inside a 100-step budget: no episode is ever kept.
    plan = CollectionPlan(TASK, 1, "state", "local/x", max_attempts=2, shard_size=1, hold_steps=200)
    with pytest.raises(RuntimeError, match="Only 0/1 demos after 2 seeds"):
        collect_demos(plan, tmp_path / "fail", progress=False)
    assert not (tmp_path / "fail").exists()
    assert parts_dir(tmp_path / "fail").exists(), "complete shards are kept for --resume"
