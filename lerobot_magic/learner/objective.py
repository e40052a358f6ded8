"""The Learner's objective, one for offline training and the online game.

`MagicPolicy.forward` (lerobot-train, magic-train) and `Players.learner_update` (magic-finetune) both
turn their data into a `SegmentBatch` and call `learner_loss`; the Teacher's InfoNCE + FM loss is
`teacher_loss` on a batch of expert rows. What differs between the two is data, not code:

                       offline (a LeRobot batch of demos)       online (replay rows: D_E + online buffer)
  next subgoal g'      the demo's own next segment (SARSA)      the acting policy's at s' (on-policy)
  actor                "bc": flow matching on expert rows       "fql": bc + the one-step policy climbing
                       (+ the one-step policy's distillation)   Q_shaped near the flow; "isfm"; or "bc"
  Teacher signal       learned                                  learned / oracle / none (presets)
  Teacher update       summed into the loss, its own lr group   N_T steps on D_E with its own optimiser

One discount rule: a segment's return is sum_k gamma^k r_k over the steps it executed, and it
bootstraps with gamma^(steps executed) unless the episode terminated inside it (a time-out still
bootstraps). A reward (success) ends the segment, as the game's env ends the episode there.
Every loss term returns `(loss, info)` and the metric names are the same offline and online.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from lerobot_magic.coupling import CouplingInputs, coupling_beta
from lerobot_magic.envs.maniskill import ACTION, OBS_TCP_POSE
from lerobot_magic.learner.brain import importance_weights
from lerobot_magic.learner.critics import td_loss
from lerobot_magic.nn import frozen
from lerobot_magic.segments import (actions_to_segment, subgoal_of, subgoal_with_gradient_in, tangent_covector,
                                    tangent_parts)
from lerobot_magic.teacher.signal import TeacherSignal

ACTORS = ("bc", "fql", "isfm")
REWARD = "next.reward"


@dataclass
class SegmentBatch:
    """B segment transitions: a decision at `obs`, the H-step segment it planned (tau, g), and what
    followed the `num_steps` of it that ran before the next decision (MagicConfig.n_action_steps, fewer
    when the episode ended): Q(s, g) is the value of running g's plan that long, then deciding again."""

    obs: dict[str, Tensor]  # normalised policy inputs at the decision
    next_obs: dict[str, Tensor]  # normalised policy inputs after the executed steps
    tau: Tensor  # (B, H, 10) the executed segment, relative to obs's TCP (segment encoding)
    subgoal: Tensor  # (B, 10) the g the critics score (the Brain's own, or the segment's last pose)
    reward: Tensor  # (B,) sum_k gamma^k r_k over the executed steps
    num_steps: Tensor  # (B,) env steps executed
    terminated: Tensor  # (B,) bool: the episode ended inside the segment (no bootstrap)
    expert: Tensor  # (B,) bool: an expert's segment (demo, takeover, label): BC and Teacher positives
    tau_shifted: Tensor | None = None  # (B, H, 10) the segment time_shift steps later (Teacher negative)
    tau_expert: Tensor | None = None  # (B, H, 10) the expert's segment from the same state (oracle Teacher)
    next_subgoal: Tensor | None = None  # (B, 10) the subgoal taken at next_obs; None: the Brain samples one

    def __len__(self) -> int:
        return self.reward.shape[0]

    # ------------------------------------------------------------------ adapters
    @classmethod
    def from_lerobot(cls, batch: dict[str, Tensor], obs_keys: list[str], horizon: int, time_shift: int,
                     gamma: float, position_scale: float, decision_steps: int | None = None) -> "SegmentBatch":
        """A LeRobot training batch of expert demos: observations at delta indices [0, n], actions at
        [0, 2H), rewards at [0, n), with `_is_pad` masks, where n = `decision_steps` (default H) is how
        many steps of each segment run before the next decision (MagicConfig.n_action_steps)."""
        H = horizon
        n = H if decision_steps is None else decision_steps
        missing = [k for k in [*obs_keys, ACTION, REWARD] if k not in batch]
        if missing:
            raise KeyError(f"MAGIC batch lacks {missing}; it has {sorted(batch)}")
        actions = batch[ACTION]
        if actions.ndim != 3 or actions.shape[1] < n + H:
            raise ValueError(f"{ACTION!r} must be (B, >= {n + H}, 7): this segment, the next decision's and "
                             f"the time-shifted negative; got {tuple(actions.shape)}")
        obs = {k: batch[k][:, 0] for k in obs_keys}
        next_obs = {k: batch[k][:, 1] for k in obs_keys}
        B = actions.shape[0]
        tcp, tcp_next = obs[OBS_TCP_POSE], next_obs[OBS_TCP_POSE]
        tau = actions_to_segment(actions[:, :H], tcp, position_scale)
        rewards = batch[REWARD].reshape(B, -1)[:, :n]
        reward_pad = batch.get(f"{REWARD}_is_pad")
        reward_pad = torch.zeros_like(rewards, dtype=torch.bool) if reward_pad is None else reward_pad[:, :n]
        reward, num_steps, terminated = segment_outcome(rewards, reward_pad, gamma)
        return cls(obs=obs, next_obs=next_obs, tau=tau, subgoal=subgoal_of(tau), reward=reward,
                   num_steps=num_steps, terminated=terminated, expert=torch.ones(B, dtype=torch.bool, device=tau.device),
                   tau_shifted=actions_to_segment(actions[:, time_shift : time_shift + H], tcp, position_scale),
                   tau_expert=tau,
                   next_subgoal=subgoal_of(actions_to_segment(actions[:, n : n + H], tcp_next, position_scale)))

    @classmethod
    def from_replay(cls, rows: dict[str, Tensor], normalise: Callable[[dict[str, Tensor], str], dict[str, Tensor]],
                    timeout_bootstraps: bool = True) -> "SegmentBatch":
        """Replay rows (game/replay.py's layout); `normalise(rows, prefix)` gives the policy inputs of the
        raw observations under `prefix` ("obs/" or "next_obs/"). `timeout_bootstraps=False` ends the
        value at a time-out too (rows store `terminated` and `truncated` apart): Q then estimates success
        within the task's step budget, which is what evaluation counts (DESIGN.md)."""
        terminated = rows["terminated"] if timeout_bootstraps else rows["terminated"] | rows["truncated"]
        return cls(obs=normalise(rows, "obs/"), next_obs=normalise(rows, "next_obs/"), tau=rows["tau"],
                   subgoal=rows["subgoal"], reward=rows["reward"], num_steps=rows["num_steps"],
                   terminated=terminated, expert=rows["expert"], tau_shifted=rows.get("tau_shifted"),
                   tau_expert=rows.get("tau_expert"))


