"""The user's path through LeRobot's real command lines: lerobot-train discovers the plugin, trains
MAGIC for 5 steps on the shipped demos, and lerobot-eval rolls the checkpoint out in ManiSkill."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import TINY_POLICY_CLI

BIN = Path(sys.executable).parent
ENV = dict(os.environ, HF_HUB_OFFLINE="1")


@pytest.fixture(scope="module")
def trained_checkpoint(tmp_path_factory, state_dataset_root):
    out = tmp_path_factory.mktemp("train") / "run"
    cmd = [str(BIN / "lerobot-train"), "--policy.type=magic", "--dataset.repo_id=local/pickcube_state",
           f"--dataset.root={state_dataset_root}", f"--output_dir={out}", "--steps=5", "--batch_size=4",
           "--num_workers=0", "--save_freq=5", "--log_freq=1", "--policy.push_to_hub=false",
           "--wandb.enable=false", *TINY_POLICY_CLI]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    log = proc.stdout + proc.stderr
    assert "step:5 " in log and "teacher/infonce_loss" in log and "coupling/beta_mean" in log
    return out / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_writes_a_loadable_checkpoint(trained_checkpoint):
    import lerobot_policy_magic  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    files = {p.name for p in trained_checkpoint.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json"} <= files
    assert json.loads((trained_checkpoint / "config.json").read_text())["type"] == "magic"
    # lerobot-train took MAGIC's optimiser preset, fused AdamW, and saved it under its registered name
    optimizer = json.loads((trained_checkpoint / "train_config.json").read_text())["optimizer"]
    assert optimizer["type"] == "magic_adamw" and optimizer["fused"] is True
    policy = MagicPolicy.from_pretrained(trained_checkpoint)
    assert policy.num_updates.item() == 5  # update() ran after every optimizer step
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(trained_checkpoint))
    obs = pre({"observation.state": torch.zeros(18), "observation.environment_state": torch.zeros(10),
               "observation.tcp_pose": torch.tensor([0.0, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0])})
    assert post(policy.select_action(obs)).shape == (1, 7)


def test_lerobot_eval_runs_two_episodes_in_maniskill(trained_checkpoint, tmp_path):
    cmd = [str(BIN / "lerobot-eval"), "--env.type=maniskill", "--env.task=PickCube-v1",
           f"--policy.path={trained_checkpoint}", "--eval.n_episodes=2", "--eval.batch_size=1",
           "--env.episode_length=20", "--env.render_size=64", "--policy.device=cpu", f"--output_dir={tmp_path}"]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads((tmp_path / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 2 and 0.0 <= overall["pc_success"] <= 100.0


def test_magic_finetune_continues_a_lerobot_train_checkpoint(trained_checkpoint, tmp_path):
    """--policy.path takes lerobot-train's checkpoint; the game's own checkpoint is again a LeRobot policy."""
    from game_helpers import TINY_GAME

    out = tmp_path / "game"
    flags = {**TINY_GAME, "env_steps": 64, "learning_starts": 16}
    cmd = [str(BIN / "magic-finetune"), f"--policy.path={trained_checkpoint}", f"--output_dir={out}",
           "--env.max_episode_steps=32", *[f"--{k}={v}" for k, v in flags.items()]]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps"] == 64 and summary["preset"] == "A0"
    import lerobot_policy_magic  # noqa: F401
    from lerobot_policy_magic import MagicPolicy

    tuned_path = out / "checkpoints" / "last" / "pretrained_model"
    tuned = MagicPolicy.from_pretrained(tuned_path)
    from lerobot.policies.factory import make_pre_post_processors

    pre, post = make_pre_post_processors(tuned.config, pretrained_path=str(tuned_path))  # what lerobot-eval loads
    obs = pre({"observation.state": torch.zeros(18), "observation.environment_state": torch.zeros(10),
               "observation.tcp_pose": torch.tensor([0.0, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0])})
    assert post(tuned.select_action(obs)).shape == (1, 7)
    start = MagicPolicy.from_pretrained(trained_checkpoint)
    assert tuned.config.hidden_dim == start.config.hidden_dim == 32  # the checkpoint's architecture
    assert tuned.config.warmup_steps == 4  # the game's warm-up, not the offline one
    assert not torch.equal(tuned.brain.velocity.net[0].weight, start.brain.velocity.net[0].weight)
    again = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=120)
    assert again.returncode != 0 and "not empty" in again.stderr  # never overwrites a run silently
