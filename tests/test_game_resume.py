"""magic-finetune survives kill -9: resume reaches the same final step and every checkpoint loads."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from game_helpers import tiny_game_cli
from lerobot_magic.game.checkpoint import PRETRAINED, load_game_state

TOTAL = 480


def finetune(out: Path, *extra: str) -> list[str]:
    return [str(Path(sys.executable).with_name("magic-finetune")),
            *tiny_game_cli(out, env_steps=TOTAL, save_freq=64, rerun="save"), *extra]


def test_kill_minus_9_then_resume(tmp_path):
    out = tmp_path / "game"
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    proc = subprocess.Popen(finetune(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                            start_new_session=True)
    last = out / "checkpoints" / "last"
    deadline = time.time() + 240
    while not last.exists():
        assert proc.poll() is None, f"magic-finetune ended before its first checkpoint:\n{proc.stderr.read().decode()[-3000:]}"
        assert time.time() < deadline, "no checkpoint within 240 s"
        time.sleep(0.2)
    time.sleep(random.uniform(0.0, 3.0))  # a random moment: mid-segment, mid-update or mid-save
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = load_game_state(last.resolve())["state"]["env_step"]
    assert killed_at < TOTAL, "the run finished before the kill; the test would prove nothing"

    done = subprocess.run(finetune(out, "--resume=true"), capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "resumed from" in done.stdout + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps"] == TOTAL
    import lerobot_policy_magic  # noqa: F401
    from lerobot_policy_magic import MagicPolicy

    checkpoints = sorted(p for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    assert checkpoints[-1].name == f"{TOTAL:09d}" and last.resolve() == checkpoints[-1]
    for checkpoint in checkpoints:
        state = load_game_state(checkpoint)
        assert state["state"]["env_step"] == int(checkpoint.name)
        MagicPolicy.from_pretrained(checkpoint / PRETRAINED)
    assert not list((out / "checkpoints").glob(".tmp-*"))
    steps = [json.loads(line)["env_step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and steps[-1] <= TOTAL  # rows after the checkpoint were dropped on resume
    assert (out / f"game_from_{killed_at:09d}.rrd").exists()  # a resumed run records into its own .rrd