def segment_outcome(step_rewards: Tensor, is_pad: Tensor, gamma: float) -> tuple[Tensor, Tensor, Tensor]:
    """(return, steps executed, terminated) of segments from their per-step rewards (B, H).

    A reward is the success signal (R_env sparse, as every MAGIC dataset and the game record it): the
    segment ends on its first rewarded step, which terminates the episode. Padded steps (after the
    episode's last frame) were never executed; an episode that ends inside the window without a reward
    was cut by its time limit and bootstraps.
    """
    executed = ~is_pad
    rewarded = (step_rewards != 0) & executed
    terminated = rewarded.any(-1)
    first = rewarded.float().argmax(-1)  # first rewarded step (0 when none)
    num_steps = torch.where(terminated, first + 1, executed.sum(-1))
    first_reward = step_rewards.gather(-1, first[:, None]).squeeze(-1)
    reward = torch.where(terminated, gamma ** first.to(step_rewards.dtype) * first_reward,
                         torch.zeros_like(first_reward))
    return reward, num_steps, terminated


def bootstrap_discount(num_steps: Tensor, terminated: Tensor, gamma: float) -> Tensor:
    """gamma^(steps executed), 0 after a termination: the factor on Q(s', g') in every TD target."""
    return gamma ** num_steps.to(torch.float32) * (~terminated.bool()).float()


