"""Expert demonstrations straight into a LeRobotDataset v3.

`collect_demos` rolls a scripted expert out in ManiSkill (batched over `num_envs`), keeps the
successful episodes and hands them to `DemoRecorder`, which owns the dataset on disk. The dataset is
built in a hidden sibling folder and renamed into place only after `finalize()`, so an interrupted or
failed collection never leaves a half-written dataset at the requested root.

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

from lerobot_magic.envs.maniskill import (
    ACTION,
    CONTROL_MODE,
    OBS_ENV_STATE,
    OBS_IMAGES_PREFIX,
    OBS_STATE,
    OBS_TCP_POSE,
    ObservationAdapter,
    make_maniskill_env,
    task_spec,
)

FPS = 20  # ManiSkill's control frequency for PickCube (sim 100 Hz, control 20 Hz)
ROBOT_TYPE = "panda"
EPISODE_SEED = "episode_seed"
COLLECTION_INFO = "meta/magic_collection.json"
NEXT_REWARD, NEXT_DONE, NEXT_SUCCESS = "next.reward", "next.done", "next.success"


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
        self.extra_info = extra_info or {}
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

    def add_episode(self, frames: dict[str, np.ndarray], seed: int) -> None:
        """One episode: every declared feature except `episode_seed` as an array with a leading time axis."""
        missing = set(self.features) - set(frames) - {EPISODE_SEED}
        if missing:
            raise KeyError(f"episode lacks features {sorted(missing)}")
        length = len(frames[ACTION])
        for t in range(length):
            frame = {key: np.asarray(frames[key][t], dtype=_numpy_dtype(spec)) for key, spec in self.features.items() if key != EPISODE_SEED}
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


def collect_demos(
    task: str,
    num_demos: int,
    obs_mode: str,
    output: str | Path,
    repo_id: str,
    seed: int = 0,
    sim_backend: str = "cpu",
    num_envs: int = 1,
    hold_steps: int = 5,
    max_attempts: int | None = None,
    progress: bool = True,
) -> dict:
    """Roll the task's scripted expert out until `num_demos` successful episodes are recorded.

    Episode k of the run uses seed `seed + k` (failed attempts consume their seed). An episode ends
    once success has held for `hold_steps` further steps (1 + hold_steps successful frames in a row;
    a passing moment of "success", e.g. the arm pausing while the goal happens to be at the cube,
    does not end it), and is dropped if that does not happen within the task's step budget.
    Envs run in lock-step batches of `num_envs`, reset with a seed list.
    Returns a summary: demos, attempts, success rate, frames, seconds.
    """
    from tqdm import tqdm

    from lerobot_magic.experts.base import make_expert, sim_backend_name

    spec = task_spec(task)
    backend = sim_backend_name(sim_backend)
    if backend == "physx_cpu" and num_envs != 1:
        raise ValueError("physx_cpu simulates one env per process; use --num-envs 1 (or --sim-backend gpu)")
    max_attempts = max_attempts or 2 * num_demos + 10
    max_steps = spec.max_episode_steps

    # The output check comes before the (slow) env start so a wrong --output fails at once.
    root = Path(output)
    if root.exists():
        raise FileExistsError(
            f"Output dataset root {str(root.resolve())!r} already exists; LeRobotDataset.create needs a fresh folder."
        )
    env = make_maniskill_env(task, obs_mode, num_envs=num_envs, sim_backend=backend, max_episode_steps=max_steps)
    adapter = ObservationAdapter(env, task, obs_mode)
    expert = make_expert(task)
    started = time.time()
    attempts = kept = frames_written = 0
    try:
        obs, _ = env.reset(seed=seed if num_envs == 1 else [seed + i for i in range(num_envs)])
        camera_shapes = {
            key[len(OBS_IMAGES_PREFIX):]: shape
            for key, shape in adapter.feature_shapes(obs).items()
            if key.startswith(OBS_IMAGES_PREFIX)
        }
        features = dataset_features(obs_mode, camera_shapes, task)
        extra_info = {
            "env_id": spec.env_id,
            "control_mode": CONTROL_MODE,
            "obs_mode": obs_mode,
            "expert": expert.name,
            "sim_backend": backend,
            "num_envs": num_envs,
            "hold_steps": hold_steps,
            "max_episode_steps": max_steps,
            "frame": "robot base",
            # On physx_cuda PickCube samples every sub-scene from one torch RNG seeded by the batch's
            # first seed, so a stored seed replays its episode only with the same batch of seeds.
            "seed_replay": "gym reset(seed=episode_seed)" if num_envs == 1 else f"batch reset(seed=list) of {num_envs}",
        }
        with DemoRecorder(output, repo_id, features, spec.description, extra_info=extra_info) as recorder:
            bar = tqdm(total=num_demos, desc=f"{task} {obs_mode} demos", unit="demo", disable=not progress)
            next_seed = seed
            while kept < num_demos:
                if attempts >= max_attempts:
                    raise RuntimeError(
                        f"Only {kept}/{num_demos} successful demos after {attempts} attempts; the expert is failing"
                    )
                seeds = [next_seed + i for i in range(num_envs)]
                next_seed += num_envs
                obs, _ = env.reset(seed=seeds if num_envs > 1 else seeds[0])
                expert.reset()
                episodes = _rollout_batch(env, obs, adapter, expert, max_steps, hold_steps)
                for seed_i, episode in zip(seeds, episodes):
                    if kept >= num_demos or attempts >= max_attempts:
                        break
                    attempts += 1
                    if episode is None:
                        continue
                    recorder.add_episode(episode, seed_i)
                    kept += 1
                    frames_written += len(episode[ACTION])
                    bar.update(1)
                bar.set_postfix(success=f"{kept}/{attempts} ({kept / max(attempts, 1):.0%})")
            bar.close()
    finally:
        env.close()
    seconds = time.time() - started
    return {
        "demos": kept,
        "attempts": attempts,
        "success_rate": kept / max(attempts, 1),
        "frames": frames_written,
        "seconds": seconds,
        "demos_per_minute": 60.0 * kept / max(seconds, 1e-9),
        "root": str(Path(output).resolve()),
    }


def _rollout_batch(env, obs, adapter, expert, max_steps: int, hold_steps: int) -> list[dict | None]:
    """Step all envs together; return per env its episode (arrays with a time axis) or None on failure."""
    n = env.unwrapped.num_envs
    steps: list[dict[str, np.ndarray]] = []
    success_streak = np.zeros(n, dtype=int)
    length = np.zeros(n, dtype=int)  # 0 = did not finish within max_steps
    active = np.ones(n, dtype=bool)
    for t in range(max_steps):
        observation = adapter(obs)  # before the action
        action = expert.act(env)
        obs, _, _, _, info = env.step(action)
        success = info["success"].cpu().numpy().astype(bool)
        steps.append({**observation, ACTION: action.cpu().numpy().astype(np.float32), NEXT_SUCCESS: success})
        success_streak = np.where(success, success_streak + 1, 0)
        finished = active & (success_streak > hold_steps)
        length[finished] = t + 1
        active &= ~finished
        if not active.any():
            break
    episodes: list[dict | None] = []
    for i in range(n):
        T = int(length[i])
        if T == 0:
            episodes.append(None)  # no held success within the step budget
            continue
        episode = {key: np.stack([steps[t][key][i] for t in range(T)]) for key in steps[0]}
        done = np.zeros((T, 1), dtype=bool)
        done[-1] = True
        episode[NEXT_SUCCESS] = episode[NEXT_SUCCESS].reshape(T, 1)
        episode[NEXT_REWARD] = episode[NEXT_SUCCESS].astype(np.float32)
        episode[NEXT_DONE] = done
        episodes.append(episode)
    return episodes
