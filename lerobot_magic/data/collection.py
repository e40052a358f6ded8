"""Scripted-expert demo collection: parallel over processes (CPU sim) or batched (GPU sim), resumable.

The seeds are cut into shards of `shard_size` consecutive seeds. A shard is collected by one process into
its own small LeRobotDataset under `.<output>.parts/shard-NNNNN/` (written by `DemoRecorder`: temp folder,
then rename), and is complete once its result file `shard-NNNNN.json` exists (written after the rename, by
rename too). An interruption therefore loses at most the shards in flight; `resume=True` keeps every
complete shard and collects the rest. When the complete shards 0..m hold `num_demos` kept episodes, they
are merged in seed order with LeRobot's `aggregate_datasets`, trimmed to exactly `num_demos`, and the
result is renamed to the output root. The dataset is thus "the first num_demos successful seeds",
whatever the number of workers and however often the run was interrupted.

Frame t holds the observation *before* action t, the action, and what followed it (`next.reward`,
`next.success`, `next.done`), which is how LeRobot's own datasets are laid out.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_magic.data.recorder import (
    COLLECTION_INFO,
    NEXT_DENSE_REWARD,
    NEXT_DONE,
    NEXT_REWARD,
    NEXT_SUCCESS,
    DemoRecorder,
    dataset_features,
)
from lerobot_magic.envs.maniskill import ACTION, CONTROL_MODE, OBS_IMAGES_PREFIX, ObservationAdapter, make_maniskill_env, task_spec

PLAN_FILE = "plan.json"


@dataclass(frozen=True)
class CollectionPlan:
    """Everything that decides which episodes a collection records; a resumed run must match it exactly."""

    task: str
    num_demos: int
    obs_mode: str
    repo_id: str
    seed: int = 0  # seeds seed, seed + 1, ... in order; failed attempts consume their seed
    sim_backend: str = "cpu"  # "cpu" (physx_cpu, one env per process) or "gpu" (physx_cuda, batched)
    num_envs: int = 1  # envs stepped together in one process (gpu only)
    shard_size: int = 0  # seeds per shard, the unit of parallel work and of resumption; 0: min(10, num_demos)
    hold_steps: int = 5  # an episode ends once success has held this many more steps
    variant: str = "clean"  # teacher variant (lerobot_magic.experts.variants.VARIANTS)
    variant_seed: int = 0
    keep_failed: bool = False  # also record episodes that never succeed (next.success stays false)
    max_attempts: int | None = None  # give up after this many seeds (default 2 * num_demos + 10)

    def __post_init__(self):
        from lerobot_magic.experts.base import sim_backend_name
        from lerobot_magic.experts.variants import teacher_variant

        task_spec(self.task)
        teacher_variant(self.variant)
        if self.num_demos < 1:
            raise ValueError(f"num_demos must be >= 1; got {self.num_demos}")
        if self.obs_mode not in ("state", "rgb"):
            raise ValueError(f"obs_mode must be 'state' or 'rgb'; got {self.obs_mode!r}")
        if sim_backend_name(self.sim_backend) == "physx_cpu" and self.num_envs != 1:
            raise ValueError("physx_cpu simulates one env per process; use num_envs 1 and several workers, or the gpu backend")
        if self.shard_size < 0 or self.seeds_per_shard % self.num_envs:
            raise ValueError(f"shard_size ({self.shard_size}) must be a multiple of num_envs ({self.num_envs})")

    @property
    def seeds_per_shard(self) -> int:
        return self.shard_size or max(self.num_envs, min(10, self.num_demos))

    @property
    def attempts_limit(self) -> int:
        return self.max_attempts or 2 * self.num_demos + 10

    @property
    def max_shards(self) -> int:
        return math.ceil(self.attempts_limit / self.seeds_per_shard)

    def shard_seeds(self, shard: int) -> list[int]:
        first = self.seed + shard * self.seeds_per_shard
        return list(range(first, first + self.seeds_per_shard))


def parts_dir(output: str | Path) -> Path:
    root = Path(output).resolve()
    return root.parent / f".{root.name}.parts"


class ShardCollector:
    """One env + expert, reused for every shard a process collects."""

    def __init__(self, plan: CollectionPlan):
        from lerobot_magic.experts.base import make_expert, sim_backend_name
        from lerobot_magic.experts.variants import make_variant_expert, teacher_variant

        self.plan = plan
        self.spec = task_spec(plan.task)
        self.variant = teacher_variant(plan.variant)
        self.keep_failed = plan.keep_failed or self.variant.keep_failed
        self.backend = sim_backend_name(plan.sim_backend)
        self.env = make_maniskill_env(plan.task, plan.obs_mode, num_envs=plan.num_envs, sim_backend=self.backend,
                                      max_episode_steps=self.spec.max_episode_steps)
        self.adapter = ObservationAdapter(self.env, plan.task, plan.obs_mode)
        self.expert = make_variant_expert(make_expert(plan.task), self.variant, plan.variant_seed,
                                          self.spec.max_episode_steps)
        obs, _ = self.env.reset(seed=self._reset_seed(plan.shard_seeds(0)[: plan.num_envs]))
        camera_shapes = {
            key[len(OBS_IMAGES_PREFIX):]: shape
            for key, shape in self.adapter.feature_shapes(obs).items()
            if key.startswith(OBS_IMAGES_PREFIX)
        }
        self.features = dataset_features(plan.obs_mode, camera_shapes, plan.task)

    def _reset_seed(self, seeds: list[int]):
        return seeds if self.plan.num_envs > 1 else seeds[0]

    def close(self) -> None:
        self.env.close()

    def collect_shard(self, shard: int, parts: Path) -> dict:
        """Roll out the shard's seeds, write the kept episodes as a dataset, then the result file."""
        started = time.time()
        seeds = self.plan.shard_seeds(shard)
        name = f"shard-{shard:05d}"
        dataset_root = parts / name
        if dataset_root.exists():  # renamed into place but the result file never written: redo
            shutil.rmtree(dataset_root)
        kept: list[tuple[int, dict, bool]] = []
        for start in range(0, len(seeds), self.plan.num_envs):
            batch = seeds[start:start + self.plan.num_envs]
            obs, _ = self.env.reset(seed=self._reset_seed(batch))
            self.expert.reset()
            self.expert.seed(batch, self.env.unwrapped.device)
            episodes = rollout_batch(self.env, obs, self.adapter, self.expert, self.spec.max_episode_steps,
                                     self.plan.hold_steps, self.keep_failed)
            kept += [(s, ep, success) for s, (ep, success) in zip(batch, episodes) if ep is not None]
        frames = 0
        if kept:
            with DemoRecorder(dataset_root, self.plan.repo_id, self.features, self.spec.description,
                              robot_type=self.spec.robot_uid) as recorder:
                for seed, episode, _ in kept:
                    recorder.add_episode(episode, seed)
                    frames += len(episode[ACTION])
        result = {
            "shard": shard,
            "seeds": seeds,
            "kept_seeds": [s for s, _, _ in kept],
            "kept_success": [bool(ok) for _, _, ok in kept],
            "successes": sum(ok for _, _, ok in kept),
            "frames": frames,
            "seconds": time.time() - started,
        }
        _write_json_atomic(parts / f"{name}.json", result)
        return result


