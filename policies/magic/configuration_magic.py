"""MagicConfig: every knob of the MAGIC Learner (Eye, Brain, Muscle, critics), Teacher and coupling."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamWConfig

from lerobot_magic.coupling import COUPLINGS
from lerobot_magic.envs.maniskill import ACTION, OBS_ENV_STATE, OBS_IMAGES_PREFIX, OBS_STATE, OBS_TCP_POSE
from lerobot_magic.segments import ACTION_DIM


@PreTrainedConfig.register_subclass("magic")
@dataclass
class MagicConfig(PreTrainedConfig):
    # --- segments ---
    horizon: int = 16  # H: env steps per trajectory segment tau (the Muscle's output length)
    n_action_steps: int = 16  # steps of each segment executed before the Brain picks a new subgoal
    position_scale: float = 0.1  # metres per unit of the segment encoding's relative positions
    binarize_gripper: bool = True  # send +-1 (open / closed), as the demos do; a half-open command drops the cube
    time_shift: int = 8  # offset of the time-shifted negative, in env steps (< horizon)

    # --- Eye ---
    eye_backbone: str = "state"  # "state" (MLP over proprio + object state), "cnn" or "vc1"
    feature_dim: int = 128  # s_t size
    use_env_state: bool = True  # feed observation.environment_state to the Eye when the dataset has it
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
    brain_prediction: str = "data"  # what the Brain's MLP outputs: "data" (x_1, see DESIGN.md) or "velocity"
    muscle_flow_steps: int = 10  # Euler steps when sampling a segment (also the VJP's unroll length)
    muscle_noise_std: float = 0.1  # source noise of the Muscle's residual flow (segment units)

    # --- dual critic ---
    gamma: float = 0.99  # per env step; a segment bootstraps with gamma ** horizon
    target_tau: float = 0.005  # Polyak rate of the target critics
    critic_weight: float = 1.0  # weight of the TD losses in the summed offline loss

    # --- Teacher ---
    lambda_ebm: float = 1.0
    lambda_fm: float = 1.0
    reward_clip: float = 5.0  # R_max of Proposition 1
    teacher_negatives: str = "structured"  # "structured" (K=4 kinds) or "naive" (ablation A7)
    teacher_state_dim: int = 128

    # --- coupling ---
    coupling: str = "agreement"  # one of lerobot_magic.coupling.COUPLINGS
    beta_0: float = 0.5  # beta during warm-up
    warmup_steps: int = 1000  # N_warm, in Learner updates
    coupling_threshold: float = 0.0  # A5: trust when R_T > this
    coupling_step_size: float = 0.1  # A6: subgoal step along v_T when measuring the advantage
    coupling_temperature: float = 0.1  # A6: sigmoid temperature of the advantage
    beta_fixed: float = 1.0  # "fixed" coupling value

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
        if self.eye_backbone not in ("state", "cnn", "vc1"):
            raise ValueError(f"eye_backbone must be 'state', 'cnn' or 'vc1'; got {self.eye_backbone!r}")
        if self.coupling not in COUPLINGS:
            raise ValueError(f"coupling must be one of {sorted(COUPLINGS)}; got {self.coupling!r}")
        if self.teacher_negatives not in ("structured", "naive"):
            raise ValueError(f"teacher_negatives must be 'structured' or 'naive'; got {self.teacher_negatives!r}")
        if not 0.0 <= self.beta_0 <= 1.0:
            raise ValueError(f"beta_0 must be in [0, 1]; got {self.beta_0}")
        if self.position_scale <= 0:
            raise ValueError(f"position_scale must be > 0; got {self.position_scale}")

    # --- what lerobot-train loads per sample ---
    @property
    def observation_delta_indices(self) -> list[int]:
        return [0, self.horizon]  # s_t and s_{t+H}: one segment-level transition for the critics

    @property
    def action_delta_indices(self) -> list[int]:
        # tau, the next segment (the critics' next subgoal) and, within them, the time-shifted negative
        return list(range(2 * self.horizon))

    @property
    def reward_delta_indices(self) -> list[int]:
        return list(range(self.horizon))  # the H rewards collected while tau executes

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay,
                           grad_clip_norm=self.optimizer_grad_clip_norm)

    def get_scheduler_preset(self):
        return None

    @property
    def camera_keys(self) -> list[str]:
        return sorted(k for k in self.input_features if k.startswith(OBS_IMAGES_PREFIX))

    def validate_features(self) -> None:
        """MAGIC reasons about end-effector poses: say exactly which feature is missing."""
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
        if ACTION not in self.output_features:
            raise ValueError(f"MAGIC needs the output feature {ACTION!r}; got {sorted(self.output_features)}")
        if self.output_features[ACTION].shape != (ACTION_DIM,):
            raise ValueError(
                f"{ACTION!r} must be pd_ee_pose targets of shape ({ACTION_DIM},) (xyz, Euler XYZ, gripper); "
                f"got {self.output_features[ACTION].shape}"
            )
        if self.eye_backbone != "state" and not self.camera_keys:
            raise ValueError(f"eye_backbone={self.eye_backbone!r} needs camera features observation.images.*; "
                             f"the dataset has {sorted(self.input_features)}")
        for key, ft in self.input_features.items():
            if ft.type is FeatureType.VISUAL and len(ft.shape) != 3:
                raise ValueError(f"camera feature {key!r} must be (C, H, W); got {ft.shape}")

    @property
    def has_env_state(self) -> bool:
        return self.use_env_state and OBS_ENV_STATE in self.input_features