# ---------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class LearnerObjective:
    """How the Learner learns from a SegmentBatch (built from MagicConfig offline, GameConfig online)."""

    actor: str = "bc"  # "bc": flow matching on expert rows' subgoals; "fql": + Q_shaped's gradient; "isfm"
    distill_weight: float = 10.0  # fql: weight of the one-step policy's distillation to the flow (FQL's alpha)
    distill_rows: int | None = None  # rows of a batch the distillation's ODE target is integrated for (None: all)
    q_warmup: int = 0  # fql: Learner updates before the -Q term starts (the critic learns the online data first)
    actor_q: str = "mean"  # fql: the twin heads' "mean" (FQL's default) or "min" (pessimistic) as the actor's Q
    # fql / isfm: the critic the actor climbs or weighs its candidates by. "shaped" (the paper's Q_shaped); "task"
    # where no Teacher shapes (beta = 0 or R_T = 0): Q_shaped equals Q_task there by definition, but a game starts
    # from an offline Q_shaped that learned beta_0 R_T, and climbing that inherited Teacher value is not "no
    # Teacher" (DESIGN.md)
    actor_critic: str = "shaped"
    actor_candidates: int = 4  # isfm: Brain samples per state weighed against the row's subgoal
    alpha: float = 1.0  # isfm: entropy temperature (> 0, Proposition 1) ...
    alpha_relative: bool = True  # ... in units of the batch's mean spread (std) of Q among a state's candidates
    # fql: weight of the Teacher's direction in the one-step policy's update, beta_t v_T / mean|v_T| at
    # (s, mu(s, z)): the Teacher's vector field in subgoal space steers the actor directly, gated by the
    # coupling, instead of only through the reward Q_shaped learns (DESIGN.md "The Teacher's direction").
    teacher_direction_weight: float = 0.0
    fit_muscle: bool = True  # keep fitting the Muscle to the expert rows' segments
    critic_weight: float = 1.0  # weight of the TD losses

    def __post_init__(self):
        if self.actor not in ACTORS:
            raise ValueError(f"actor must be one of {ACTORS}; got {self.actor!r}")
        if self.alpha <= 0:
            raise ValueError(f"alpha (entropy temperature) must be > 0 (Proposition 1); got {self.alpha}")
        if self.distill_weight < 0:
            raise ValueError(f"distill_weight must be >= 0; got {self.distill_weight}")
        if self.distill_rows is not None and self.distill_rows < 1:
            raise ValueError(f"distill_rows must be >= 1 or None; got {self.distill_rows}")
        if self.actor_q not in ("mean", "min"):
            raise ValueError(f"actor_q must be 'mean' or 'min'; got {self.actor_q!r}")
        if self.actor_critic not in ("shaped", "task"):
            raise ValueError(f"actor_critic must be 'shaped' or 'task'; got {self.actor_critic!r}")
        if self.teacher_direction_weight < 0:
            raise ValueError(f"teacher_direction_weight must be >= 0; got {self.teacher_direction_weight}")


# ---------------------------------------------------------------------------- the terms
def teacher_pullback(policy, s: Tensor, g: Tensor, tcp_pose: Tensor, teacher_obs: Tensor, signal: TeacherSignal,
                     tau_expert: Tensor | None) -> tuple[Tensor, Tensor]:
    """(v_T, tau): the Teacher's direction v_T = J^T v~_T (B, 10) at the Muscle's segment tau for (s, g),
    pulled back through the Muscle's Jacobian d tau / d g (one VJP)."""
    direction = lambda tau: signal.direction(teacher_obs, tau, tau_expert)  # noqa: E731
    return policy.muscle.pullback(s, g, tcp_pose, direction, num_steps=policy.config.coupling_flow_steps)


def coupling_beta_at(policy, s: Tensor, g: Tensor, v_t: Tensor | None, r_teacher: Tensor, step: int,
                     grad_q_task: Tensor | None = None) -> Tensor:
    """beta_t per row at (s, g) by the configured coupling; `v_t` is the pulled-back Teacher direction
    (None during the warm-up or for couplings that do not read it); `grad_q_task` is grad_g Q_task at
    (s, g) where the caller already has it (None: computed here)."""
    c = policy.config
    inputs = CouplingInputs(teacher_reward=r_teacher, subgoal=g, outcome_beta=policy.outcome_beta)
    if v_t is not None:
        grad_q = policy.critic.task_value_gradient(s, g) if grad_q_task is None else grad_q_task
        if c.coupling == "agreement":  # the cosine of real motions: both covectors in the tangent chart's parts
            v_t = tangent_parts(tangent_covector(g, v_t), c.critic_gradient_parts)
            grad_q = tangent_parts(tangent_covector(g, grad_q), c.critic_gradient_parts)
        inputs.teacher_direction, inputs.grad_q_task = v_t, grad_q
        inputs.q_task = lambda g_: policy.critic.q_task(s, g_).min(0).values
    return coupling_beta(
        c.coupling, inputs, step=step, warmup_steps=c.warmup_steps, beta_0=c.beta_0,
        threshold=c.coupling_threshold, step_size=c.coupling_step_size, temperature=c.coupling_temperature,
        margin=c.agreement_margin, beta_fixed=c.beta_fixed, sceptical=c.outcome_sceptical,
    )