def rollout_batch(env, obs, adapter, expert, max_steps: int, hold_steps: int, keep_failed: bool = False
                  ) -> list[tuple[dict | None, bool]]:
    """Step all envs together; per env (episode arrays with a time axis, succeeded). An episode ends once
    success has held `hold_steps` more steps; one that never gets there is None, or, with `keep_failed`,
    its full `max_steps` frames."""
    n = env.unwrapped.num_envs
    steps: list[dict[str, np.ndarray]] = []
    success_streak = np.zeros(n, dtype=int)
    length = np.zeros(n, dtype=int)  # 0 = did not finish within max_steps
    active = np.ones(n, dtype=bool)
    for t in range(max_steps):
        observation = adapter(obs)  # before the action
        action = expert.act(env)
        obs, _, _, _, info = env.step(action)
        success = info["success"].cpu().numpy().astype(bool).reshape(n)
        dense = env.unwrapped.compute_normalized_dense_reward(obs=obs, action=action, info=info)
        recorded = expert.recorded(action)
        steps.append({**observation, ACTION: recorded.cpu().numpy().astype(np.float32), NEXT_SUCCESS: success,
                      NEXT_DENSE_REWARD: dense.cpu().numpy().astype(np.float32).reshape(n, 1)})
        success_streak = np.where(success, success_streak + 1, 0)
        finished = active & (success_streak > hold_steps)
        length[finished] = t + 1
        active &= ~finished
        if not active.any():
            break
    episodes: list[tuple[dict | None, bool]] = []
    for i in range(n):
        succeeded = length[i] > 0
        T = int(length[i]) if succeeded else (len(steps) if keep_failed else 0)
        if T == 0:
            episodes.append((None, False))
            continue
        episode = {key: np.stack([steps[t][key][i] for t in range(T)]) for key in steps[0]}
        done = np.zeros((T, 1), dtype=bool)
        done[-1] = True  # end of the recorded episode: success held, or the step budget ran out
        episode[NEXT_SUCCESS] = episode[NEXT_SUCCESS].reshape(T, 1)
        episode[NEXT_REWARD] = episode[NEXT_SUCCESS].astype(np.float32)
        episode[NEXT_DONE] = done
        episodes.append((episode, bool(succeeded)))
    return episodes


