"""The two players of the game and their updates (Sections 2.1, 2.4, 2.5). The losses are
learner/objective.py's, the same as offline training's; this room owns the optimisers, the two
step-size schedules and the acting.

Learner update (slow, alpha^L_n), on a batch mixed from D_E and the online buffer:
  - dual critic on segment transitions: Q_task <- R_env,  Q_shaped <- R_env + beta_t R_T, with beta_t
    per sample from the coupling at the batch's (s, g); bootstrap with gamma^(steps executed) unless the
    segment ended by termination (truncation bootstraps);
  - Brain: the flow keeps cloning D_E's subgoals; the `fql` actor's one-step policy, which acts, climbs
    Q_shaped while distilled towards the flow (Park et al. 2025; `isfm` and `bc` are the alternatives);
  - Muscle: keeps fitting D_E's segments (it executes every segment, so it stays anchored to experts).
Teacher update (fast, alpha^T_n, N_T per Learner update), on D_E: InfoNCE over the K structured
negatives (optionally plus the Learner's own segment at the same state, `learner_negatives`), and
the FM head; spectral norm and R_T clipping live in the Teacher itself.
Under the outcome coupling the acting also runs its A/B: every other episode of a sub-env steps its subgoals
along the Teacher's pulled-back direction, and beta follows which episodes succeed more often (coupling.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lerobot_magic.augmentation import mirror_rows, random_angles, random_mirrors, turn_rows
from lerobot_magic.coupling import OutcomeTrial
from lerobot_magic.envs.maniskill import OBS_IMAGES_PREFIX, OBS_TCP_POSE
from lerobot_magic.game.config import GameConfig
from lerobot_magic.game.schedules import RobbinsMonro, check_two_timescales
from lerobot_magic.learner.objective import (LearnerObjective, SegmentBatch, coupling_weights, learner_loss,
                                             task_critic_loss, teacher_loss, teacher_pullback)
from lerobot_magic.segments import actions_to_segment
from lerobot_magic.teacher.signal import teacher_signal


class NonFiniteError(RuntimeError):
    """A NaN or inf reached the game; the message names the tensor."""


def check_finite(name: str, value, where: str = "") -> None:
    t = torch.as_tensor(value)
    if t.is_floating_point() and not bool(torch.isfinite(t).all()):
        bad = int((~torch.isfinite(t)).sum())
        raise NonFiniteError(f"non-finite {name} ({bad} NaN/inf of {t.numel()} values){where}; stopping the run")


def clip_groups(policy, grad_clip: str) -> dict[str, list[torch.nn.Parameter]]:
    """The Learner's parameters as grad_clip_norm bounds them: one group ("joint"), or one per module ("per_module":
    eye, brain, muscle, q_task, q_shaped; the critics see s through a stop-gradient, so their groups are their own)."""
    params = policy.learner_parameters()
    if grad_clip == "joint":
        return {"learner": params}
    modules = {"eye": policy.eye, "brain": policy.brain, "muscle": policy.muscle,
               "q_task": policy.critic.q_task, "q_shaped": policy.critic.q_shaped}
    owner = {id(p): name for name, module in modules.items() for p in module.parameters()}
    groups: dict[str, list[torch.nn.Parameter]] = {name: [] for name in (*modules, "other")}
    for p in params:
        groups[owner.get(id(p), "other")].append(p)
    return {name: ps for name, ps in groups.items() if ps}


def clip_gradients(groups: dict[str, list[torch.nn.Parameter]], max_norm: float) -> dict[str, float]:
    """Clip each group's gradient norm to max_norm on its own. Returns the norms before clipping:
    learner/grad_norm over every parameter whatever the grouping, and learner/grad_norm/<group> when there are several."""
    norms = {name: torch.nn.utils.clip_grad_norm_(params, max_norm) for name, params in groups.items()}
    total = torch.stack(list(norms.values())).norm()
    per_group = {f"learner/grad_norm/{name}": float(n) for name, n in norms.items()} if len(norms) > 1 else {}
    return {"learner/grad_norm": float(total), **per_group}


@dataclass
class Decision:
    """The Learner's choice at a state, for N sub-envs."""

    subgoal: Tensor  # (N, 10) g from the Brain
    tau: Tensor  # (N, H, 10) the Muscle's segment
    actions: np.ndarray  # (N, H, 7) pd_ee_pose targets (gripper binarised as executed)
    features: Tensor  # (N, F) s_t
    batch: dict[str, Tensor]  # the normalised observation it was made from


