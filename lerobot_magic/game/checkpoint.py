"""Atomic game checkpoints: output_dir/checkpoints/<env_step>/ and a `last` link, like lerobot-train.

    pretrained_model/   the policy in LeRobot format (config, weights, processors): lerobot-eval loads it
    game_state.pt       optimizers, schedules, RNG states, counters, both replay buffers, eval history
Each checkpoint is written into a hidden sibling and renamed into place, then `last` is swapped by
renaming a fresh link over it, so a kill at any moment leaves the previous checkpoint whole.
The replay is saved whole (the online buffer and the interventions added to D_E): without it a
resumed run would restart from an empty buffer, a different game from the one that was stopped.
"""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import numpy as np
import torch

PRETRAINED = "pretrained_model"
GAME_STATE = "game_state.pt"


def checkpoints_dir(output_dir: Path) -> Path:
    return Path(output_dir) / "checkpoints"


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def save_checkpoint(output_dir: Path, env_step: int, policy, preprocessor, postprocessor, game_state: dict) -> Path:
    root = checkpoints_dir(output_dir)
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"{env_step:09d}"
    tmp = root / f".tmp-{env_step:09d}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    model_dir = tmp / PRETRAINED
    policy.save_pretrained(model_dir)
    preprocessor.save_pretrained(model_dir)
    postprocessor.save_pretrained(model_dir)
    torch.save({**game_state, "rng": rng_state()}, tmp / GAME_STATE)
    if final.exists():  # the same step saved again (the final checkpoint of a resumed run)
        shutil.rmtree(final)
    os.replace(tmp, final)
    link_tmp = root / f".last-{os.getpid()}"
    if link_tmp.is_symlink() or link_tmp.exists():
        link_tmp.unlink()
    os.symlink(final.name, link_tmp)
    os.replace(link_tmp, root / "last")
    return final


def last_checkpoint(output_dir: Path) -> Path | None:
    link = checkpoints_dir(output_dir) / "last"
    return link.resolve() if link.exists() else None


def remove_partial(output_dir: Path) -> None:
    """Delete what a killed save left behind (hidden temp folders and links)."""
    root = checkpoints_dir(output_dir)
    if not root.exists():
        return
    for path in root.glob(".tmp-*"):
        shutil.rmtree(path, ignore_errors=True)
    for path in root.glob(".last-*"):
        path.unlink(missing_ok=True)


def load_game_state(checkpoint: Path) -> dict:
    path = Path(checkpoint) / GAME_STATE
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {str(checkpoint)!r} has no {GAME_STATE}; it is not a magic-finetune checkpoint")
    return torch.load(path, weights_only=False)