def needs_direction(policy, step: int) -> bool:
    """Whether the coupling reads the Teacher's direction at this update (after its warm-up)."""
    return policy.config.coupling in ("agreement", "advantage") and step >= policy.config.warmup_steps


def coupling_weights(policy, s: Tensor, batch: SegmentBatch, teacher_obs: Tensor, r_teacher: Tensor,
                     signal: TeacherSignal, step: int,
                     task_value: tuple[Tensor, Tensor] | None = None) -> tuple[Tensor, dict]:
    """beta_t per row at the Learner's (s, g): the configured coupling of the Teacher's direction,
    pulled back through the Muscle's Jacobian, against grad_g Q_task. `step` (Learner updates so far)
    drives the warm-up. `task_value` = (Q_task(s, g) (2, B) with its graph, the g (requires grad) it was
    read at): the TD loss's own forward pass, differentiated here for grad_g Q_task instead of a second one."""
    g = batch.subgoal
    v_t = grad_q = None
    if needs_direction(policy, step):
        v_t, _ = teacher_pullback(policy, s, g, batch.obs[OBS_TCP_POSE], teacher_obs, signal, batch.tau_expert)
        if task_value is not None:
            q, g_read = task_value
            (grad_q,) = torch.autograd.grad(q.min(0).values.sum(), g_read, retain_graph=True)
    beta = coupling_beta_at(policy, s, g, v_t, r_teacher, step, grad_q_task=grad_q)
    return beta, {"beta_mean": beta.mean().item(), "beta_std": beta.std().item() if beta.numel() > 1 else 0.0}


def critic_loss(policy, batch: SegmentBatch, s: Tensor, s_next: Tensor, signal: TeacherSignal, step: int,
                weight: float = 1.0) -> tuple[Tensor, dict]:
    """TD losses of the dual critic: Q_task <- R_env, Q_shaped <- R_env + beta_t R_T. The critics see s
    through a stop-gradient (the Eye learns from the generative losses, as in DrQ-style actor-critics)."""
    p, c = policy, policy.config
    s, s_next = s.detach(), s_next.detach()
    teacher_obs = p.teacher_obs_of(batch.obs)
    with torch.no_grad():
        r_teacher = signal.reward(teacher_obs, batch.tau, batch.tau_expert)
        g_next = batch.next_subgoal if batch.next_subgoal is not None else p.choose_subgoal(s_next)
        discount = bootstrap_discount(batch.num_steps, batch.terminated, c.gamma)
    # Q_task(s, g)'s forward serves its TD loss and, differentiated in g, the coupling's grad_g Q_task.
    g = batch.subgoal.detach().requires_grad_(needs_direction(p, step))
    q_task = p.critic.q_task(s, g)
    beta, coupling_info = coupling_weights(p, s, batch, teacher_obs, r_teacher, signal, step, task_value=(q_task, g))
    with torch.no_grad():
        target_task = task_target(p, batch, s_next, g_next, discount)
        target_shaped = (batch.reward + beta * r_teacher
                         + discount * p.critic.q_shaped_target(s_next, g_next).min(0).values)
    q_shaped = p.critic.q_shaped(s, batch.subgoal)
    q_task_loss, q_shaped_loss = td_loss(q_task, target_task), td_loss(q_shaped, target_shaped)
    info = {
        "critic/q_task_loss": q_task_loss.item(), "critic/q_shaped_loss": q_shaped_loss.item(),
        "critic/q_task_mean": q_task.mean().item(), "critic/q_shaped_mean": q_shaped.mean().item(),
        "teacher/reward_mean": r_teacher.mean().item(),
        **{f"coupling/{k}": v for k, v in coupling_info.items()},
    }
    return weight * (q_task_loss + q_shaped_loss), info


def task_target(policy, batch: SegmentBatch, s_next: Tensor, g_next: Tensor, discount: Tensor) -> Tensor:
    """Q_task's TD target: R_env + gamma^(steps) min Q_task_target(s', g'), 0 after a termination."""
    return batch.reward + discount * policy.critic.q_task_target(s_next, g_next).min(0).values


