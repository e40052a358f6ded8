"""CPU sim across processes: W worker processes, each a `SegmentEnv` with one physx_cpu env, behind
the same interface as one batched `SegmentEnv` with N = W sub-envs. A segment runs in all workers at
once (16 steps each), so the sim parallelises while the Learner waits, as in ManiSkill's CPU vector
envs; the expert lives in the worker next to its env (takeovers and lookaheads need the sim state).

`start_segment` / `finish_segment` split a segment in two, so the caller can work while the workers step:
the game runs its Learner and Teacher updates there (`GameEnvConfig.overlap_sim`), one core on the sim and
the rest on the math, as asynchronous actor-learner setups do.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback

import numpy as np

from lerobot_magic.game.segment_env import SegmentEnv, SegmentResult


def _worker(conn, env_kwargs: dict) -> None:
    import torch

    torch.set_num_threads(1)  # the parent's Learner owns the cores' math; workers only step the sim
    env = None
    try:
        env = SegmentEnv(**env_kwargs)
        conn.send(("ok", None))
        while True:
            command, args = conn.recv()
            if command == "close":
                break
            try:
                out = getattr(env, command)(*args)
                conn.send(("ok", (out, env.obs, env.drain_finished(), env.next_seed)))
            except Exception:  # noqa: BLE001 (sent to the parent, which raises it with the worker's traceback)
                conn.send(("error", traceback.format_exc()))
    except Exception:  # noqa: BLE001
        conn.send(("error", traceback.format_exc()))
    finally:
        if env is not None:
            env.close()
        conn.close()


def _concat(results: list[SegmentResult]) -> SegmentResult:
    fields = {name: np.concatenate([getattr(r, name) for r in results])
              for name in ("actions", "rewards", "success", "num_steps", "terminated", "truncated", "took_over",
                           "potential")}
    next_obs = {k: np.concatenate([r.next_obs[k] for r in results]) for k in results[0].next_obs}
    step_obs = {k: np.concatenate([r.step_obs[k] for r in results]) for k in results[0].step_obs}
    return SegmentResult(next_obs=next_obs, step_obs=step_obs, **fields)


class ProcessSegmentEnv:
    def __init__(self, num_workers: int, seeds: list[int] | None = None, **env_kwargs):
        if env_kwargs.get("num_envs", 1) != 1:
            raise ValueError("ProcessSegmentEnv runs one physx_cpu env per worker (num_envs=1)")
        seed = env_kwargs.pop("seed", 0)
        seeds = seeds or [seed + i for i in range(num_workers)]
        if len(seeds) != num_workers:
            raise ValueError(f"need one next seed per worker ({num_workers}); got {seeds}")
        ctx = mp.get_context("spawn")
        self.conns, self.procs = [], []
        for i in range(num_workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, {**env_kwargs, "seed": seeds[i], "seed_stride": num_workers}),
                               daemon=True)
            proc.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(proc)
        for conn in self.conns:
            self._receive(conn)
        self.num_envs = num_workers
        self.horizon = env_kwargs.get("horizon", 16)
        self.obs: dict[str, np.ndarray] = {}
        self.finished_episodes: list[dict] = []
        self._next_seeds = list(seeds)
        self._pending: str | None = None  # the command the workers are running, between _send and _collect

    @staticmethod
    def _receive(conn):
        status, payload = conn.recv()
        if status == "error":
            raise RuntimeError(f"a SegmentEnv worker failed:\n{payload}")
        return payload

    def _call(self, command: str, per_worker_args: list[tuple]) -> list:
        self._send(command, per_worker_args)
        return self._collect(command)

    def _send(self, command: str, per_worker_args: list[tuple]) -> None:
        if self._pending is not None:
            raise RuntimeError(f"{command!r} while {self._pending!r} is still running: call finish_segment() first")
        for conn, args in zip(self.conns, per_worker_args):
            conn.send((command, args))
        self._pending = command

    def _collect(self, command: str) -> list:
        self._pending = None
        outs = []
        for i, conn in enumerate(self.conns):
            out, obs, finished, next_seed = self._receive(conn)
            outs.append((out, obs))
            self.finished_episodes += finished
            self._next_seeds[i] = next_seed
        if command != "expert_lookahead":  # a lookahead leaves the envs where they were
            self.obs = {k: np.concatenate([obs[k] for _, obs in outs]) for k in outs[0][1]}
        return [out for out, _ in outs]

    @property
    def next_seeds(self) -> list[int]:
        return list(self._next_seeds)

    def reset(self) -> dict[str, np.ndarray]:
        self._call("reset", [()] * self.num_envs)
        return self.obs

    def run_segment(self, actions: np.ndarray, takeover: np.ndarray | None = None,
                    max_steps: int | None = None) -> SegmentResult:
        self.start_segment(actions, takeover, max_steps)
        return self.finish_segment()

    def start_segment(self, actions: np.ndarray, takeover: np.ndarray | None = None,
                      max_steps: int | None = None) -> None:
        """Send the segment to the workers and return at once; `obs` stays the pre-segment one until
        `finish_segment` collects the result."""
        takeover = np.zeros(self.num_envs, dtype=bool) if takeover is None else takeover
        self._send("run_segment", [(actions[i : i + 1], takeover[i : i + 1], max_steps) for i in range(self.num_envs)])

    def finish_segment(self) -> SegmentResult:
        if self._pending != "run_segment":
            raise RuntimeError("finish_segment() without a start_segment() in flight")
        return _concat(self._collect("run_segment"))

    def human_takeover(self) -> np.ndarray:
        return np.zeros(self.num_envs, dtype=bool)

    def expert_lookahead(self) -> SegmentResult:
        return _concat(self._call("expert_lookahead", [()] * self.num_envs))

    def drain_finished(self) -> list[dict]:
        out, self.finished_episodes = self.finished_episodes, []
        return out

    def close(self) -> None:
        for conn in self.conns:
            try:
                conn.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
        for proc in self.procs:
            proc.join(timeout=30)
            if proc.is_alive():
                proc.kill()