# One collector per worker process, built once by the pool initializer (the env takes seconds to start).
_WORKER: ShardCollector | None = None


def _init_worker(plan: dict) -> None:
    global _WORKER
    _WORKER = ShardCollector(CollectionPlan(**plan))


def _collect_in_worker(shard: int, parts: str) -> dict:
    return _WORKER.collect_shard(shard, Path(parts))


def collect_demos(
    plan: CollectionPlan,
    output: str | Path,
    workers: int = 1,
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Collect `plan.num_demos` kept episodes into a LeRobotDataset v3 at `output` (see the module doc).

    `workers` > 1 runs that many processes (CPU sim); `resume` continues an interrupted collection of the
    same plan. Returns a summary: demos, attempts, success rate, frames, seconds, demos per minute.
    """
    from lerobot_magic.experts.base import sim_backend_name

    root = Path(output).resolve()
    if root.exists():
        raise FileExistsError(f"Output dataset root {str(root)!r} already exists; remove it or choose another --output.")
    if workers < 1:
        raise ValueError(f"workers must be >= 1; got {workers}")
    if workers > 1 and sim_backend_name(plan.sim_backend) != "physx_cpu":
        raise ValueError("the gpu backend batches envs in one process: use --num_envs, not --workers")
    parts = parts_dir(root)
    results = _open_parts(parts, plan, resume)
    started = time.time()
    resumed_demos = _kept_in_prefix(results, plan)[1]

    from tqdm import tqdm

    bar = tqdm(total=plan.num_demos, desc=f"{plan.task} {plan.obs_mode} {plan.variant}", unit="demo",
               disable=not progress, initial=min(resumed_demos, plan.num_demos))

    def record(result: dict) -> None:
        results[result["shard"]] = result
        kept = min(sum(len(r["kept_seeds"]) for r in results.values()), plan.num_demos)
        tried = sum(len(r["seeds"]) for r in results.values())
        succeeded = sum(r["successes"] for r in results.values())
        bar.update(kept - bar.n)
        minutes = (time.time() - started) / 60
        bar.set_postfix(success=f"{succeeded}/{tried} ({succeeded / max(tried, 1):.0%})",
                        demos_per_min=f"{(kept - resumed_demos) / max(minutes, 1e-9):.1f}")

    todo = (k for k in range(plan.max_shards) if k not in results)
    try:
        if workers == 1:
            collector = None
            try:
                while _kept_in_prefix(results, plan)[1] < plan.num_demos:
                    shard = next(todo, None)
                    if shard is None:
                        break
                    collector = collector or ShardCollector(plan)
                    record(collector.collect_shard(shard, parts))
            finally:
                if collector is not None:
                    collector.close()
        else:
            import multiprocessing

            # spawn, not fork: SAPIEN/Vulkan state does not survive a fork of a process that started it.
            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                     initializer=_init_worker, initargs=(dataclasses.asdict(plan),)) as pool:
                pending = set()
                try:
                    while _kept_in_prefix(results, plan)[1] < plan.num_demos:
                        while len(pending) < workers:
                            shard = next(todo, None)
                            if shard is None:
                                break
                            pending.add(pool.submit(_collect_in_worker, shard, str(parts)))
                        if not pending:
                            break
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for future in finished:
                            record(future.result())
                finally:
                    for future in pending:
                        future.cancel()
    finally:
        bar.close()

    prefix, kept = _kept_in_prefix(results, plan)
    if kept < plan.num_demos:
        tried = sum(len(r["seeds"]) for r in results.values())
        raise RuntimeError(
            f"Only {kept}/{plan.num_demos} demos after {tried} seeds (max_attempts {plan.attempts_limit}): the "
            f"expert is failing on {plan.task}. Complete shards are kept in {str(parts)!r}; rerun with --resume=true "
            "and a larger --max_attempts to continue."
        )
    seconds = time.time() - started
    summary = _merge(plan, [results[k] for k in range(prefix)], parts, root)
    shutil.rmtree(parts)
    summary.update(seconds=seconds, demos_per_minute=60.0 * (plan.num_demos - min(resumed_demos, plan.num_demos))
                   / max(seconds, 1e-9), workers=workers, resumed_demos=resumed_demos, root=str(root))
    return summary


def _open_parts(parts: Path, plan: CollectionPlan, resume: bool) -> dict[int, dict]:
    """Create the parts folder, or check an existing one belongs to `plan`; return its complete shards."""
    plan_file = parts / PLAN_FILE
    if parts.exists() and plan_file.exists():
        if not resume:
            raise FileExistsError(
                f"An interrupted collection is waiting in {str(parts)!r}; pass --resume=true to continue it, "
                "or delete that folder to start over."
            )
        stored = json.loads(plan_file.read_text())
        wanted = dataclasses.asdict(plan)
        differing = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
        if differing:
            details = ", ".join(f"{k}: stored {stored.get(k)!r} vs requested {wanted.get(k)!r}" for k in differing)
            raise ValueError(f"Cannot resume {str(parts)!r}: the plan differs ({details})")
    else:
        parts.mkdir(parents=True, exist_ok=True)
        _write_json_atomic(plan_file, dataclasses.asdict(plan))
    results = {}
    for result_file in sorted(parts.glob("shard-*.json")):
        result = json.loads(result_file.read_text())
        results[int(result["shard"])] = result
    # Leftovers of shards that were in flight: temp folders and datasets without a result file.
    for path in parts.iterdir():
        if path.name.startswith("."):
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        elif path.is_dir() and int(path.name.split("-")[1]) not in results:
            shutil.rmtree(path)
    return results


def _kept_in_prefix(results: dict[int, dict], plan: CollectionPlan) -> tuple[int, int]:
    """(m, kept): the complete shards 0..m-1 that are needed, and the episodes they hold."""
    kept = 0
    for shard in range(plan.max_shards):
        if shard not in results:
            return shard, kept
        kept += len(results[shard]["kept_seeds"])
        if kept >= plan.num_demos:
            return shard + 1, kept
    return plan.max_shards, kept


def _merge(plan: CollectionPlan, shards: list[dict], parts: Path, root: Path) -> dict:
    """Aggregate the shards in seed order, trim to num_demos, add the sidecar, rename to `root`."""
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_tools import delete_episodes
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_magic.runtime import video_backend

    from lerobot_magic.experts.base import make_expert, sim_backend_name
    from lerobot_magic.experts.variants import teacher_variant

    with_data = [s for s in shards if s["kept_seeds"]]
    stamp = f"{os.getpid()}-{time.time_ns()}"
    merged = root.parent / f".{root.name}.merge-{stamp}"
    trimmed = root.parent / f".{root.name}.trim-{stamp}"
    try:
        aggregate_datasets([plan.repo_id] * len(with_data), plan.repo_id,
                           roots=[parts / f"shard-{s['shard']:05d}" for s in with_data], aggr_root=merged)
        seeds = [seed for s in with_data for seed in s["kept_seeds"]]
        success = [ok for s in with_data for ok in s["kept_success"]]
        final = merged
        if len(seeds) > plan.num_demos:
            dataset = LeRobotDataset(plan.repo_id, root=merged, video_backend=video_backend())
            delete_episodes(dataset, list(range(plan.num_demos, len(seeds))), output_dir=trimmed, repo_id=plan.repo_id)
            shutil.rmtree(merged)
            final = trimmed
        seeds, success = seeds[: plan.num_demos], success[: plan.num_demos]
        spec = task_spec(plan.task)
        variant = teacher_variant(plan.variant)
        tried = sum(len(s["seeds"]) for s in shards)
        info = {
            "env_id": spec.env_id,
            "control_mode": CONTROL_MODE,
            "obs_mode": plan.obs_mode,
            "expert": make_expert(plan.task).name,
            "variant": variant.to_dict(),
            "variant_seed": plan.variant_seed,
            "sim_backend": sim_backend_name(plan.sim_backend),
            "num_envs": plan.num_envs,
            "hold_steps": plan.hold_steps,
            "max_episode_steps": spec.max_episode_steps,
            "frame": "robot base",
            # On physx_cuda sub-scenes are sampled from one torch RNG seeded by the batch's first seed,
            # so a stored seed replays its episode only with the same batch of seeds.
            "seed_replay": "gym reset(seed=episode_seed)" if plan.num_envs == 1
            else f"batch reset(seed=list) of {plan.num_envs}",
            "seeds_tried": tried,
            "expert_success_rate": sum(s["successes"] for s in shards) / max(tried, 1),
            "episodes": [{"episode_index": i, "seed": s, "success": ok} for i, (s, ok) in enumerate(zip(seeds, success))],
        }
        (final / COLLECTION_INFO).write_text(json.dumps(info, indent=4))
        frames = json.loads((final / "meta" / "info.json").read_text())["total_frames"]
        if root.exists():
            raise FileExistsError(f"Output dataset root {str(root)!r} appeared while collecting")
        os.replace(final, root)
    finally:
        for leftover in (merged, trimmed):
            if leftover.exists():
                shutil.rmtree(leftover, ignore_errors=True)
    return {
        "demos": len(seeds),
        "successful_demos": int(sum(success)),
        "attempts": tried,
        "success_rate": info["expert_success_rate"],
        "frames": int(frames),
    }


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)
