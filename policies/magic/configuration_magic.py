"""MagicConfig: every knob of the MAGIC Learner (Eye, Brain, Muscle, critics), Teacher and coupling."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamWConfig, OptimizerConfig

from lerobot_magic.augmentation import check_augmentation
from lerobot_magic.coupling import COUPLINGS
from lerobot_magic.envs.maniskill import ACTION, OBS_ENV_STATE, OBS_IMAGES_PREFIX, OBS_STATE, OBS_TCP_POSE, TASKS
from lerobot_magic.observation import RAW_WIDTH, layout_from_names
from lerobot_magic.segments import ACTION_DIM, CRITIC_GRADIENT_PARTS, tangent_parts_dim


@OptimizerConfig.register_subclass("magic_adamw")
@dataclass
class MagicAdamWConfig(AdamWConfig):
    """LeRobot's AdamW with torch's fused kernel (`fused=False`: torch's loop over the tensors): MAGIC steps
    about 60 parameter tensors, and the loop cost 10.6 ms of an offline update against 3.3 ms fused on these
    CPUs (DESIGN.md "What an update costs"). The arithmetic is AdamW's either way."""

    fused: bool = True  # AdamWConfig.build passes every field but grad_clip_norm to torch.optim.AdamW


@PreTrainedConfig.register_subclass("magic")
@dataclass
class MagicConfig(PreTrainedConfig):
    # --- segments ---
    horizon: int = 16  # H: env steps per trajectory segment tau (the Muscle's output length)
    n_action_steps: int = 8  # steps of each segment executed before re-planning (DESIGN.md: closed loop matters)
    position_scale: float = 0.1  # metres per unit of the segment encoding's relative positions
    binarize_gripper: bool = True  # send +-1 (open / closed), as the demos do; a half-open command drops the cube
    time_shift: int = 8  # offset of the time-shifted negative, in env steps (< horizon)

    # --- Eye ---
    eye_backbone: str = "state"  # "state" (MLP over proprio + object state), "cnn" or "vc1"
    feature_dim: int = 128  # s_t size
    use_env_state: bool = True  # feed observation.environment_state to the Eye when the dataset has it
    # The observation representation (lerobot_magic/observation.py). Resolved from the dataset when
    # the policy is built and saved with the config, so a checkpoint reads observations the same way.
    env_state_layout: list[list[str]] | None = None  # [key, kind] per entry of observation.environment_state
    state_columns: list[int] | None = None  # observation.state columns the Eye sees (default: no velocities)
    use_state_velocities: bool = False  # keep qvel_* columns; the BC probe did better without them
    # False: drop the x, y of absolute positions (hand, objects) from the representation, leaving what the
    # hand sees relative to the scene; pair with state_columns of the gripper only (issue 10's probe).
    absolute_xy: bool = True
    # Offline training turns each demo window about the vertical through its hand by a random yaw (uniform in
    # +-yaw_augmentation_max radians): "positions" turns positions only, "rigid" orientations too
    # (lerobot_magic/augmentation.py); needs absolute_xy=False. "none": the demos as recorded.
    yaw_augmentation: str = "none"
    yaw_augmentation_max: float = 3.141592653589793
    # Offline training mirrors each demo window, with probability 1/2, in the vertical plane through its hand (before
    # any yaw turn): the cube's yaw relative to the hand changes sign, so ten demos show twenty (augmentation.py;
    # exact for a mirror-symmetric gripper and objects); needs absolute_xy=False.
    mirror_augmentation: bool = False
    workspace_centre: list[float] | None = None  # mean TCP xyz of the training data (base frame, metres)
    vc1_weights: str | None = None  # local checkpoint path or Hub repo id for the "vc1" backbone
    vc1_freeze: bool = True  # keep the pretrained ViT frozen (VC-1's intended use)
    vc1_embed_dim: int = 768  # ViT-B/16 by default; tests build a tiny ViT of the same architecture
    vc1_depth: int = 12
    vc1_num_heads: int = 12
    vc1_img_size: int = 224

    # --- Brain and Muscle ---
    hidden_dim: int = 256  # width of every MLP
    num_layers: int = 3  # hidden layers of the velocity MLPs
    brain_flow_steps: int = 10  # Euler steps when sampling a subgoal
    # Which Brain picks subgoals when acting: "flow" (the ODE, behaviour cloning) or "one_step" (FQL's
    # mu(s, z), distilled from the flow offline and improved by Q_shaped in the game; learner/brain.py).
    brain_actor: str = "flow"
    subgoal_candidates: int = 1  # > 1: act with the best of this many Brain samples by Q_shaped
    brain_prediction: str = "data"  # what the Brain's MLP outputs: "data" (x_1, see DESIGN.md) or "velocity"
    muscle_flow_steps: int = 10  # Euler steps when sampling a segment (also the VJP's unroll length)
    muscle_noise_std: float = 0.1  # source noise of the Muscle's residual flow (segment units)
    # Muscle Euler steps the coupling's VJP differentiates (None: muscle_flow_steps). 1: the data-predicting Muscle's
    # one-pass prediction of the segment, whose pulled-back direction has cosine 0.999 (median) with the 10-step
    # unroll's at a trained checkpoint (docs/results/coupling_vjp.json) at a tenth of the cost. Offline only: the
    # game differentiates the whole unroll unless told (GameConfig.coupling_flow_steps).
    coupling_flow_steps: int | None = 1
    # offline: rows of each batch the one-step policy's distillation integrates the flow's ODE for (None: all): its
    # target costs brain_flow_steps passes of the Brain's MLP, 1.0 GFLOP per update at all 256 rows.
    distill_batch_size: int | None = 64

    # --- dual critic ---
    gamma: float = 0.99  # per env step; a segment bootstraps with gamma ** horizon
    target_tau: float = 0.005  # Polyak rate of the target critics
    critic_weight: float = 1.0  # weight of the TD losses in the summed offline loss

    # --- Teacher ---
    lambda_ebm: float = 1.0
    lambda_fm: float = 1.0
    reward_clip: float = 5.0  # R_max of Proposition 1
    teacher_negatives: str = "structured"  # "structured" (K=4 kinds) or "naive" (ablation A7)
    # Where on its probability path the FM head's velocity is read as the direction v~_T (t in (0, 1)): late
    # (0.9) is sharp near the demos and extrapolates badly at the Learner's off-demo segments; 0.3 pointed at
    # the expert's plan better on the Learner's own states (DESIGN.md "The Teacher's direction").
    teacher_direction_time: float = 0.3
    teacher_state_dim: int = 128
    # offline: rows of each batch the Teacher's losses use (None: all). 64 of 256: the Teacher's InfoNCE (five
    # segments per row) and FM losses, forward and backward, were 2.1 of an update's 8.5 GFLOP at all rows
    # (DESIGN.md "What an update costs").
    teacher_batch_size: int | None = 64

    # --- coupling ---
    coupling: str = "agreement"  # one of lerobot_magic.coupling.COUPLINGS
    beta_0: float = 0.5  # beta during warm-up
    warmup_steps: int = 1000  # N_warm, in Learner updates
    # agreement: cosines below this count as no agreement. None: 1/sqrt(d), the std of the cosine between
    # unrelated directions in the d-D part of the subgoal tangent the cosine is taken in (1/sqrt(7) = 0.378 for the
    # whole chart); 0 is Eq. 2 as printed, whose beta is 0.156 on average for a Teacher unrelated to Q_task
    # (DESIGN.md, "Coupling").
    coupling_margin: float | None = None
    # The parts of the subgoal's tangent (segments.CRITIC_GRADIENT_PARTS) grad_g Q_task is read in, by the agreement
    # coupling's cosine and the game's fql actor: "all", or "translation_gripper" (rotation follows the flow alone).
    critic_gradient_parts: str = "all"
    coupling_threshold: float = 0.0  # A5: trust when R_T > this
    coupling_step_size: float = 0.1  # A6: subgoal step along v_T when measuring the advantage
    coupling_temperature: float = 0.1  # A6: sigmoid temperature of the advantage
    beta_fixed: float = 1.0  # "fixed" coupling value
    # outcome: beta = max(0, 2 P - 1) instead of P = P(steered episodes succeed more often): zero while the trial's
    # arms are even, so an untested Teacher does not steer the actor at half weight (pair with beta_0 = 0).
    outcome_sceptical: bool = False

    # --- optimisation (two timescales: the Teacher is the fast player, see DESIGN.md) ---
    optimizer_lr: float = 3e-4  # Learner step size alpha^L
    teacher_lr: float = 1e-3  # Teacher step size alpha^T (> alpha^L)
    optimizer_weight_decay: float = 1e-6
    optimizer_grad_clip_norm: float = 100.0  # global norm; loose because TD errors are large early

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            # Images reach the Eye in [0, 1]; each backbone normalises its own way (VC-1: ImageNet).
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            # SE(3) targets keep their geometry; the segment encoding scales them (segments.py).
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self):
        super().__post_init__()
        if self.horizon < 2:
            raise ValueError(f"horizon must be >= 2; got {self.horizon}")
        if not 1 <= self.n_action_steps <= self.horizon:
            raise ValueError(f"n_action_steps must be in [1, horizon={self.horizon}]; got {self.n_action_steps}")
        if not 0 < self.time_shift < self.horizon:
            raise ValueError(f"time_shift must be in (0, horizon={self.horizon}); got {self.time_shift}")
        if self.brain_actor not in ("flow", "one_step"):
            raise ValueError(f"brain_actor must be 'flow' or 'one_step'; got {self.brain_actor!r}")
        if not 0.0 < self.teacher_direction_time < 1.0:
            raise ValueError(f"teacher_direction_time must be in (0, 1); got {self.teacher_direction_time}")
        if self.coupling_margin is not None and not 0.0 <= self.coupling_margin < 1.0:
            raise ValueError(f"coupling_margin must be None or in [0, 1); got {self.coupling_margin}")
        check_augmentation(self.yaw_augmentation, self.yaw_augmentation_max, self.absolute_xy, self.mirror_augmentation)
        if self.critic_gradient_parts not in CRITIC_GRADIENT_PARTS:
            raise ValueError(f"critic_gradient_parts must be one of {sorted(CRITIC_GRADIENT_PARTS)}; "
                             f"got {self.critic_gradient_parts!r}")
        if self.subgoal_candidates < 1:
            raise ValueError(f"subgoal_candidates must be >= 1; got {self.subgoal_candidates}")
        if self.eye_backbone not in ("state", "cnn", "vc1"):
            raise ValueError(f"eye_backbone must be 'state', 'cnn' or 'vc1'; got {self.eye_backbone!r}")
        if self.coupling not in COUPLINGS:
            raise ValueError(f"coupling must be one of {sorted(COUPLINGS)}; got {self.coupling!r}")
        if self.teacher_negatives not in ("structured", "naive"):
            raise ValueError(f"teacher_negatives must be 'structured' or 'naive'; got {self.teacher_negatives!r}")
        if not 0.0 <= self.beta_0 <= 1.0:
            raise ValueError(f"beta_0 must be in [0, 1]; got {self.beta_0}")
        if self.teacher_batch_size is not None and self.teacher_batch_size < 2:
            raise ValueError(f"teacher_batch_size must be >= 2 (InfoNCE needs other rows) or None; got {self.teacher_batch_size}")
        if self.distill_batch_size is not None and self.distill_batch_size < 1:
            raise ValueError(f"distill_batch_size must be >= 1 or None; got {self.distill_batch_size}")
        if self.coupling_flow_steps is not None and self.coupling_flow_steps < 1:
            raise ValueError(f"coupling_flow_steps must be >= 1 or None; got {self.coupling_flow_steps}")
        if self.position_scale <= 0:
            raise ValueError(f"position_scale must be > 0; got {self.position_scale}")

    # --- what lerobot-train loads per sample ---
    @property
    def agreement_margin(self) -> float:
        """The agreement coupling's margin: as set, or the spread of a random cosine in the parts it reads."""
        if self.coupling_margin is not None:
            return self.coupling_margin
        return tangent_parts_dim(self.critic_gradient_parts) ** -0.5

    @property
    def observation_delta_indices(self) -> list[int]:
        # s_t and the state of the next decision: one decision-level transition for the critics
        return [0, self.n_action_steps]

    @property
    def action_delta_indices(self) -> list[int]:
        # tau, the next segment (the critics' next subgoal) and, within them, the time-shifted negative
        return list(range(2 * self.horizon))

    @property
    def reward_delta_indices(self) -> list[int]:
        return list(range(self.n_action_steps))  # the rewards collected until the next decision

    def get_optimizer_preset(self) -> MagicAdamWConfig:
        return MagicAdamWConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay,
                           grad_clip_norm=self.optimizer_grad_clip_norm)

    def get_scheduler_preset(self):
        return None

    @property
    def camera_keys(self) -> list[str]:
        return sorted(k for k in self.input_features if k.startswith(OBS_IMAGES_PREFIX))

    def validate_features(self) -> None:
        """MAGIC reasons about end-effector poses: say exactly which feature is missing."""
        if ACTION not in self.output_features:
            raise ValueError(f"MAGIC needs the output feature {ACTION!r}; got {sorted(self.output_features)}")
        if self.output_features[ACTION].shape != (ACTION_DIM,):
            raise ValueError(
                f"{ACTION!r} must be pd_ee_pose targets of shape ({ACTION_DIM},) (xyz, Euler XYZ, gripper); "
                f"got {self.output_features[ACTION].shape}. A dataset of joint-position actions (LeRobot's "
                f"SO-101 recordings, '<motor>.pos') must first be turned into end-effector targets by forward "
                f"kinematics: magic-convert so101 --root=<recording> --output=<new dataset>"
            )
        required = {
            OBS_STATE: "proprioception",
            OBS_TCP_POSE: "TCP pose in the robot base frame, xyz + quaternion wxyz (7)",
        }
        for key, what in required.items():
            if key not in self.input_features:
                raise ValueError(
                    f"MAGIC needs the input feature {key!r} ({what}); the dataset has "
                    f"{sorted(self.input_features)}. Record it with magic-collect or convert it with magic-convert."
                )
        if self.input_features[OBS_TCP_POSE].shape != (7,):
            raise ValueError(f"{OBS_TCP_POSE} must have shape (7,); got {self.input_features[OBS_TCP_POSE].shape}")
        if self.eye_backbone != "state" and not self.camera_keys:
            raise ValueError(f"eye_backbone={self.eye_backbone!r} needs camera features observation.images.*; "
                             f"the dataset has {sorted(self.input_features)}")
        if (self.yaw_augmentation != "none" or self.mirror_augmentation) and self.eye_backbone != "state":
            raise ValueError(f"yaw_augmentation={self.yaw_augmentation!r} / mirror_augmentation="
                             f"{self.mirror_augmentation} move states and commands, not images: it needs "
                             f"eye_backbone='state'; got {self.eye_backbone!r}")
        for key, ft in self.input_features.items():
            if ft.type is FeatureType.VISUAL and len(ft.shape) != 3:
                raise ValueError(f"camera feature {key!r} must be (C, H, W); got {ft.shape}")

    @property
    def has_env_state(self) -> bool:
        return self.use_env_state and OBS_ENV_STATE in self.input_features

    def resolve_observation_layout(self, dataset_meta=None, dataset_stats=None) -> None:
        """Fill env_state_layout, state_columns and workspace_centre from the dataset (when unset).

        The layout is the TaskSpec whose task string or column names match the dataset, else it is
        read off the column names (lerobot_magic.observation.layout_from_names).
        """
        features = getattr(dataset_meta, "features", None) or {}
        if self.has_env_state and self.env_state_layout is None:
            names = list((features.get(OBS_ENV_STATE) or {}).get("names") or [])
            tasks = set(getattr(getattr(dataset_meta, "tasks", None), "index", []))
            spec = next((t for t in TASKS.values() if t.description in tasks and t.env_state_names == names), None)
            spec = spec or next((t for t in TASKS.values() if t.env_state_names == names), None)
            if spec is not None:
                self.env_state_layout = [list(e) for e in spec.env_state]
            elif names:
                self.env_state_layout = [list(e) for e in layout_from_names(names)]
            else:
                raise ValueError(f"{OBS_ENV_STATE!r} has no column names in the dataset's meta/info.json, so "
                                 f"MAGIC cannot tell poses from positions; set --policy.env_state_layout")
        if self.has_env_state:
            unknown = [kind for _, kind in self.env_state_layout if kind not in RAW_WIDTH]
            if unknown:
                raise ValueError(f"env_state_layout kinds must be among {sorted(RAW_WIDTH)}; got {unknown}")
            width = sum(RAW_WIDTH[kind] for _, kind in self.env_state_layout)
            if width != self.input_features[OBS_ENV_STATE].shape[0]:
                raise ValueError(f"env_state_layout {self.env_state_layout} describes {width} columns; "
                                 f"{OBS_ENV_STATE} has {self.input_features[OBS_ENV_STATE].shape[0]}")
        if self.state_columns is None:
            names = list((features.get(OBS_STATE) or {}).get("names") or [])
            dim = self.input_features[OBS_STATE].shape[0]
            keep = [i for i, n in enumerate(names) if self.use_state_velocities or not _is_velocity(n)]
            self.state_columns = keep if names and keep else list(range(dim))
        if self.workspace_centre is None:
            stats = (dataset_stats or getattr(dataset_meta, "stats", None) or {}).get(OBS_TCP_POSE, {})
            mean = stats.get("mean")
            self.workspace_centre = [float(v) for v in mean[:3]] if mean is not None else [0.0, 0.0, 0.0]


def _is_velocity(name: str) -> bool:
    return name.startswith("qvel") or name.endswith(".vel")
