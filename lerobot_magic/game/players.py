"""The two players of the game and their updates (Sections 2.1, 2.4, 2.5).

Learner update (slow, alpha^L_n), on a batch mixed from D_E and the online buffer:
  - dual critic on segment transitions: Q_task <- R_env,  Q_shaped <- R_env + beta_t R_T, with beta_t
    per sample from the coupling at the batch's (s, g); bootstrap with gamma^(steps executed) unless the
    segment ended by termination (truncation bootstraps);
  - Brain: importance-sampling flow matching (DESIGN.md): candidates {g from the buffer} + M Brain
    samples, weighted by softmax(Q_shaped / alpha); the `bc` actor (DAgger, A9/A10) clones D_E's subgoals;
  - Muscle: keeps fitting D_E's segments (it executes every segment, so it stays anchored to experts).
Teacher update (fast, alpha^T_n, N_T per Learner update), on D_E: InfoNCE over the K structured
negatives plus the Learner's own segment at the same state (the adversarial half of the game), and
the FM head; spectral norm and R_T clipping live in the Teacher itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lerobot_magic.envs.maniskill import OBS_IMAGES_PREFIX, OBS_TCP_POSE
from lerobot_magic.game.config import GameConfig
from lerobot_magic.game.schedules import RobbinsMonro, check_two_timescales
from lerobot_magic.learner.brain import importance_weights
from lerobot_magic.learner.critics import td_loss
from lerobot_magic.segments import actions_to_segment, subgoal_of
from lerobot_magic.teacher.oracle import oracle_direction, oracle_reward


class NonFiniteError(RuntimeError):
    """A NaN or inf reached the game; the message names the tensor."""


def check_finite(name: str, value, where: str = "") -> None:
    t = torch.as_tensor(value)
    if t.is_floating_point() and not bool(torch.isfinite(t).all()):
        bad = int((~torch.isfinite(t)).sum())
        raise NonFiniteError(f"non-finite {name} ({bad} NaN/inf of {t.numel()} values){where}; stopping the run")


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
        teacher_ids = {id(p) for p in policy.teacher.parameters()}
        learner = [p for p in policy.parameters() if p.requires_grad and id(p) not in teacher_ids]
        self.learner_opt = torch.optim.AdamW(learner, lr=cfg.learner_lr)
        self.teacher_opt = torch.optim.AdamW(policy.teacher.parameters(), lr=cfg.teacher_lr)
        self.learner_schedule = RobbinsMonro(cfg.learner_kappa, cfg.schedule_n0)
        self.teacher_schedule = RobbinsMonro(cfg.teacher_kappa, cfg.schedule_n0)
        check_two_timescales(self.learner_schedule, self.teacher_schedule)
        # Both schedulers step once per Learner update: one clock n for alpha^L_n and alpha^T_n.
        self.learner_sched = self.learner_schedule.scheduler(self.learner_opt)
        self.teacher_sched = self.teacher_schedule.scheduler(self.teacher_opt)
        self.updates = 0  # Learner updates of this game (drives the warm-up and the schedules)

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
        g = p.brain.sample(s)
        tcp = batch[OBS_TCP_POSE]
        tau = p.muscle.sample(s, g, tcp)
        actions = self.executable(tau, tcp)
        return Decision(subgoal=g, tau=tau, actions=actions.cpu().numpy(), features=s, batch=batch)

    def teacher_reward(self, teacher_obs: Tensor, tau: Tensor, tau_expert: Tensor | None) -> Tensor:
        if self.cfg.teacher == "learned":
            return self.policy.teacher.reward(teacher_obs, tau)
        if self.cfg.teacher == "oracle":
            return oracle_reward(tau, tau_expert, self.policy.config.reward_clip)
        return torch.zeros(tau.shape[0], device=tau.device)

    def direction_fn(self, teacher_obs: Tensor, tau_expert: Tensor | None):
        if self.cfg.teacher == "oracle":
            return lambda tau: oracle_direction(tau, tau_expert)
        return lambda tau: self.policy.teacher.direction(teacher_obs, tau)

    def assess(self, decision: Decision, tau_executed: Tensor, tau_expert: Tensor | None) -> dict[str, Tensor]:
        """beta_t, R_T, Q_task, Q_shaped at the decision (what rerun shows), per sub-env."""
        p = self.policy
        batch = decision.batch
        teacher_obs = p.teacher_obs_of(batch)
        s, g = decision.features, decision.subgoal
        with torch.no_grad():
            r_t = self.teacher_reward(teacher_obs, tau_executed, tau_expert)
            q_task = p.critic.q_task(s, g).min(0).values
            q_shaped = p.critic.q_shaped(s, g).min(0).values
        beta, _ = p.coupling_weights(s, g, batch[OBS_TCP_POSE], teacher_obs, r_t, step=self.updates,
                                     direction_fn=self.direction_fn(teacher_obs, tau_expert))
        return {"beta": beta, "teacher_reward": r_t, "q_task": q_task, "q_shaped": q_shaped}

    @torch.no_grad()
    def novelty(self, s: Tensor, num_samples: int) -> Tensor:
        """ThriftyDAgger's novelty, for a flow policy: the spread of the Brain's subgoals at s (mean std)."""
        g = self.policy.brain.sample(s.repeat_interleave(num_samples, 0)).view(s.shape[0], num_samples, -1)
        return g.std(1).mean(-1)

    @torch.no_grad()
    def success_estimate(self, s: Tensor, g: Tensor) -> Tensor:
        """Q_task(s, g) clipped to [0, 1]: with the sparse success reward it estimates (discounted) success."""
        return self.policy.critic.q_task(s, g).min(0).values.clamp(0.0, 1.0)

    # ------------------------------------------------------------------ Learner
    def learner_update(self, rows: dict[str, Tensor]) -> dict[str, float]:
        p, c, cfg = self.policy, self.policy.config, self.cfg
        rows = {k: v.to(self.device) for k, v in rows.items()}
        obs, nxt = self.policy_obs(rows, "obs/"), self.policy_obs(rows, "next_obs/")
        B = rows["reward"].shape[0]
        s, s_next = p.encode({k: torch.cat([obs[k], nxt[k]]) for k in obs}).split(B)
        tau, g, tcp, expert = rows["tau"], rows["subgoal"], obs[OBS_TCP_POSE], rows["expert"]
        s_c, s_next_c = s.detach(), s_next.detach()
        teacher_obs = p.teacher_obs_of(obs)

        with torch.no_grad():
            r_t = self.teacher_reward(teacher_obs, tau, rows["tau_expert"])
            g_next = p.brain.sample(s_next_c)
            bootstrap = (c.gamma ** rows["num_steps"].float()) * (~rows["terminated"]).float()
            target_task = rows["reward"] + bootstrap * p.critic.q_task_target(s_next_c, g_next).min(0).values
        beta, coupling_info = p.coupling_weights(s_c, g, tcp, teacher_obs, r_t, step=self.updates,
                                                 direction_fn=self.direction_fn(teacher_obs, rows["tau_expert"]))
        with torch.no_grad():
            target_shaped = (rows["reward"] + beta * r_t
                             + bootstrap * p.critic.q_shaped_target(s_next_c, g_next).min(0).values)
        q_task, q_shaped = p.critic.q_task(s_c, g), p.critic.q_shaped(s_c, g)
        q_task_loss, q_shaped_loss = td_loss(q_task, target_task), td_loss(q_shaped, target_shaped)

        ess = q_spread = float("nan")
        if cfg.actor == "critic":
            M = cfg.actor_candidates
            with torch.no_grad():
                samples = p.brain.sample(s_c.repeat_interleave(M, 0)).view(B, M, -1)
                candidates = torch.cat([g[:, None], samples], 1)  # (B, M + 1, 10)
                s_rep = s_c[:, None].expand(B, M + 1, s_c.shape[-1]).reshape(B * (M + 1), -1)
                q_cand = p.critic.q_shaped(s_rep, candidates.reshape(B * (M + 1), -1)).min(0).values.view(B, M + 1)
                # Temperature alpha in units of the batch's typical spread of Q among a state's candidates
                # (DESIGN.md): still softmax(Q / alpha') with alpha' > 0, but meaningful whatever Q's scale.
                q_scale = q_cand.std(1).mean().clamp_min(1e-6) if cfg.alpha_relative else 1.0
                weights = importance_weights(q_cand, cfg.alpha * q_scale)
            brain_loss, _ = p.brain.loss(s.repeat_interleave(M + 1, 0), candidates.reshape(B * (M + 1), -1),
                                         weights.reshape(-1))
            # Effective sample size of the weights per state, as a share of M + 1: 1 = uniform (plain
            # self-imitation), 1 / (M + 1) = one candidate takes all (greedy).
            ess = (weights.sum(1).pow(2) / weights.pow(2).sum(1)).mean().item() / (M + 1)
            q_spread = (q_cand.max(1).values - q_cand.min(1).values).mean().item()
        else:  # behaviour cloning on the expert rows (demos, takeovers, labels)
            brain_loss = p.brain.loss(s[expert], g[expert])[0] if expert.any() else s.sum() * 0
        muscle_loss = s.sum() * 0
        if cfg.finetune_muscle and expert.any():
            muscle_loss, _ = p.muscle.loss(s[expert], subgoal_of(tau[expert]), tcp[expert], tau[expert])

        loss = q_task_loss + q_shaped_loss + brain_loss + muscle_loss
        check_finite("Learner loss", loss.detach(), f" at Learner update {self.updates}")
        self.learner_opt.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(
            [q for group in self.learner_opt.param_groups for q in group["params"]], cfg.grad_clip_norm)
        self.learner_opt.step()
        p.critic.update_targets(c.target_tau)
        self.learner_sched.step()
        self.updates += 1
        return {
            "critic/q_task_loss": q_task_loss.item(), "critic/q_shaped_loss": q_shaped_loss.item(),
            "critic/q_task_mean": q_task.mean().item(), "critic/q_shaped_mean": q_shaped.mean().item(),
            "brain/loss": brain_loss.item(), "brain/weights_ess": ess, "brain/q_spread": q_spread, "muscle/fm_loss": muscle_loss.item(),
            "teacher/reward_mean": r_t.mean().item(), "learner/grad_norm": float(grad_norm),
            "learner/lr": self.learner_opt.param_groups[0]["lr"],
            **{f"coupling/{k}": v for k, v in coupling_info.items()},
        }

    # ------------------------------------------------------------------ Teacher
    def teacher_update(self, rows: dict[str, Tensor]) -> dict[str, float]:
        p, cfg = self.policy, self.cfg
        rows = {k: v.to(self.device) for k, v in rows.items()}
        obs = self.policy_obs(rows, "obs/")
        tcp = obs[OBS_TCP_POSE]
        extra = None
        if cfg.learner_negatives:
            with torch.no_grad():
                s = p.encode(obs)
                tau_learner = p.muscle.sample(s, p.brain.sample(s), tcp)
                extra = actions_to_segment(self.executable(tau_learner, tcp), tcp, p.config.position_scale)[:, None]
        loss, info = p.teacher.loss_from_features(p.teacher.encoder(p.teacher_obs_of(obs)), rows["tau"],
                                                  rows["tau_shifted"], extra)
        check_finite("Teacher loss", loss.detach(), f" at Learner update {self.updates}")
        self.teacher_opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(p.teacher.parameters(), cfg.grad_clip_norm)
        self.teacher_opt.step()
        return {f"teacher/{k}": v for k, v in info.items()} | {"teacher/lr": self.teacher_opt.param_groups[0]["lr"]}

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {"learner_opt": self.learner_opt.state_dict(), "teacher_opt": self.teacher_opt.state_dict(),
                "learner_sched": self.learner_sched.state_dict(), "teacher_sched": self.teacher_sched.state_dict(),
                "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.learner_opt.load_state_dict(state["learner_opt"])
        self.teacher_opt.load_state_dict(state["teacher_opt"])
        self.learner_sched.load_state_dict(state["learner_sched"])
        self.teacher_sched.load_state_dict(state["teacher_sched"])
        self.updates = state["updates"]
