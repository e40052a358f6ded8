"""Expert demonstrations straight into a LeRobotDataset v3.

`DemoRecorder` owns a dataset on disk: it is built in a hidden sibling folder and renamed into place
only after `finalize()`, so an interrupted or failed recording never leaves a half-written dataset at
the requested root. `collection.py` (scripted experts) and `convert_maniskill.py` (ManiSkill's own
trajectory files) feed it.

Frame t holds the observation *before* action t, the action, and what followed it
(`next.reward`, `next.success`, `next.done`), which is how LeRobot's own datasets are laid out.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_magic.segments import ACTION_DIM, ROLL_LOW, canonical_euler
from lerobot_magic.envs.maniskill import ACTION, OBS_ENV_STATE, OBS_IMAGES_PREFIX, OBS_STATE, OBS_TCP_POSE, task_spec

FPS = 20  # ManiSkill's control frequency for all nine tasks (sim 100 Hz, control 20 Hz)
ROBOT_TYPE = "panda"
EPISODE_SEED = "episode_seed"
COLLECTION_INFO = "meta/magic_collection.json"
NEXT_REWARD, NEXT_DONE, NEXT_SUCCESS = "next.reward", "next.done", "next.success"
# ManiSkill's normalized dense reward after the step (in [0, 1], 1 at success), beside the sparse next.reward:
# the game's dense reward modes read it for the demo rows (game/segment_env.py::REWARD_MODES).
NEXT_DENSE_REWARD = "next.dense_reward"


def dataset_features(
    obs_mode: str, camera_shapes: dict[str, tuple[int, int, int]] | None = None, task: str = "PickCube-v1"
) -> dict:
    """LeRobot feature spec for demos of `task`. `camera_shapes`: camera name -> (H, W, 3), rgb mode only."""
    features = {
        OBS_STATE: {
            "dtype": "float32",
            "shape": (18,),
            "names": [f"qpos_{i}" for i in range(9)] + [f"qvel_{i}" for i in range(9)],
        },
        OBS_TCP_POSE: {"dtype": "float32", "shape": (7,), "names": ["x", "y", "z", "qw", "qx", "qy", "qz"]},
        ACTION: {"dtype": "float32", "shape": (7,), "names": ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]},
        NEXT_REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        NEXT_DENSE_REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        NEXT_DONE: {"dtype": "bool", "shape": (1,), "names": None},
        NEXT_SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
        EPISODE_SEED: {"dtype": "int64", "shape": (1,), "names": None},
    }
    if obs_mode == "state":
        spec = task_spec(task)
        features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (spec.env_state_dim,), "names": spec.env_state_names}
    elif obs_mode == "rgb":
        if not camera_shapes:
            raise ValueError("rgb mode needs the camera shapes")
        for cam, shape in camera_shapes.items():
            features[OBS_IMAGES_PREFIX + cam] = {
                "dtype": "image",
                "shape": tuple(shape),
                "names": ["height", "width", "channels"],
            }
    else:
        raise ValueError(f"obs_mode must be 'state' or 'rgb'; got {obs_mode!r}")
    return features


class DemoRecorder:
    """Writes whole episodes into a fresh LeRobotDataset at `root`; use as a context manager.

    On a clean exit the dataset is finalized and moved to `root`; on an exception the temporary
    folder is deleted and `root` is never created.
    """

    def __init__(
        self,
        root: str | Path,
        repo_id: str,
        features: dict,
        task_description: str,
        fps: int = FPS,
        robot_type: str = ROBOT_TYPE,
        extra_info: dict | None = None,
    ):
        self.root = Path(root).resolve()
        if self.root.exists():
            raise FileExistsError(
                f"Output dataset root {str(self.root)!r} already exists; LeRobotDataset.create needs a fresh "
                "folder. Remove it or choose another --output."
            )
        self.repo_id = repo_id
        self.features = features
        self.task_description = task_description
        self.fps = fps
        self.robot_type = robot_type
        self.extra_info = dict(extra_info or {})
        # pd_ee_pose targets are recorded with the roll on [0, 2 pi) (segments.canonical_euler); say so. Other
        # 7-D actions (LIBERO's OSC deltas, named dx ... drz) are written as they come.
        action = features.get(ACTION, {})
        names = action.get("names")
        self.ee_pose_actions = tuple(action.get("shape", ())) == (ACTION_DIM,) and (
            names is None or list(names)[3:6] == ["roll", "pitch", "yaw"])
        if self.ee_pose_actions:
            self.extra_info.setdefault("action_roll_range", [ROLL_LOW, ROLL_LOW + 2 * float(np.pi)])
        self._tmp_root = self.root.parent / f".{self.root.name}.tmp-{os.getpid()}-{time.time_ns()}"
        self.dataset = None
        self.num_episodes = 0

    def __enter__(self) -> "DemoRecorder":
        from datasets.utils.logging import disable_progress_bar
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        disable_progress_bar()  # one "Map" bar per saved episode would drown the collection bar
        self.root.parent.mkdir(parents=True, exist_ok=True)
        self.dataset = LeRobotDataset.create(
            repo_id=self.repo_id,
            fps=self.fps,
            features=self.features,
            root=self._tmp_root,
            robot_type=self.robot_type,
            use_videos=False,  # PNGs embedded in parquet: small, lossless, no codec needed to read back
        )
        return self

    def add_episode(self, frames: dict[str, np.ndarray], seed: int | None = None) -> None:
        """One episode: every declared feature except `episode_seed` as an array with a leading time axis;
        `seed` fills `episode_seed` where the features declare it."""
        missing = set(self.features) - set(frames) - {EPISODE_SEED}
        if missing:
            raise KeyError(f"episode lacks features {sorted(missing)}")
        length = len(frames[ACTION])
        if self.ee_pose_actions:
            # pd_ee_pose targets: roll on its continuous branch (segments.canonical_euler), same rotation
            frames = {**frames, ACTION: canonical_euler(torch.as_tensor(np.asarray(frames[ACTION], dtype=np.float32))).numpy()}
        for t in range(length):
            frame = {key: np.asarray(frames[key][t], dtype=_numpy_dtype(spec)) for key, spec in self.features.items() if key != EPISODE_SEED}
            if EPISODE_SEED in self.features:
                frame[EPISODE_SEED] = np.array([seed], dtype=np.int64)
            frame["task"] = self.task_description
            self.dataset.add_frame(frame)
        self.dataset.save_episode()
        self.num_episodes += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                if self.num_episodes == 0:
                    raise RuntimeError("No episode was recorded; refusing to write an empty dataset")
                self.dataset.finalize()
                self._remove_empty_image_dirs()
                self._write_extra_info()
                if self.root.exists():
                    raise FileExistsError(f"Output dataset root {str(self.root)!r} appeared while recording")
                os.replace(self._tmp_root, self.root)
        finally:
            if self._tmp_root.exists():
                if self.dataset is not None and exc_type is not None:
                    try:  # close open parquet writers before deleting their files
                        self.dataset.finalize()
                    except Exception:
                        pass
                shutil.rmtree(self._tmp_root, ignore_errors=True)

    def _remove_empty_image_dirs(self) -> None:
        # LeRobot leaves the (emptied) temporary PNG folders behind once images are embedded in parquet.
        images = self._tmp_root / "images"
        if images.is_dir() and not any(p.is_file() for p in images.rglob("*")):
            shutil.rmtree(images)

    def _write_extra_info(self) -> None:
        # A sidecar file, not a key in info.json: LeRobot warns about unknown DatasetInfo fields on load.
        if self.extra_info:
            (self._tmp_root / COLLECTION_INFO).write_text(json.dumps(self.extra_info, indent=4))


def read_collection_info(root: str | Path) -> dict:
    """How a dataset was collected (env, control mode, expert, seeds), as `collect_demos` stored it."""
    return json.loads((Path(root) / COLLECTION_INFO).read_text())


def _numpy_dtype(spec: dict):
    return {"float32": np.float32, "int64": np.int64, "bool": np.bool_, "image": np.uint8}[spec["dtype"]]
