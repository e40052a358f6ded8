"""Migrations of datasets recorded by earlier versions of this project.

`canonicalise_roll`: datasets recorded before issue 9 store the pd_ee_pose roll on atan2's branch
(-pi, pi], where a top-down grasp (roll near +-pi) jumps between +pi and -pi from frame to frame.
The migration rewrites the action column with the roll on [0, 2 pi) (`segments.canonical_euler`):
the same rotation matrices, so pd_ee_pose executes exactly what was recorded, but a continuous
quantity for LeRobot's mean/std normalisation. Every other column is copied unchanged; statistics
are recomputed by LeRobot. The new dataset is written beside the old one and swapped in by rename.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_magic.data.recorder import COLLECTION_INFO, EPISODE_SEED, DemoRecorder
from lerobot_magic.envs.maniskill import ACTION
from lerobot_magic.segments import ACTION_DIM, ROLL_LOW, canonical_euler

# Columns LeRobot adds itself; a recorder declares none of them.
_LEROBOT_COLUMNS = {"timestamp", "frame_index", "episode_index", "index", "task_index"}


def canonicalise_roll(root: str | Path, output: str | Path | None = None, progress: bool = True) -> dict:
    """Rewrite `root` (or write `output`) with the roll on [0, 2 pi). Returns what changed."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_magic.runtime import video_backend

    root = Path(root).resolve()
    if not (root / "meta" / "info.json").exists():
        raise FileNotFoundError(f"no LeRobotDataset at {root} (meta/info.json missing)")
    info = json.loads((root / "meta" / "info.json").read_text())
    features = {k: v for k, v in info["features"].items() if k not in _LEROBOT_COLUMNS}
    names = features.get(ACTION, {}).get("names") or []
    if features.get(ACTION, {}).get("shape") != [ACTION_DIM] or list(names[3:6]) != ["roll", "pitch", "yaw"]:
        raise ValueError(f"{root}: 'action' must be pd_ee_pose targets (x, y, z, roll, pitch, yaw, gripper); "
                         f"has shape {features.get(ACTION, {}).get('shape')} and names {names}")
    for spec in features.values():
        spec["shape"] = tuple(spec["shape"])
    collection_path = root / COLLECTION_INFO
    extra = json.loads(collection_path.read_text()) if collection_path.exists() else {}
    extra["action_roll_range"] = [ROLL_LOW, ROLL_LOW + 2 * np.pi]

    dataset = LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())
    rows = dataset.hf_dataset
    episodes = np.asarray(rows["episode_index"])
    task_of = {int(i): t for t, i in zip(dataset.meta.tasks.index, dataset.meta.tasks["task_index"])}
    in_place = output is None
    target = root.parent / f".{root.name}.migrated" if in_place else Path(output).resolve()
    if in_place:
        shutil.rmtree(target, ignore_errors=True)  # a leftover of an interrupted migration
    first_task = task_of[int(rows[0]["task_index"])]
    changed, total = 0, 0
    with DemoRecorder(target, dataset.repo_id, features, first_task, fps=dataset.fps,
                      robot_type=info.get("robot_type") or "panda", extra_info=extra) as recorder:
        for episode in tqdm(np.unique(episodes), desc=f"migrate {root.name}", disable=not progress):
            idx = np.nonzero(episodes == episode)[0].tolist()
            episode_rows = rows.select(idx)
            frames = {}
            for key, spec in features.items():
                column = episode_rows[key]
                if spec["dtype"] in ("image", "video"):
                    frames[key] = np.stack([_image_hwc_uint8(img) for img in column])
                else:
                    frames[key] = np.asarray(column).reshape(len(idx), *spec["shape"])
            old = torch.as_tensor(frames[ACTION], dtype=torch.float32)
            changed += int((canonical_euler(old)[..., 3] != old[..., 3]).sum())
            total += len(idx)
            recorder.task_description = task_of[int(rows[idx[0]]["task_index"])]
            seed = int(np.asarray(frames.pop(EPISODE_SEED)).reshape(-1)[0]) if EPISODE_SEED in frames else int(episode)
            recorder.add_episode(frames, seed=seed)
    if in_place:
        backup = root.parent / f".{root.name}.before-migration"
        shutil.rmtree(backup, ignore_errors=True)
        root.rename(backup)
        target.rename(root)
        shutil.rmtree(backup)
    return {"root": str(root if in_place else target), "frames": total, "rolls_rewrapped": changed}


def _image_hwc_uint8(img) -> np.ndarray:
    """A stored camera frame as (H, W, 3) uint8: LeRobot serves PNG frames as (3, H, W) floats in [0, 1]
    (exactly k / 255, so rounding back is lossless), plain `datasets` as PIL images."""
    if isinstance(img, torch.Tensor):
        return (img.permute(1, 2, 0) * 255).round().to(torch.uint8).numpy()
    return np.asarray(img.convert("RGB"))