def task_critic_loss(policy, batch: SegmentBatch) -> tuple[Tensor, dict]:
    """Q_task's TD loss alone, for the game's extra task-critic updates (`task_critic_updates`): no Teacher,
    no coupling, no actor, so it costs an Eye pass and the critic, not the Muscle's VJP. Q_task is the
    coupling's reference direction and A1's actor signal; its action gradient needs more fitting than the
    joint update gives it (DESIGN.md "What makes grad_g Q_task informative")."""
    p = policy
    with torch.no_grad():
        s, s_next = p.encode(batch.obs), p.encode(batch.next_obs)
        g_next = batch.next_subgoal if batch.next_subgoal is not None else p.choose_subgoal(s_next)
        target = task_target(p, batch, s_next, g_next, bootstrap_discount(batch.num_steps, batch.terminated, p.config.gamma))
    loss = td_loss(p.critic.q_task(s, batch.subgoal), target)
    return loss, {"critic/q_task_extra_loss": loss.item()}


def actor_loss(policy, batch: SegmentBatch, s: Tensor, objective: LearnerObjective, step: int = 0,
               signal: TeacherSignal | None = None) -> tuple[Tensor, dict]:
    """The Brain's loss: flow matching on the expert rows' subgoals (behaviour cloning, every actor) and
    the one-step policy's distillation to the flow, plus by actor
      "fql":  -Q_shaped(s, mu(s, z)) / mean|Q_shaped| (the critic frozen; Park et al. 2025's actor; Q_task where
              no Teacher shapes, `actor_critic`; moving only the subgoal's `critic_gradient_parts`), and
              with `teacher_direction_weight` w > 0 and a `signal`: -w beta_t <v_T, mu(s, z)> / mean|v_T|,
              v_T the Teacher's direction pulled back at (s, mu(s, z)), beta_t the coupling there;
      "isfm": importance-sampling flow matching over the row's subgoal and M flow samples, weighted by
              softmax(Q_shaped / alpha) (Q_task by `actor_critic`; the paper's reading before the game measured
              it; DESIGN.md).
    The critics' terms see s through a stop-gradient: the Eye learns from the generative losses."""
    p = policy
    expert = batch.expert
    if expert.any():
        bc, _ = p.brain.loss(s[expert], batch.subgoal[expert])
    else:
        bc = s.sum() * 0
    s_c = s.detach()
    distill, g_mu = p.brain.distillation_loss(s_c, objective.distill_rows)
    info = {"brain/loss": bc.item(), "brain/distill_loss": distill.item()}
    if objective.actor == "bc" or (objective.actor == "fql" and step < objective.q_warmup):
        return bc + distill, info
    # The critic the actor climbs (fql) or weighs its candidates by (isfm): Q_task where no Teacher shapes.
    critic = p.critic.q_task if objective.actor_critic == "task" else p.critic.q_shaped
    if objective.actor == "fql":
        with frozen(critic):
            # The -Q step moves only the parts of the subgoal whose critic gradient is trusted (critic_gradient_parts).
            heads = critic(s_c, subgoal_with_gradient_in(g_mu, p.config.critic_gradient_parts))
            q = heads.min(0).values if objective.actor_q == "min" else heads.mean(0)
        # Dividing by mean |Q| (detached) makes the distillation weight mean the same at any reward scale.
        q_loss = -q.mean() / q.abs().mean().detach().clamp_min(1e-6)
        info.update({"brain/q_loss": q_loss.item(), "brain/q_mean": q.mean().item()})
        loss = bc + objective.distill_weight * distill + q_loss
        if objective.teacher_direction_weight > 0 and signal is not None:
            direction, direction_info = teacher_direction_loss(p, batch, s_c, g_mu, objective.teacher_direction_weight,
                                                               signal, step)
            loss = loss + direction
            info.update(direction_info)
        return loss, info
    B, M = len(batch), objective.actor_candidates
    with torch.no_grad():
        samples = p.brain.sample(s_c.repeat_interleave(M, 0)).view(B, M, -1)
        candidates = torch.cat([batch.subgoal[:, None], samples], 1)  # (B, M + 1, 10)
        s_rep = s_c[:, None].expand(B, M + 1, s_c.shape[-1]).reshape(B * (M + 1), -1)
        q_cand = critic(s_rep, candidates.reshape(B * (M + 1), -1)).min(0).values.view(B, M + 1)
        # alpha in units of the batch's typical spread of Q among a state's candidates (DESIGN.md): still
        # softmax(Q / alpha') with alpha' > 0, but meaningful whatever Q's scale.
        q_scale = q_cand.std(1).mean().clamp_min(1e-6) if objective.alpha_relative else 1.0
        weights = importance_weights(q_cand, objective.alpha * q_scale)
    loss, _ = p.brain.loss(s.repeat_interleave(M + 1, 0), candidates.reshape(B * (M + 1), -1), weights.reshape(-1))
    # Effective sample size of the weights per state, as a share of M + 1: 1 = uniform (plain
    # self-imitation), 1 / (M + 1) = one candidate takes all (greedy).
    ess = (weights.sum(1).pow(2) / weights.pow(2).sum(1)).mean().item() / (M + 1)
    q_spread = (q_cand.max(1).values - q_cand.min(1).values).mean().item()
    info.update({"brain/isfm_loss": loss.item(), "brain/weights_ess": ess, "brain/q_spread": q_spread})
    return loss + distill, info


