"""`run_game`: the online game, from an offline checkpoint (or from scratch) to a fine-tuned policy.

Per decision: the Learner decides (Eye -> Brain -> Muscle), the expert may be asked (lookahead for the
oracle Teacher and DAgger's labels, a takeover for interventions), the env runs n_action_steps of the
segment (a takeover its whole segment), the transition goes to the online buffer (and to D_E when an
expert made it), rerun gets beta_t and the segment, then `updates_per_segment` Learner updates run
(per decision), each followed by N_T Teacher updates. With `--env.overlap_sim` (the default on physx_cpu)
those updates run while the segment steps in a worker process, on the rows before it.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Collection
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_magic.envs.libero import libero_task_id
from lerobot_magic.envs.maniskill import OBS_TCP_POSE, ensure_vulkan_icd
from lerobot_magic.game.checkpoint import (PRETRAINED, last_checkpoint, load_game_state, remove_partial,
                                           save_checkpoint, set_rng_state)
from lerobot_magic.game.config import SIM_ARM, GameConfig
from lerobot_magic.game.interventions import QueryCounter, QueryGate
from lerobot_magic.game.observe import RRD_NAME, MetricsLog, RerunLog, plot_curves
from lerobot_magic.game.players import Players, check_finite
from lerobot_magic.game.presets import build_configs
from lerobot_magic.game.replay import (SegmentReplay, demo_transitions, episode_outcomes, frame_transitions,
                                      make_transitions, to_tensor_obs)
from lerobot_magic.game.segment_env import SegmentEnv
from lerobot_magic.segments import actions_to_segment, subgoal_of


ARM_EPISODE_STEPS = 600  # a real arm's episode budget without --env.max_episode_steps: 20 s at 30 Hz

# ---------------------------------------------------------------------------- setup
def load_policy(cfg: GameConfig, checkpoint: Path | None = None):
    """The policy and its processors: from a checkpoint (the offline one, or the game's own on resume)
    or built from scratch on the demo dataset's features and statistics."""
    import lerobot_policy_magic  # noqa: F401  (registers the policy type)
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot_policy_magic import MagicConfig, MagicPolicy

    source = str(checkpoint) if checkpoint is not None else cfg.policy.path
    if source is not None:
        policy = MagicPolicy.from_pretrained(source)
        pre, post = make_pre_post_processors(policy.config, pretrained_path=source)
    else:
        meta = LeRobotDatasetMetadata(cfg.dataset_repo_id, root=cfg.dataset_root)
        p = cfg.policy
        config = MagicConfig(hidden_dim=p.hidden_dim, feature_dim=p.feature_dim, num_layers=p.num_layers,
                             teacher_state_dim=p.teacher_state_dim, brain_flow_steps=p.brain_flow_steps,
                             muscle_flow_steps=p.muscle_flow_steps, device=p.device, push_to_hub=False)
        policy = make_policy(config, ds_meta=meta)
        pre, post = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    policy.train()
    return policy, pre, post


def make_segment_env(cfg: GameConfig, horizon: int, seeds: list[int] | None, with_expert: bool, gamma: float):
    """One batched SegmentEnv (GPU sub-scenes, or one CPU env), or CPU envs across worker processes."""
    if libero_task_id(cfg.env.task) is not None:  # LeRobot's libero env: one MuJoCo scene, in this process
        from lerobot_magic.game.libero_env import LiberoSegmentEnv

        return LiberoSegmentEnv(cfg.env.task, cfg.env.obs_type, horizon, cfg.env.max_episode_steps,
                                seed=seeds[0] if seeds else cfg.env_seed, with_expert=with_expert,
                                reward_mode=cfg.env.reward)
    kwargs = dict(task=cfg.env.task, obs_mode=cfg.env.obs_type, num_envs=cfg.env.num_envs,
                  sim_backend=cfg.env.sim_backend, reward_mode=cfg.env.reward, gamma=gamma,
                  max_episode_steps=cfg.env.max_episode_steps, horizon=horizon, with_expert=with_expert)
    if cfg.env.num_workers > 1 or (cfg.env.overlap_sim and cfg.env.sim_backend == "cpu"):
        from lerobot_magic.game.vector_env import ProcessSegmentEnv

        return ProcessSegmentEnv(cfg.env.num_workers, seeds=seeds, seed=cfg.env_seed, **kwargs)
    return SegmentEnv(**kwargs, seed=seeds[0] if seeds else cfg.env_seed)


# ---------------------------------------------------------------------------- the run
class Game:
    def __init__(self, cfg: GameConfig, env=None, evaluator=None, given_flags: Collection[str] | None = None):
        """`env` and `evaluator` replace the ManiSkill env and `evaluate_policy` for a game on an arm
        (`robots/online.py::RobotSegmentEnv`; `evaluator(policy, pre, post, n_episodes, seed)` -> a dict
        with success_once, success_at_end, n_episodes); `cfg.env.robot` names it. `given_flags`: the fields the
        command line set (cli.flags_given), which win over the preset's values (presets.build_configs)."""
        ensure_vulkan_icd()
        # Checked before anything is written: an arm's game needs its env and its evaluation.
        if (env is None and cfg.env.robot not in (None, SIM_ARM)) or (env is not None and cfg.env.robot is None):
            raise ValueError(f"--env.robot names an arm: {SIM_ARM!r}, or one the caller passes as Game(env=...); "
                             f"got env.robot={cfg.env.robot!r} and env={type(env).__name__}")
        if env is not None and evaluator is None:
            raise ValueError("a game on an arm needs evaluator=(policy, pre, post, n_episodes, seed) -> "
                             "{success_once, success_at_end, n_episodes}: ManiSkill's evaluation cannot judge it")
        self.cfg = cfg
        out = Path(cfg.output_dir)
        resume_from = None
        if cfg.resume:
            resume_from = last_checkpoint(out)
            if resume_from is None:
                raise FileNotFoundError(f"--resume=true but {str(out / 'checkpoints' / 'last')!r} does not exist")
            remove_partial(out)
        elif out.exists() and any(out.iterdir()):
            raise FileExistsError(f"output_dir {str(out)!r} is not empty; pass --resume=true to continue it "
                                  "or choose another --output_dir")
        out.mkdir(parents=True, exist_ok=True)
        self.out = out
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)

        self.policy, self.pre, self.post = load_policy(cfg, resume_from / PRETRAINED if resume_from else None)
        cfg, policy_config, self.preset_description = build_configs(cfg, self.policy.config, given_flags)
        self.cfg = cfg
        self.policy.use_config(policy_config)
        self.players = Players(self.policy, self.pre, cfg)
        c = self.policy.config
        self.obs_keys = self.policy.obs_keys

        demos = demo_transitions(cfg.dataset_root, cfg.dataset_repo_id, c.horizon, c.time_shift, c.gamma,
                                 c.position_scale, self.obs_keys, cfg.num_demos, decision_steps=c.n_action_steps,
                                 reward_mode=cfg.env.reward)
        num_demo_rows = len(demos["reward"])
        extra_rows = cfg.query_budget if cfg.query_budget >= 0 else cfg.replay_capacity
        if cfg.successes_join_demos != "off":
            extra_rows += cfg.replay_capacity  # a ring buffer: the recorded demos must never be overwritten
        self.expert_buffer = SegmentReplay(num_demo_rows + extra_rows)
        self.expert_buffer.add(demos)
        self.online = SegmentReplay(cfg.replay_capacity)
        self.rng = np.random.default_rng(cfg.seed)
        self.counter = QueryCounter(cfg.query_budget)
        self.gate = QueryGate(cfg.queries, self.counter, self.rng, cfg.query_probability,
                              risk_threshold=cfg.thrifty_risk_threshold)
        self.sampler = torch.Generator().manual_seed(cfg.seed)
        self.state = {"env_step": 0, "segments": 0, "episodes": 0, "episode_successes": 0, "evals": [],
                      "env_seeds": None, "elapsed_s": 0.0, "eval_s": 0.0, "success_rows_joined": 0}
        self.episode_rows: list[list[dict]] = []  # per sub-env: the rows of its episode in flight
        self.metrics = MetricsLog(out, cfg.wandb, run_config=_jsonable(asdict(cfg)))
        if resume_from is not None:
            self._restore(resume_from)
        elif cfg.queries == "thrifty":
            self.gate.novelty_threshold = self._novelty_threshold()
        if env is None and cfg.env.robot == SIM_ARM:  # ManiSkill's SO-100 behind the SO-101 follower's interface
            from lerobot_magic.robots.so101.sim import game_env

            env, evaluator = game_env(c.horizon, cfg.env.max_episode_steps, self.state["env_seeds"] or cfg.env_seed)
        elif env is None and cfg.robot is not None:  # a real arm, its person's teleoperator and events (LeRobot's)
            from lerobot_magic.robots.online import arm_game

            seeds = self.state["env_seeds"]
            env, evaluator = arm_game(cfg.robot, cfg.teleop, cfg.events, c, self.obs_keys, cfg.env.task,
                                      cfg.env.max_episode_steps or ARM_EPISODE_STEPS, cfg.env.reset_time_s,
                                      cfg.env.hz, seeds[0] if seeds else cfg.env_seed, cfg.safety)
        self.evaluator = evaluator
        if env is None:
            env = make_segment_env(cfg, c.horizon, self.state["env_seeds"], self.needs_expert, c.gamma)
        self.env = env
        # The sim steps in its worker process while this one updates (a LeRobot arm or LIBERO plays in-process).
        self.overlaps = cfg.env.overlap_sim and callable(getattr(env, "start_segment", None))
        if self.overlaps:  # the workers' cores are theirs: on 2 cores 2 update threads beside the sim gained nothing
            torch.set_num_threads(min(torch.get_num_threads(), max(1, (os.cpu_count() or 2) - env.num_envs)))
        # An .rrd cannot be appended to: a resumed run records into its own file.
        self.rerun = RerunLog(cfg.rerun, out, RRD_NAME if resume_from is None
                              else f"game_from_{self.state['env_step']:09d}.rrd")
        (out / "game_config.json").write_text(json.dumps(_jsonable(asdict(cfg)), indent=2))

    @property
    def needs_expert(self) -> bool:
        return self.cfg.teacher == "oracle" or self.cfg.queries != "none"

    def _novelty_threshold(self) -> float:
        rows = self.expert_buffer.sample(min(512, len(self.expert_buffer)), self.sampler)
        with torch.no_grad():
            s = self.policy.encode(self.players.policy_obs(rows, "obs/"))
        novelty = self.players.novelty(s, self.cfg.thrifty_samples)
        return float(torch.quantile(novelty, self.cfg.thrifty_novelty_quantile))

    # ------------------------------------------------------------------ checkpoints
    def game_state(self) -> dict:
        return {"state": self.state, "players": self.players.state_dict(), "online": self.online.state_dict(),
                "expert_buffer": self.expert_buffer.state_dict(), "counter": asdict(self.counter),
                "novelty_threshold": self.gate.novelty_threshold, "sampler": self.sampler.get_state(),
                "numpy_rng": self.rng.bit_generator.state, "config": _jsonable(asdict(self.cfg))}

    def save(self) -> Path:
        self.state["env_seeds"] = self.env.next_seeds  # a resumed run starts fresh episodes after these
        return save_checkpoint(self.out, self.state["env_step"], self.policy, self.pre, self.post, self.game_state())

    def _restore(self, checkpoint: Path) -> None:
        saved = load_game_state(checkpoint)
        self.state = saved["state"]
        self.players.load_state_dict(saved["players"])
        self.online.load_state_dict(saved["online"])
        self.expert_buffer.load_state_dict(saved["expert_buffer"])
        self.counter.__dict__.update(saved["counter"])
        self.gate.novelty_threshold = saved["novelty_threshold"]
        self.sampler.set_state(saved["sampler"])
        self.rng.bit_generator.state = saved["numpy_rng"]
        set_rng_state(saved["rng"])
        self.metrics.truncate_after(self.state["env_step"])
        print(f"resumed from {checkpoint} at env step {self.state['env_step']}", flush=True)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> dict:
        from lerobot_magic.evaluation import evaluate_policy

        cfg = self.cfg
        started = time.time()
        # The same noise for every evaluation (common random numbers): before/after differences are the
        # policy's, not the sampler's, and the training RNG stream is left untouched.
        with torch.random.fork_rng():
            torch.manual_seed(cfg.eval_seed)
            if self.evaluator is not None:  # an arm's own evaluation episodes
                result = self.evaluator(self.policy, self.pre, self.post, cfg.eval_episodes, cfg.eval_seed)
            else:
                run = evaluate_policy(self.policy, self.pre, self.post, task=cfg.env.task,
                                      n_episodes=cfg.eval_episodes, seed=cfg.eval_seed, obs_mode=cfg.env.obs_type,
                                      max_episode_steps=cfg.env.max_episode_steps, progress=cfg.progress)
                result = {"success_once": run.success_once, "success_at_end": run.success_at_end,
                          "n_episodes": run.n_episodes}
        self.policy.train()
        self.state["eval_s"] = self.state.get("eval_s", 0.0) + time.time() - started  # not the game's own time
        entry = {"env_step": self.state["env_step"], **{k: result[k] for k in ("success_once", "success_at_end", "n_episodes")}}
        self.state["evals"].append(entry)
        return entry

    # ------------------------------------------------------------------ one segment
    def play_segment(self) -> None:
        self.finish_segment(self.start_segment())

    def start_segment(self) -> dict:
        """Decide, ask the expert where the preset does, and set the segment running: in a worker process
        that steps on while the caller updates (`overlap_sim`), else to its end here. What `finish_segment`
        needs comes back."""
        cfg, env, c = self.cfg, self.env, self.policy.config
        obs = to_tensor_obs({k: env.obs[k] for k in self.obs_keys})
        for key, value in obs.items():
            check_finite(f"observation {key!r}", value, f" at env step {self.state['env_step']}")
        decision = self.players.decide(obs)
        n = env.num_envs
        lookahead, tau_expert = None, None
        label = self.gate.label(n)
        if cfg.teacher == "oracle" or label.any():
            lookahead = env.expert_lookahead()
            tau_expert = actions_to_segment(torch.from_numpy(lookahead.actions), obs[OBS_TCP_POSE], c.position_scale)
        takeover = np.zeros(n, dtype=bool)
        if cfg.queries in ("random", "thrifty"):
            novelty = success = None
            if cfg.queries == "thrifty":
                novelty = self.players.novelty(decision.features, cfg.thrifty_samples)
                success = self.players.success_estimate(decision.features, decision.subgoal)
            takeover = self.gate.takeover(n, novelty, success)
        human = env.human_takeover()  # a person at the teleoperator (an arm's env); in a simulator, nobody
        if human.any():
            self.state["human_takeovers"] = self.state.get("human_takeovers", 0) + int(human.sum())
            takeover = takeover | human

        # The Learner's plan runs for n_action_steps, then it decides again (as evaluate_policy and a robot
        # run it); an expert's takeover runs its whole segment, which becomes a D_E positive.
        remaining = cfg.env_steps - self.state["env_step"]
        steps = c.horizon if takeover.any() else c.n_action_steps
        max_steps = min(steps, max(1, -(-remaining // n)))
        pending = dict(obs=obs, decision=decision, label=label, lookahead=lookahead, tau_expert=tau_expert)
        if self.overlaps:
            env.start_segment(decision.actions, takeover, max_steps=max_steps)
        else:
            pending["result"] = env.run_segment(decision.actions, takeover, max_steps=max_steps)
        return pending

    def finish_segment(self, pending: dict) -> None:
        """The segment's outcome into the buffers (online, D_E on takeovers and labels), rerun and the counters."""
        cfg, env, c = self.cfg, self.env, self.policy.config
        obs, decision, label, lookahead, tau_expert = (pending[k] for k in ("obs", "decision", "label", "lookahead",
                                                                           "tau_expert"))
        n = env.num_envs
        result = pending["result"] if "result" in pending else env.finish_segment()
        check_finite("reward", result.rewards, f" at env step {self.state['env_step']}")
        self.players.follow_trial(result.success.any(1), result.done)  # the outcome coupling's A/B (else a no-op)
        next_obs = to_tensor_obs({k: result.next_obs[k] for k in self.obs_keys})
        took_over = torch.from_numpy(result.took_over)
        # A row stores the segment that was chosen: the Learner's whole plan, or what the expert executed.
        planned = torch.where(took_over[:, None, None], torch.from_numpy(result.actions),
                              torch.from_numpy(decision.actions))
        tau_exec = actions_to_segment(planned, obs[OBS_TCP_POSE], c.position_scale)
        subgoal = torch.where(took_over[:, None], subgoal_of(tau_exec), decision.subgoal.cpu())
        rows = make_transitions(
            obs, planned, subgoal, torch.from_numpy(result.rewards),
            torch.from_numpy(result.num_steps), torch.from_numpy(result.terminated), torch.from_numpy(result.truncated),
            next_obs, expert=took_over, intervention=took_over, time_shift=c.time_shift, gamma=c.gamma,
            position_scale=c.position_scale, tau_expert=tau_expert)
        if cfg.online_rows == "decisions":
            self.online.add(rows)
        if cfg.successes_join_demos != "off" or cfg.online_rows == "frames":
            self._follow_episodes(rows, result)
        if took_over.any():
            self.expert_buffer.add({k: v[took_over] for k, v in rows.items()})
        if label.any():
            labelled = torch.from_numpy(label)
            label_rows = make_transitions(
                obs, torch.from_numpy(lookahead.actions), None, torch.from_numpy(lookahead.rewards),
                torch.from_numpy(lookahead.num_steps), torch.from_numpy(lookahead.terminated),
                torch.from_numpy(lookahead.truncated), to_tensor_obs({k: lookahead.next_obs[k] for k in self.obs_keys}),
                expert=labelled, intervention=labelled, time_shift=c.time_shift, gamma=c.gamma,
                position_scale=c.position_scale, tau_expert=tau_expert)
            self.expert_buffer.add({k: v[labelled] for k, v in label_rows.items()})

        if self.rerun.enabled:  # beta_t at the decision costs a VJP through the Muscle: only when watched
            assessment = self.players.assess(decision, tau_exec.to(decision.tau.device),
                                             None if tau_expert is None else tau_expert.to(decision.tau.device))
            values = {"coupling/beta": assessment["beta"][0], "teacher/R_T": assessment["teacher_reward"][0],
                      "critic/Q_task": assessment["q_task"][0], "critic/Q_shaped": assessment["q_shaped"][0]}
            self.rerun.segment(self.state["env_step"], int(result.num_steps[0]), {k: float(v) for k, v in values.items()},
                               result.rewards[0], result.success[0], result.actions[0, :, :3],
                               obs[OBS_TCP_POSE][0, :3].numpy(), bool(result.took_over[0]))
        self.state["env_step"] += int(result.num_steps.sum())
        self.state["segments"] += n
        for episode in env.drain_finished():
            self.state["episodes"] += 1
            self.state["episode_successes"] += int(episode["success_once"])

    def _follow_episodes(self, rows: dict[str, torch.Tensor], result) -> None:
        """What a finished episode gives beyond its decision rows.

        `--online_rows=frames`: every executed step of the episode, success or failure, starts an online
        row, built by the demos' own `frame_transitions` (the subgoal the critics score is the executed
        window's end pose, as in a demo row): the critics see n_action_steps times more transitions from
        the same env steps. `--successes_join_demos`: an episode that reached success becomes a
        demonstration in D_E (BC, the Muscle's fit and the Teacher's positives), as a takeover's segment
        does; `frames` joins its step rows (a joined episode weighs as much as a recorded demo),
        `decisions` only its decision rows. Rows wait here until their episode ends."""
        n = len(result.done)
        if len(self.episode_rows) != n:
            self.episode_rows = [[] for _ in range(n)]
        join = self.cfg.successes_join_demos
        need_frames = join == "frames" or self.cfg.online_rows == "frames"
        for i in range(n):
            piece = {"rows": {k: v[i : i + 1] for k, v in rows.items()}} if join == "decisions" else {}
            if need_frames:
                steps = int(result.num_steps[i])
                piece.update(obs={k: result.step_obs[k][i, :steps] for k in self.obs_keys},
                             actions=result.actions[i, :steps], success=result.success[i, :steps])
            self.episode_rows[i].append(piece)
            if not result.done[i]:
                continue
            pieces, self.episode_rows[i] = self.episode_rows[i], []
            frames = self._frame_rows(pieces) if need_frames else None
            if self.cfg.online_rows == "frames":
                self.online.add(frames)  # expert False: the Learner's own play
            if join != "off" and result.terminated[i] and result.success[i].any():
                episode = dict(frames) if join == "frames" else {
                    k: torch.cat([p["rows"][k] for p in pieces]) for k in rows}
                episode["expert"] = torch.ones_like(episode["expert"])
                self.expert_buffer.add(episode)
                self.state["success_rows_joined"] = self.state.get("success_rows_joined", 0) + len(episode["reward"])

    def _frame_rows(self, pieces: list[dict]) -> dict[str, torch.Tensor]:
        c = self.policy.config
        obs = to_tensor_obs({k: np.concatenate([p["obs"][k] for p in pieces]) for k in self.obs_keys})
        actions = torch.from_numpy(np.concatenate([p["actions"] for p in pieces]))
        success = torch.from_numpy(np.concatenate([p["success"] for p in pieces]))
        rows = frame_transitions(obs, actions, success, torch.zeros(len(success), dtype=torch.long), c.horizon,
                                 c.time_shift, c.gamma, c.position_scale, c.n_action_steps)
        rows["expert"] = torch.zeros_like(rows["expert"])  # the Learner's play until a caller says otherwise
        return rows

    # ------------------------------------------------------------------ the loop
    def run(self) -> dict:
        cfg = self.cfg
        start = time.time() - self.state["elapsed_s"]
        if not self.state["evals"]:
            before = self.evaluate()
            print(f"before the game: success_once {before['success_once']:.0%}, "
                  f"success_at_end {before['success_at_end']:.0%}", flush=True)
        self.env.reset()
        next_eval = (self.state["env_step"] // cfg.eval_freq + 1) * cfg.eval_freq if cfg.eval_freq else None
        next_save = (self.state["env_step"] // cfg.save_freq + 1) * cfg.save_freq
        bar = tqdm(total=cfg.env_steps, initial=self.state["env_step"], desc=f"game {cfg.preset} {cfg.env.task}",
                   disable=not cfg.progress)
        last_row: dict = {}
        try:
            while self.state["env_step"] < cfg.env_steps:
                before_step = self.state["env_step"]
                pending = self.start_segment()
                if not self.overlaps:  # overlapping, the updates run while the segment steps, on the rows before it
                    self.finish_segment(pending)
                if self.state["env_step"] >= cfg.learning_starts and len(self.online) > 0:
                    for _ in range(cfg.updates_per_segment * self.env.num_envs):
                        row = self.update()
                        if row is not None:
                            last_row = row
                            bar.set_postfix(beta=f"{row.get('coupling/beta_mean', 0):.2f}",
                                            q_task=f"{row['critic/q_task_mean']:.2f}",
                                            queries=self.counter.used, refresh=False)
                    for _ in range(cfg.task_critic_updates * self.env.num_envs):
                        self.players.task_critic_update(self.sample_batch())
                if self.overlaps:
                    self.finish_segment(pending)
                bar.update(self.state["env_step"] - before_step)
                self.state["elapsed_s"] = time.time() - start
                if next_eval is not None and self.state["env_step"] >= next_eval and self.state["env_step"] < cfg.env_steps:
                    entry = self.evaluate()
                    print(f"env step {entry['env_step']}: success_once {entry['success_once']:.0%}, "
                          f"success_at_end {entry['success_at_end']:.0%}", flush=True)
                    next_eval += cfg.eval_freq
                if self.state["env_step"] >= next_save and self.state["env_step"] < cfg.env_steps:
                    self.save()
                    next_save += cfg.save_freq
            after = self.evaluate()  # before the env closes: on an arm, the evaluation drives the same arm
        finally:
            bar.close()
            self.env.close()
        self.state["elapsed_s"] = time.time() - start
        final = self.save()
        summary = self.summary(final, after, last_row)
        (self.out / "summary.json").write_text(json.dumps(summary, indent=2))
        plot_curves(self.metrics.rows(), self.state["evals"], self.out / "game_curves.png",
                    f"MAGIC game {cfg.preset} on {cfg.env.task}: {self.preset_description}")
        self.rerun.close()
        self.metrics.close()
        if cfg.push_to_hub:
            from lerobot_magic.game.hub import push_policy

            push_policy(final / PRETRAINED, cfg.hub_repo_id, summary)
        return summary

    def sample_batch(self) -> dict[str, torch.Tensor]:
        """A Learner batch: `demo_fraction` of it from D_E, the rest from the online buffer."""
        cfg = self.cfg
        n_demo = int(round(cfg.batch_size * cfg.demo_fraction))
        parts = [self.players.expert_rows(self.expert_buffer.sample(n_demo, self.sampler), self.sampler)] if n_demo else []
        if cfg.batch_size - n_demo:
            parts.append(self.online.sample(cfg.batch_size - n_demo, self.sampler))
        return {k: torch.cat([p[k] for p in parts]) for k in parts[0]}

    def update(self) -> dict | None:
        cfg = self.cfg
        row = self.players.learner_update(self.sample_batch())
        if cfg.teacher == "learned" and not self.players.teacher_frozen:
            for _ in range(cfg.teacher_steps):
                rows = self.players.expert_rows(self.expert_buffer.sample(cfg.teacher_batch_size, self.sampler), self.sampler)
                row.update(self.players.teacher_update(rows))
            self.players.teacher_sched.step()  # the same clock n as the Learner's schedule
        if self.players.updates % cfg.log_freq:
            return None
        row.update({"env_step": self.state["env_step"], "update": self.players.updates,
                    "queries/used": self.counter.used, "queries/takeovers": self.counter.takeovers,
                    "queries/labels": self.counter.labels, "episodes": self.state["episodes"],
                    "train_success_rate": self.state["episode_successes"] / max(self.state["episodes"], 1),
                    "expert_buffer": len(self.expert_buffer), "online_buffer": len(self.online)})
        if self.players.trial is not None:
            trial = self.players.trial
            row.update({"coupling/outcome_beta": self.policy.outcome_beta, "trial/plain_episodes": trial.episodes[0],
                        "trial/plain_successes": trial.successes[0], "trial/steered_episodes": trial.episodes[1],
                        "trial/steered_successes": trial.successes[1]})
        self.metrics.log(row)
        return row

    def summary(self, final: Path, after: dict, last_row: dict) -> dict:
        rows = self.metrics.rows()
        betas = [r["coupling/beta_mean"] for r in rows if "coupling/beta_mean" in r]
        play_s = self.state["elapsed_s"] - self.state.get("eval_s", 0.0)
        critic_auc = None
        if self.env.num_envs == 1 and len(self.online):
            rows = self.online.ordered()  # one env: rows in play order, so episodes can be followed
            succeeded, finished = episode_outcomes(rows["terminated"], rows["truncated"], rows["reward"])
            critic_auc = self.players.critic_auc({k: v[finished] for k, v in rows.items()}, succeeded[finished])
        evals = self.state["evals"]
        return {
            "preset": self.cfg.preset, "description": self.preset_description, "task": self.cfg.env.task,
            "env_steps": self.state["env_step"], "learner_updates": self.players.updates,
            "task_critic_updates": self.players.task_critic_updates, "teacher_updates": self.players.teacher_updates,
            "episodes": self.state["episodes"], "segments": self.state["segments"],
            "success_before": {k: evals[0][k] for k in ("success_once", "success_at_end")},
            "success_after": {k: after[k] for k in ("success_once", "success_at_end")},
            "eval_episodes": self.cfg.eval_episodes, "evals": evals,
            "beta": {"mean": float(np.mean(betas)) if betas else None, "std": float(np.std(betas)) if betas else None,
                     "last": betas[-1] if betas else None},
            # The outcome coupling's A/B: episodes and successes of the [plain, steered] arms, and the beta they give.
            "outcome_trial": None if self.players.trial is None else {
                **self.players.trial.state_dict(), "beta": self.policy.outcome_beta},
            "queries": asdict(self.counter), "success_rows_joined": self.state.get("success_rows_joined", 0),
            "human_takeovers": self.state.get("human_takeovers", 0),
            "checkpoint": str(final), "wall_s": round(self.state["elapsed_s"], 2),
            # The game's own rate: env steps and Learner updates per second of playing, evaluations excluded.
            "play_s": round(play_s, 2), "env_steps_per_s": round(self.state["env_step"] / max(play_s, 1e-9), 1),
            "learner_updates_per_s": round(self.players.updates / max(play_s, 1e-9), 2),
            # Does Q_task know which online rows belong to episodes that succeeded? (ROC AUC; None: one class)
            "critic_auc": critic_auc,
            "rerun": str(self.rerun.path) if self.rerun.path else None, "last_metrics": last_row,
        }


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def run_game(cfg: GameConfig, given_flags: Collection[str] | None = None) -> dict:
    return Game(cfg, given_flags=given_flags).run()
