"""MagicPolicy: the LeRobot face of MAGIC. It wires the rooms of `lerobot_magic` together:

    observation --Eye--> s_t --Brain--> g_t --Muscle--> tau_t (16 SE(3) targets) --> pd_ee_pose actions
                                            Teacher(s_t, tau_t) --> R_T, v~_T
                  grad_g Q_task  vs  J^T v~_T  --coupling--> beta_t --> Q_shaped's reward R_env + beta_t R_T

`forward` is the Learner's objective (learner/objective.py, shared with the online game) on a LeRobot
batch of demos plus the Teacher's loss, what `lerobot-train --policy.type=magic` and `magic-train`
optimise (the Teacher on its own faster step size); `select_action` runs Eye -> Brain -> Muscle once
per segment and serves its first n_action_steps from a queue.
"""

from __future__ import annotations

from collections import deque

import torch
from torch import Tensor, nn

from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_magic.augmentation import mirror_batch, random_angles, random_mirrors, turn_batch
from lerobot_magic.envs.maniskill import ACTION, OBS_ENV_STATE, OBS_STATE, OBS_TCP_POSE
from lerobot_magic.learner.brain import Brain
from lerobot_magic.learner.critics import DualCritic
from lerobot_magic.learner.eye import Eye
from lerobot_magic.learner.muscle import Muscle
from lerobot_magic.learner.objective import LearnerObjective, SegmentBatch, learner_loss, teacher_loss
from lerobot_magic.observation import feature_dim, observation_features
from lerobot_magic.segments import canonical_subgoal, segment_to_actions
from lerobot_magic.teacher.reward_field import Teacher, TeacherWeights
from lerobot_magic.teacher.signal import LearnedTeacher

from .configuration_magic import MagicConfig

