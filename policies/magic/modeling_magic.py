"""MagicPolicy: the LeRobot face of MAGIC. It wires the rooms of `lerobot_magic` together:

    observation --Eye--> s_t --Brain--> g_t --Muscle--> tau_t (16 SE(3) targets) --> pd_ee_pose actions
                                            Teacher(s_t, tau_t) --> R_T, v~_T
                  grad_g Q_task  vs  J^T v~_T  --coupling--> beta_t --> Q_shaped's reward R_env + beta_t R_T

`forward` is the offline objective that `lerobot-train --policy.type=magic` optimises (Teacher, Muscle,
Brain and both critics at once, the Teacher on its own faster step size); `select_action` runs
Eye -> Brain -> Muscle once per segment and serves the segment's steps from a queue.
"""

from __future__ import annotations

from collections import deque

import torch
from torch import Tensor

from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_magic.coupling import CouplingInputs, coupling_beta
from lerobot_magic.envs.maniskill import ACTION, OBS_ENV_STATE, OBS_STATE, OBS_TCP_POSE
from lerobot_magic.learner.brain import Brain
from lerobot_magic.learner.critics import DualCritic, segment_return, td_loss, td_target
from lerobot_magic.learner.eye import Eye
from lerobot_magic.learner.muscle import Muscle
from lerobot_magic.observation import feature_dim, observation_features
from lerobot_magic.segments import actions_to_segment, segment_to_actions, subgoal_of
from lerobot_magic.teacher.reward_field import Teacher, TeacherWeights

from .configuration_magic import MagicConfig

REWARD = "next.reward"