class Players:
    def __init__(self, policy, preprocessor, cfg: GameConfig):
        self.policy, self.preprocessor, self.cfg = policy, preprocessor, cfg
        self.device = next(policy.parameters()).device
        # No Teacher shapes (A1, A9, A10, coupling "none"): Q_shaped = Q_task by definition, so the actor climbs Q_task
        # rather than an offline Q_shaped that still holds beta_0 R_T from the checkpoint's warm-up (or --actor_critic).
        unshaped = cfg.teacher == "none" or policy.config.coupling == "none"
        self.objective = LearnerObjective(actor=cfg.actor, distill_weight=cfg.distill_weight, q_warmup=cfg.warmup_steps,
                                          actor_q=cfg.actor_q,
                                          actor_critic=cfg.actor_critic or ("task" if unshaped else "shaped"),
                                          teacher_direction_weight=cfg.teacher_direction_weight,
                                          actor_candidates=cfg.actor_candidates, alpha=cfg.alpha,
                                          alpha_relative=cfg.alpha_relative, fit_muscle=cfg.finetune_muscle,
                                          critic_weight=policy.config.critic_weight)
        self.signal = teacher_signal(cfg.teacher, policy)
        self.learner_params = policy.learner_parameters()
        self.clip_groups = clip_groups(policy, cfg.grad_clip)
        # fused: one kernel per step instead of a Python loop over the parameter tensors (MagicAdamWConfig).
        self.learner_opt = torch.optim.AdamW(self.learner_params, lr=cfg.learner_lr, fused=True)
        self.teacher_opt = torch.optim.AdamW(policy.teacher.parameters(), lr=cfg.teacher_lr, fused=True)
        # The extra Q_task updates have their own Adam: the joint optimiser's moments stay those of its loss.
        self.task_critic_opt = torch.optim.AdamW(policy.critic.q_task.parameters(), lr=cfg.learner_lr, fused=True)
        self.learner_schedule = RobbinsMonro(cfg.learner_kappa, cfg.schedule_n0)
        self.teacher_schedule = RobbinsMonro(cfg.teacher_kappa, cfg.schedule_n0)
        check_two_timescales(self.learner_schedule, self.teacher_schedule)
        # Both schedulers step once per Learner update: one clock n for alpha^L_n and alpha^T_n.
        self.learner_sched = self.learner_schedule.scheduler(self.learner_opt)
        self.teacher_sched = self.teacher_schedule.scheduler(self.teacher_opt)
        self.updates = 0  # Learner updates of this game (drives the warm-up and the schedules)
        self.task_critic_updates = 0  # extra Q_task-only updates (cfg.task_critic_updates per decision)
        self.teacher_updates = 0
        # The outcome coupling's A/B: its evidence, and per sub-env the episodes begun and whether the current one
        # has succeeded yet (sized at the first decision).
        self.trial = None
        if policy.config.coupling == "outcome":
            if cfg.teacher != "learned":
                raise ValueError(f"the outcome coupling steers episodes along the learned Teacher's direction; got "
                                 f"--teacher={cfg.teacher!r}")
            self.trial = OutcomeTrial()
        self.episodes_begun: np.ndarray | None = None
        self.episode_succeeded: np.ndarray | None = None
        self.episode_steered: np.ndarray | None = None  # per sub-env, the arm of its current episode
        self.arm_rng = np.random.default_rng([cfg.seed, 1])  # Thompson allocation's draws, a stream of their own

    @property
    def teacher_frozen(self) -> bool:
        """A Teacher at step size 0 (--teacher_lr=0: one transplanted from more demos, or a bad Teacher held fixed) cannot
        move, so the game skips its steps rather than paying for them: AdamW at lr 0 leaves every parameter where it
        was, and the spectral norm's power iteration goes on in R_T's own passes."""
        return self.cfg.teacher_lr == 0

    # ------------------------------------------------------------------ observations
    def policy_obs(self, rows: dict[str, Tensor], prefix: str = "obs/") -> dict[str, Tensor]:
        """Raw replay observations -> the policy's normalised inputs, through its own preprocessor."""
        obs = {}
        for key, value in rows.items():
            if key.startswith(prefix):
                name = key[len(prefix):]
                obs[name] = value.float() / 255.0 if name.startswith(OBS_IMAGES_PREFIX) else value.float()
        out = self.preprocessor(obs)
        return {k: out[k] for k in obs}  # the pipeline also returns empty action/task slots

    def executable(self, tau: Tensor, tcp: Tensor) -> Tensor:
        """The segment as the robot executes it: 6-D rotations orthonormalised, gripper binarised.
        Teacher positives are executed segments, so its negatives must be too (no shortcut cues)."""
        return self.policy.executed_actions(tau, tcp)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def decide(self, obs: dict[str, Tensor]) -> Decision:
        p = self.policy
        batch = self.policy_obs(obs, "")
        s = p.encode(batch)
        g = p.choose_subgoal(s)
        if self.cfg.explore_noise > 0:  # in the segment encoding's units (position_scale metres per unit)
            noise = torch.randn_like(g[..., :3]) * (self.cfg.explore_noise / p.config.position_scale)
            g = torch.cat([g[..., :3] + noise, g[..., 3:]], -1)
        tcp = batch[OBS_TCP_POSE]
        if self.trial is not None:
            steered = torch.from_numpy(self.steered_episodes(g.shape[0])).to(g.device)
            if steered.any():
                g = torch.where(steered[:, None], self.steer_subgoal(batch, s, g), g)
        tau = p.muscle.sample(s, g, tcp)
        actions = self.executable(tau, tcp)
        return Decision(subgoal=g, tau=tau, actions=actions.cpu().numpy(), features=s, batch=batch)

    def steer_subgoal(self, batch: dict[str, Tensor], s: Tensor, g: Tensor) -> Tensor:
        """g with its position moved `outcome_step` metres along the translation of the Teacher's direction
        pulled back at (s, g) (the rest of g unchanged): what following the Teacher at this state means."""
        p = self.policy
        v_t, _ = teacher_pullback(p, s, g, batch[OBS_TCP_POSE], p.teacher_obs_of(batch), self.signal, None)
        v = v_t[..., :3]
        step = v / v.norm(dim=-1, keepdim=True).clamp_min(1e-8) * (self.cfg.outcome_step / p.config.position_scale)
        return torch.cat([g[..., :3] + step, g[..., 3:]], -1)

    def steered_episodes(self, num_envs: int) -> np.ndarray:
        """Per sub-env, whether its current episode is in the steered arm. "alternate": sub-envs start on
        alternate arms and each flips at every episode, so the arms get the same number of episodes and the same
        stretches of the game; "thompson": each episode's arm is drawn from the evidence at its start."""
        if self.episodes_begun is None:
            self.episodes_begun = np.zeros(num_envs, dtype=np.int64)
            self.episode_succeeded = np.zeros(num_envs, dtype=bool)
            self.episode_steered = np.array([self.next_arm(i) for i in range(num_envs)], dtype=bool)
        return self.episode_steered.copy()

    def next_arm(self, env_index: int) -> bool:
        """The arm of sub-env `env_index`'s next episode (its episodes_begun already counts the one before)."""
        if self.cfg.outcome_allocation == "thompson":
            return self.trial.draw_steered(self.arm_rng)
        return bool((self.episodes_begun[env_index] + env_index) % 2 == 1)

    def follow_trial(self, success: np.ndarray, done: np.ndarray) -> None:
        """After a segment: `success` (N,) whether it reached success at any step, `done` (N,) whether its episode
        ended. A finished episode is the trial's evidence for its arm; beta moves with it."""
        if self.trial is None or self.episodes_begun is None:
            return
        self.episode_succeeded |= success
        if not done.any():
            return  # no new evidence: beta stands
        for i in np.flatnonzero(done):  # all the evidence first, then the next arms are given from it
            self.trial.record(bool(self.episode_steered[i]), bool(self.episode_succeeded[i]))
            self.episodes_begun[i] += 1
            self.episode_succeeded[i] = False
        for i in np.flatnonzero(done):
            self.episode_steered[i] = self.next_arm(i)
        self.policy.outcome_beta = self.trial.beta()

    def assess(self, decision: Decision, tau_executed: Tensor, tau_expert: Tensor | None) -> dict[str, Tensor]:
        """beta_t, R_T, Q_task, Q_shaped at the decision (what rerun shows), per sub-env."""
        p = self.policy
        s, g = decision.features, decision.subgoal
        n = g.shape[0]
        at = SegmentBatch(obs=decision.batch, next_obs=decision.batch, tau=tau_executed, subgoal=g,
                          reward=g.new_zeros(n), num_steps=torch.zeros(n, dtype=torch.long, device=g.device),
                          terminated=torch.zeros(n, dtype=torch.bool, device=g.device),
                          expert=torch.zeros(n, dtype=torch.bool, device=g.device), tau_expert=tau_expert)
        teacher_obs = p.teacher_obs_of(decision.batch)
        with torch.no_grad():
            r_t = self.signal.reward(teacher_obs, tau_executed, tau_expert)
            q_task = p.critic.q_task(s, g).min(0).values
            q_shaped = p.critic.q_shaped(s, g).min(0).values
        beta, _ = coupling_weights(p, s, at, teacher_obs, r_t, self.signal, step=self.updates)
        return {"beta": beta, "teacher_reward": r_t, "q_task": q_task, "q_shaped": q_shaped}

    @torch.no_grad()
    def novelty(self, s: Tensor, num_samples: int) -> Tensor:
        """ThriftyDAgger's novelty, for a flow policy: the spread of the Brain's subgoals at s (mean std)."""
        g = self.policy.choose_subgoal(s.repeat_interleave(num_samples, 0)).view(s.shape[0], num_samples, -1)
        return g.std(1).mean(-1)

    @torch.no_grad()
    def success_estimate(self, s: Tensor, g: Tensor) -> Tensor:
        """Q_task(s, g) clipped to [0, 1]: with the sparse success reward it estimates (discounted) success."""
        return self.policy.critic.q_task(s, g).min(0).values.clamp(0.0, 1.0)

    @torch.no_grad()
    def critic_auc(self, rows: dict[str, Tensor], succeeded: Tensor) -> float | None:
        """How well Q_task(s, g) tells rows of episodes that succeeded from rows of episodes that failed:
        the area under the ROC curve (0.5: no idea, 1: perfect), on the game's own online rows."""
        if succeeded.all() or not succeeded.any():
            return None
        q = torch.cat([self.policy.critic.q_task(self.policy.encode(self.policy_obs(chunk, "obs/")),
                                                 chunk["subgoal"].to(self.device)).min(0).values.cpu()
                       for chunk in ({k: v[i : i + 4096] for k, v in rows.items()}
                                     for i in range(0, len(succeeded), 4096))])
        ranks = torch.empty(len(q))
        ranks[q.argsort()] = torch.arange(len(q), dtype=torch.float32)
        pos, neg = int(succeeded.sum()), int((~succeeded).sum())
        return float((ranks[succeeded].sum() - pos * (pos - 1) / 2) / (pos * neg))

    # ------------------------------------------------------------------ Learner
    def expert_rows(self, rows: dict[str, Tensor], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """D_E rows as the updates see them: mirrored and turned about their hand when the policy's
        `mirror_augmentation` / `yaw_augmentation` say so (augmentation.py), as offline training moves the demos."""
        c, n = self.policy.config, len(rows["reward"])
        if n and c.mirror_augmentation:
            rows = mirror_rows(rows, self.policy.env_state_layout, random_mirrors(n, generator=generator))
        if c.yaw_augmentation == "none" or n == 0:
            return rows
        angle = random_angles(n, c.yaw_augmentation_max, generator=generator)
        return turn_rows(rows, self.policy.env_state_layout, angle, c.yaw_augmentation)

    def learner_update(self, rows: dict[str, Tensor]) -> dict[str, float]:
        """One Learner step of the shared objective (learner/objective.py) on replay rows."""
        batch = SegmentBatch.from_replay({k: v.to(self.device) for k, v in rows.items()}, self.policy_obs,
                                         timeout_bootstraps=self.cfg.timeout_bootstraps)
        loss, info = learner_loss(self.policy, batch, self.objective, self.signal, step=self.updates)
        check_finite("Learner loss", loss.detach(), f" at Learner update {self.updates}")
        self.learner_opt.zero_grad(set_to_none=True)
        loss.backward()
        norms = clip_gradients(self.clip_groups, self.cfg.grad_clip_norm)
        self.learner_opt.step()
        self.policy.critic.update_targets(self.policy.config.target_tau)
        self.learner_sched.step()
        self.updates += 1
        return {**info, **norms, "learner/lr": self.learner_opt.param_groups[0]["lr"]}

    def task_critic_update(self, rows: dict[str, Tensor]) -> dict[str, float]:
        """One extra TD step of Q_task alone (its target network follows), between joint Learner updates."""
        batch = SegmentBatch.from_replay({k: v.to(self.device) for k, v in rows.items()}, self.policy_obs,
                                         timeout_bootstraps=self.cfg.timeout_bootstraps)
        loss, info = task_critic_loss(self.policy, batch)
        check_finite("Q_task loss", loss.detach(), f" at Learner update {self.updates}")
        self.task_critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.policy.critic.q_task.parameters(), self.cfg.grad_clip_norm)
        self.task_critic_opt.step()
        self.policy.critic.update_targets(self.policy.config.target_tau, task_only=True)
        self.task_critic_updates += 1
        return info

    # ------------------------------------------------------------------ Teacher
    def teacher_update(self, rows: dict[str, Tensor]) -> dict[str, float]:
        """One Teacher step on D_E rows: InfoNCE over the K structured negatives (plus the Learner's own
        segment at each expert state when `learner_negatives`) and the FM head."""
        p, cfg = self.policy, self.cfg
        batch = SegmentBatch.from_replay({k: v.to(self.device) for k, v in rows.items()}, self.policy_obs)
        extra = None
        if cfg.learner_negatives:
            tcp = batch.obs[OBS_TCP_POSE]
            with torch.no_grad():
                s = p.encode(batch.obs)
                tau_learner = p.muscle.sample(s, p.choose_subgoal(s), tcp)
                extra = actions_to_segment(self.executable(tau_learner, tcp), tcp, p.config.position_scale)[:, None]
        loss, info = teacher_loss(p, batch, extra_negatives=extra)
        check_finite("Teacher loss", loss.detach(), f" at Learner update {self.updates}")
        self.teacher_opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(p.teacher.parameters(), cfg.grad_clip_norm)
        self.teacher_opt.step()
        self.teacher_updates += 1
        return info | {"teacher/lr": self.teacher_opt.param_groups[0]["lr"]}

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {"learner_opt": self.learner_opt.state_dict(), "teacher_opt": self.teacher_opt.state_dict(),
                "learner_sched": self.learner_sched.state_dict(), "teacher_sched": self.teacher_sched.state_dict(),
                "task_critic_opt": self.task_critic_opt.state_dict(), "updates": self.updates,
                "task_critic_updates": self.task_critic_updates, "teacher_updates": self.teacher_updates,
                # The episode in progress is not resumed (the env resets); its sub-env starts the next on the arm
                # it was given, and Thompson's draws go on from where they were.
                "trial": None if self.trial is None else {
                    **self.trial.state_dict(), "arm_rng": self.arm_rng.bit_generator.state,
                    "episodes_begun": None if self.episodes_begun is None else self.episodes_begun.tolist(),
                    "episode_steered": None if self.episode_steered is None else self.episode_steered.tolist()}}

    def load_state_dict(self, state: dict) -> None:
        self.learner_opt.load_state_dict(state["learner_opt"])
        self.teacher_opt.load_state_dict(state["teacher_opt"])
        self.learner_sched.load_state_dict(state["learner_sched"])
        self.teacher_sched.load_state_dict(state["teacher_sched"])
        self.updates = state["updates"]
        if "task_critic_opt" in state:  # checkpoints from before the extra Q_task updates lack it
            self.task_critic_opt.load_state_dict(state["task_critic_opt"])
            self.task_critic_updates = state["task_critic_updates"]
        self.teacher_updates = state.get("teacher_updates", 0)  # not counted before 2026-12-24
        if self.trial is not None and state.get("trial") is not None:
            self.trial.load_state_dict(state["trial"])
            begun = state["trial"]["episodes_begun"]
            if begun is not None:
                self.episodes_begun = np.asarray(begun, dtype=np.int64)
                self.episode_succeeded = np.zeros(len(self.episodes_begun), dtype=bool)
                steered = state["trial"].get("episode_steered")  # checkpoints before Thompson allocation: alternation
                self.episode_steered = (np.asarray(steered, dtype=bool) if steered is not None else
                                        (self.episodes_begun + np.arange(len(begun))) % 2 == 1)
            if "arm_rng" in state["trial"]:
                self.arm_rng.bit_generator.state = state["trial"]["arm_rng"]
            self.policy.outcome_beta = self.trial.beta()