def teacher_direction_loss(policy, batch: SegmentBatch, s: Tensor, g_mu: Tensor, weight: float,
                           signal: TeacherSignal, step: int) -> tuple[Tensor, dict]:
    """-w beta_t <v_T, mu> / mean|v_T|: the one-step policy's subgoal moves along the Teacher's direction
    at its own subgoal, as far as the coupling trusts it there. v_T is normalised by its batch mean norm
    (detached), so w means the same whatever the FM head's scale, and rows keep their relative lengths."""
    p = policy
    g = g_mu.detach()
    teacher_obs = p.teacher_obs_of(batch.obs)
    tcp = batch.obs[OBS_TCP_POSE]
    v_t, tau = teacher_pullback(p, s, g, tcp, teacher_obs, signal, batch.tau_expert)
    with torch.no_grad():
        r_teacher = signal.reward(teacher_obs, tau, batch.tau_expert)
    beta = coupling_beta_at(p, s, g, v_t if needs_direction(p, step) else None, r_teacher, step)
    v_unit = (v_t / v_t.norm(dim=-1).mean().clamp_min(1e-8)).detach()
    info = {"brain/direction_beta_mean": beta.mean().item(), "brain/direction_norm": v_t.norm(dim=-1).mean().item()}
    return -weight * (beta[:, None] * v_unit * g_mu).sum(-1).mean(), info


def muscle_loss(policy, batch: SegmentBatch, s: Tensor) -> tuple[Tensor, dict]:
    """Conditional flow matching of the Muscle on the expert rows' segments (their own subgoals)."""
    expert = batch.expert
    if not expert.any():
        return s.sum() * 0, {"muscle/loss": 0.0}
    tau = batch.tau[expert]
    loss, _ = policy.muscle.loss(s[expert], subgoal_of(tau), batch.obs[OBS_TCP_POSE][expert], tau)
    return loss, {"muscle/loss": loss.item()}


def learner_loss(policy, batch: SegmentBatch, objective: LearnerObjective, signal: TeacherSignal,
                 step: int) -> tuple[Tensor, dict]:
    """The Learner's loss (Eye, Brain, Muscle, dual critic) on one SegmentBatch."""
    s = policy.encode(batch.obs)
    with torch.no_grad():  # s' only feeds the critics' targets: no backward through the Eye for it
        s_next = policy.encode(batch.next_obs)
    terms = [critic_loss(policy, batch, s, s_next, signal, step, objective.critic_weight),
             actor_loss(policy, batch, s, objective, step, signal)]
    if objective.fit_muscle:
        terms.append(muscle_loss(policy, batch, s))
    loss = sum(term for term, _ in terms)
    info = {k: v for _, term_info in terms for k, v in term_info.items()}
    return loss, info


def teacher_loss(policy, batch: SegmentBatch, rows: int | None = None,
                 extra_negatives: Tensor | None = None) -> tuple[Tensor, dict]:
    """The Teacher's InfoNCE (K structured negatives, plus `extra_negatives` (B, L, H, 10) when given)
    and FM losses on the expert segments of `batch`; `rows` keeps the first rows only (rows are i.i.d.)."""
    if batch.tau_shifted is None:
        raise ValueError("the Teacher's loss needs the time-shifted segments (tau_shifted)")
    n = len(batch) if rows is None else min(len(batch), rows)
    obs = {k: v[:n] for k, v in batch.obs.items()}
    features = policy.teacher.encoder(policy.teacher_obs_of(obs))
    loss, info = policy.teacher.loss_from_features(features, batch.tau[:n], batch.tau_shifted[:n],
                                                   None if extra_negatives is None else extra_negatives[:n])
    return loss, {f"teacher/{k}": v for k, v in info.items()}