class MagicPolicy(PreTrainedPolicy):
    config_class = MagicConfig
    name = "magic"

    def __init__(self, config: MagicConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        config.resolve_observation_layout(dataset_meta, dataset_stats)
        self.config = config
        c = config
        obs_dim = feature_dim(self.env_state_layout, len(c.state_columns), c.absolute_xy)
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
            teacher_weights(c), c.num_layers,
        )
        # Learner updates so far: drives the coupling's warm-up and is saved with the weights.
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        # The outcome coupling's beta, measured by the game's A/B of episodes (coupling.OutcomeTrial); None where no
        # episode has been measured (offline), which that coupling reads as beta_0.
        self.outcome_beta: float | None = None
        self.reset()

    # ------------------------------------------------------------------ LeRobot contract
    def get_optim_params(self) -> list[dict]:
        """Two timescales: the Teacher on alpha^T = teacher_lr, the Learner on alpha^L = optimizer_lr."""
        return [{"params": self.learner_parameters()},
                {"params": list(self.teacher.parameters()), "lr": self.config.teacher_lr}]

    def learner_parameters(self) -> list[nn.Parameter]:
        """Eye, Brain, Muscle and critics: every trainable parameter that is not the Teacher's."""
        teacher_ids = {id(p) for p in self.teacher.parameters()}
        return [p for p in self.parameters() if p.requires_grad and id(p) not in teacher_ids]

    # Config fields that shape the weights: a config a run switches to must keep them.
    ARCHITECTURE = ("horizon", "eye_backbone", "feature_dim", "hidden_dim", "num_layers", "teacher_state_dim",
                    "env_state_layout", "state_columns", "input_features", "output_features")

    def use_config(self, config: MagicConfig) -> None:
        """Train on from here with `config` (a preset's coupling, Teacher heads, warm-up, ...); the
        Teacher's head weights follow it. Refuses a config that would need other weights."""
        changed = [k for k in self.ARCHITECTURE if getattr(config, k) != getattr(self.config, k)]
        if changed:
            raise ValueError(f"use_config cannot change the architecture; {changed} differ from the checkpoint's")
        self.config = config
        self.teacher.weights = teacher_weights(config)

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
        g = self.choose_subgoal(s)
        tau = self.muscle.sample(s, g, batch[OBS_TCP_POSE])
        return self.executed_actions(tau, batch[OBS_TCP_POSE])

    def choose_subgoal(self, s: Tensor) -> Tensor:
        """g_t at s_t from the acting Brain (`brain_actor`: the flow's ODE, or the one-step policy the
        game improves), canonical as the robot executes it (segments.canonical_subgoal); with
        `subgoal_candidates` n > 1, the best of n samples by Q_shaped."""
        n = self.config.subgoal_candidates
        s_rep = s.repeat_interleave(n, 0) if n > 1 else s
        g = canonical_subgoal(self.brain.act(s_rep) if self.config.brain_actor == "one_step" else self.brain.sample(s_rep))
        if n == 1:
            return g
        # Best of n by Q_shaped (the Learner's objective): stays on the Brain's support, uses the critic.
        q = self.critic.q_shaped(s_rep, g).mean(0).view(-1, n)
        return g.view(-1, n, g.shape[-1])[torch.arange(s.shape[0], device=s.device), q.argmax(1)]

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
                                    self.workspace_centre.to(state.dtype), c.position_scale, c.absolute_xy)

    def eye_inputs(self, obs: dict[str, Tensor]) -> tuple[Tensor, Tensor | None, dict[str, Tensor]]:
        return self.observation_features(obs), None, {k: obs[k] for k in self.config.camera_keys}

    def teacher_obs_of(self, obs: dict[str, Tensor]) -> Tensor:
        return self.observation_features(obs)

    @property
    def obs_keys(self) -> list[str]:
        """The observation features the policy reads (the batch keys of SegmentBatch.obs)."""
        keys = [OBS_STATE, OBS_TCP_POSE, *self.config.camera_keys]
        return [*keys, OBS_ENV_STATE] if self.config.has_env_state else keys

    @property
    def offline_objective(self) -> LearnerObjective:
        return LearnerObjective(actor="bc", fit_muscle=True, critic_weight=self.config.critic_weight,
                                distill_rows=self.config.distill_batch_size)

    # ------------------------------------------------------------------ offline objective
    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """The Learner's objective (learner/objective.py) on a LeRobot batch of demos, plus the Teacher's
        loss on the same rows; get_optim_params gives the Teacher its own (faster) step size."""
        if reduction != "mean":
            # The InfoNCE and TD terms mix samples (in-batch negatives, shared targets), so a per-sample
            # loss for --sample_weighting would not mean what LeRobot assumes; say so instead of faking it.
            raise ValueError(f"MAGIC's forward supports reduction='mean' only (no --sample_weighting); got {reduction!r}")
        c = self.config
        if self.training and c.mirror_augmentation:  # a fresh coin per row and step, before the turn (augmentation.py)
            batch = mirror_batch(batch, self.env_state_layout, random_mirrors(batch[ACTION].shape[0], batch[ACTION].device))
        if self.training and c.yaw_augmentation != "none":  # a fresh turn per row and step (augmentation.py)
            angle = random_angles(batch[ACTION].shape[0], c.yaw_augmentation_max, batch[ACTION].device)
            batch = turn_batch(batch, self.env_state_layout, angle, c.yaw_augmentation)
        segments = SegmentBatch.from_lerobot(batch, self.obs_keys, c.horizon, c.time_shift, c.gamma, c.position_scale,
                                             c.n_action_steps)
        loss, info = learner_loss(self, segments, self.offline_objective, LearnedTeacher(self.teacher),
                                  step=int(self.num_updates.item()))
        t_loss, t_info = teacher_loss(self, segments, rows=c.teacher_batch_size)
        return loss + t_loss, {**t_info, **info}

    def encode(self, obs: dict[str, Tensor]) -> Tensor:
        """s_t = Eye(observation) for a normalised (B, ...) observation batch."""
        return self.eye(*self.eye_inputs(obs))


def teacher_weights(config: MagicConfig) -> TeacherWeights:
    """The Teacher's loss and reward weights of a config (lambda_EBM, lambda_FM, R_max, negatives, direction time)."""
    return TeacherWeights(config.lambda_ebm, config.lambda_fm, config.reward_clip, config.teacher_negatives,
                          direction_time=config.teacher_direction_time)