class MagicPolicy(PreTrainedPolicy):
    config_class = MagicConfig
    name = "magic"

    def __init__(self, config: MagicConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        config.resolve_observation_layout(dataset_meta, dataset_stats)
        self.config = config
        c = config
        obs_dim = feature_dim(self.env_state_layout, len(c.state_columns))
        self.register_buffer("workspace_centre", torch.tensor(c.workspace_centre, dtype=torch.float32), persistent=False)
        self.eye = Eye(
            c.eye_backbone, obs_dim, 0, c.camera_keys,
            c.feature_dim, c.hidden_dim,
            vc1_kwargs=dict(img_size=c.vc1_img_size, embed_dim=c.vc1_embed_dim, depth=c.vc1_depth,
                            num_heads=c.vc1_num_heads),
            vc1_weights=c.vc1_weights, vc1_freeze=c.vc1_freeze,
        )
        self.brain = Brain(c.feature_dim, c.hidden_dim, c.num_layers, c.brain_flow_steps, c.brain_prediction)
        self.muscle = Muscle(c.feature_dim, c.horizon, c.hidden_dim, c.num_layers, c.muscle_flow_steps, c.muscle_noise_std)
        self.critic = DualCritic(c.feature_dim, c.hidden_dim)
        self.teacher = Teacher(
            obs_dim, c.horizon, c.hidden_dim, c.teacher_state_dim, c.position_scale,
            TeacherWeights(c.lambda_ebm, c.lambda_fm, c.reward_clip, c.teacher_negatives), c.num_layers,
        )
        # Learner updates so far: drives the coupling's warm-up and is saved with the weights.
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        self.reset()

    # ------------------------------------------------------------------ LeRobot contract
    def get_optim_params(self) -> list[dict]:
        """Two timescales: the Teacher on alpha^T = teacher_lr, the Learner on alpha^L = optimizer_lr."""
        teacher = list(self.teacher.parameters())
        teacher_ids = {id(p) for p in teacher}
        learner = [p for p in self.parameters() if p.requires_grad and id(p) not in teacher_ids]
        return [{"params": learner}, {"params": teacher, "lr": self.config.teacher_lr}]

    def reset(self):
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)

    def update(self):
        """Called by lerobot-train after every optimizer step."""
        self.num_updates += 1
        self.critic.update_targets(self.config.target_tau)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, H, 7) pd_ee_pose targets for the next segment."""
        s = self.encode(batch)
        g = self.brain.sample(s)
        tau = self.muscle.sample(s, g, batch[OBS_TCP_POSE])
        return self.executed_actions(tau, batch[OBS_TCP_POSE])

    def executed_actions(self, tau: Tensor, tcp_pose: Tensor) -> Tensor:
        """Segment -> the pd_ee_pose targets the robot runs (gripper binarised when configured)."""
        actions = segment_to_actions(tau, tcp_pose, self.config.position_scale)
        if self.config.binarize_gripper:
            actions[..., 6] = torch.where(actions[..., 6] >= 0, 1.0, -1.0)
        return actions

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        if not self._action_queue:
            chunk = self.predict_action_chunk(batch)[:, : self.config.n_action_steps]
            self._action_queue.extend(chunk.transpose(0, 1))
        return self._action_queue.popleft()

    # ------------------------------------------------------------------ inputs
    @property
    def env_state_layout(self) -> list[tuple[str, str]]:
        return [tuple(e) for e in self.config.env_state_layout] if self.config.has_env_state else []

    def observation_features(self, obs: dict[str, Tensor]) -> Tensor:
        """The representation of lerobot_magic/observation.py: what the Eye (beside any cameras) and
        the Teacher read of a normalised observation batch."""
        c = self.config
        state = obs[OBS_STATE][..., c.state_columns]
        env_state = obs.get(OBS_ENV_STATE) if c.has_env_state else None
        return observation_features(state, obs[OBS_TCP_POSE], env_state, self.env_state_layout,
                                    self.workspace_centre.to(state.dtype), c.position_scale)

    def eye_inputs(self, obs: dict[str, Tensor]) -> tuple[Tensor, Tensor | None, dict[str, Tensor]]:
        return self.observation_features(obs), None, {k: obs[k] for k in self.config.camera_keys}

    def teacher_obs_of(self, obs: dict[str, Tensor]) -> Tensor:
        return self.observation_features(obs)

    def _at_time(self, batch: dict[str, Tensor], index: int) -> dict[str, Tensor]:
        keys = [OBS_STATE, OBS_TCP_POSE, *self.config.camera_keys]
        if self.config.has_env_state:
            keys.append(OBS_ENV_STATE)
        missing = [k for k in keys if k not in batch]
        if missing:
            raise KeyError(f"MAGIC batch lacks {missing}; it has {sorted(batch)}")
        return {k: batch[k][:, index] for k in keys}

    # ------------------------------------------------------------------ offline objective
    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        if reduction != "mean":
            # The InfoNCE and TD terms mix samples (in-batch negatives, shared targets), so a per-sample
            # loss for --sample_weighting would not mean what LeRobot assumes; say so instead of faking it.
            raise ValueError(f"MAGIC's forward supports reduction='mean' only (no --sample_weighting); got {reduction!r}")
        c = self.config
        H = c.horizon
        actions = batch[ACTION]
        if actions.ndim != 3 or actions.shape[1] < len(c.action_delta_indices):
            raise ValueError(f"{ACTION!r} must be (B, {len(c.action_delta_indices)}, 7): this segment, the next one "
                             f"and the time-shifted negative; got {tuple(actions.shape)}")
        obs_now, obs_next = self._at_time(batch, 0), self._at_time(batch, 1)
        tcp_now = obs_now[OBS_TCP_POSE]
        tau = actions_to_segment(actions[:, :H], tcp_now, c.position_scale)
        B = tau.shape[0]
        tau_shifted = actions_to_segment(actions[:, c.time_shift : c.time_shift + H], tcp_now, c.position_scale)
        g = subgoal_of(tau)

        both = {k: torch.cat([obs_now[k], obs_next[k]]) for k in obs_now}
        s_now, s_next = self.eye(*self.eye_inputs(both)).split(B)

        muscle_loss, muscle_info = self.muscle.loss(s_now, g, tcp_now, tau)
        brain_loss, brain_info = self.brain.loss(s_now, g)
        teacher_obs = self.teacher_obs_of(obs_now)
        s_teacher = self.teacher.encoder(teacher_obs)
        n_t = B if c.teacher_batch_size is None else min(B, c.teacher_batch_size)  # rows are i.i.d.: the first n_t
        teacher_loss, teacher_info = self.teacher.loss_from_features(s_teacher[:n_t], tau[:n_t], tau_shifted[:n_t])

        # Dual critic on segment transitions (s_t, g_t, sum_k gamma^k r_k, s_{t+H}, g_{t+H}); the Eye is
        # trained by the generative losses only (stop-gradient into the critics, as in DrQ-style
        # actor-critics). Offline the next subgoal is the demo's own (SARSA): the critics evaluate the
        # demonstrator on its own data and never query subgoals the data does not support.
        s_c, s_next_c = s_now.detach(), s_next.detach()
        reward_is_pad = batch.get(f"{REWARD}_is_pad")  # rewards after the episode's end count 0
        r_env = segment_return(batch[REWARD].reshape(B, -1)[:, :H], c.gamma,
                               None if reward_is_pad is None else reward_is_pad[:, :H])
        # An episode that ends inside the segment makes s_{t+H} padding. Recorded demos end on success,
        # so that end is a termination (no bootstrap).
        done = batch.get(f"{OBS_STATE}_is_pad", torch.zeros(B, 2, dtype=torch.bool, device=tau.device))[:, 1]
        with torch.no_grad():
            r_teacher = self.teacher.reward_from_features(s_teacher, tau)
            g_next = subgoal_of(actions_to_segment(actions[:, H : 2 * H], obs_next[OBS_TCP_POSE], c.position_scale))
            gamma_h = c.gamma**H
            target_task = td_target(r_env, done, self.critic.q_task_target(s_next_c, g_next), gamma_h)
        beta, coupling_info = self.coupling_weights(s_c, g, tcp_now, teacher_obs, r_teacher)
        with torch.no_grad():
            target_shaped = td_target(r_env + beta * r_teacher, done, self.critic.q_shaped_target(s_next_c, g_next), gamma_h)
        q_task = self.critic.q_task(s_c, g)
        q_shaped = self.critic.q_shaped(s_c, g)
        q_task_loss, q_shaped_loss = td_loss(q_task, target_task), td_loss(q_shaped, target_shaped)
        critic_loss = c.critic_weight * (q_task_loss + q_shaped_loss)

        loss = muscle_loss + brain_loss + teacher_loss + critic_loss
        info = {
            **{f"teacher/{k}": v for k, v in teacher_info.items()},
            **{f"muscle/{k}": v for k, v in muscle_info.items()},
            **{f"brain/{k}": v for k, v in brain_info.items()},
            "critic/q_task_loss": q_task_loss.item(),
            "critic/q_shaped_loss": q_shaped_loss.item(),
            "critic/q_task_mean": q_task.mean().item(),
            "critic/q_shaped_mean": q_shaped.mean().item(),
            "critic/teacher_reward_mean": r_teacher.mean().item(),
            **{f"coupling/{k}": v for k, v in coupling_info.items()},
        }
        return loss, info

    def encode(self, obs: dict[str, Tensor]) -> Tensor:
        """s_t = Eye(observation) for a normalised (B, ...) observation batch."""
        return self.eye(*self.eye_inputs(obs))

    def coupling_weights(self, s: Tensor, g: Tensor, tcp_pose: Tensor, teacher_obs: Tensor,
                         r_teacher: Tensor, step: int | None = None, direction_fn=None) -> tuple[Tensor, dict]:
        """beta_t per sample, from the configured coupling, at the Learner's (s, g).

        `step` is the Learner update count that drives the warm-up (offline: `num_updates`; the online
        game passes its own count, so the game warms up afresh). `direction_fn(tau) -> v~_T` replaces
        the learned Teacher's direction (the oracle Teacher, A4).
        """
        c = self.config
        step = int(self.num_updates.item()) if step is None else step
        if direction_fn is None:
            direction_fn = lambda tau: self.teacher.direction(teacher_obs, tau)  # noqa: E731
        inputs = CouplingInputs(teacher_reward=r_teacher, subgoal=g)
        if c.coupling in ("agreement", "advantage") and step >= c.warmup_steps:
            v_t, _ = self.muscle.pullback(s, g, tcp_pose, direction_fn, num_steps=c.coupling_flow_steps)
            inputs.teacher_direction = v_t
            inputs.grad_q_task = self.critic.task_value_gradient(s, g)
            inputs.q_task = lambda g_: self.critic.q_task(s, g_).min(0).values
        beta = coupling_beta(
            c.coupling, inputs, step=step, warmup_steps=c.warmup_steps, beta_0=c.beta_0,
            threshold=c.coupling_threshold, step_size=c.coupling_step_size, temperature=c.coupling_temperature,
            beta_fixed=c.beta_fixed,
        )
        return beta, {"beta_mean": beta.mean().item(), "beta_std": beta.std().item() if beta.numel() > 1 else 0.0}
