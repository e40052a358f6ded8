"""`magic-finetune`'s configuration (draccus, like LeRobot's scripts): every knob of the online game."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs.default import WandBConfig
from lerobot.robots.config import RobotConfig
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_magic.data.shipped import missing_dataset_hint, shipped_dataset
from lerobot_magic.game.segment_env import REWARD_MODES
from lerobot_magic.learner.objective import ACTORS  # FQL on Q_shaped, ISFM, or BC on D_E (A9, A10)
from lerobot_magic.robots.so101.arm import SO101Safety
from lerobot_magic.segments import CRITIC_GRADIENT_PARTS
from lerobot_magic.teacher.signal import TEACHER_SIGNALS as TEACHERS  # learned, scripted expert (A4), none
QUERIES = ("none", "random", "thrifty", "dagger")  # when the scripted expert is asked (see interventions.py)
SUCCESS_JOINS = ("off", "frames", "decisions")  # how the game's own successful episodes join D_E
ONLINE_ROWS = ("decisions", "frames")  # which steps of the game's own episodes start online-buffer rows
GRAD_CLIPS = ("joint", "per_module")  # what grad_clip_norm bounds: one norm over the Learner, or one per module
RERUN_MODES = ("spawn", "save", "off")
OUTCOME_ALLOCATIONS = ("alternate", "thompson")  # how the outcome coupling's A/B gives episodes their arm
SIM_ARM = "so100_sim"  # --env.robot: ManiSkill's SO-100 behind the SO-101 follower's interface (robots/so101/sim.py)


@dataclass
class PolicySource:
    path: str | None = None  # offline checkpoint folder (.../pretrained_model) or Hub repo id; None = from scratch
    # From scratch only (a checkpoint carries its own architecture):
    hidden_dim: int = 256
    feature_dim: int = 128
    num_layers: int = 3
    teacher_state_dim: int = 128
    brain_flow_steps: int = 10
    muscle_flow_steps: int = 10
    device: str = "cpu"


@dataclass
class GameEnvConfig:
    task: str = "PickCube-v1"
    obs_type: str = "state"  # "state" or "rgb"; must match the policy's input features
    # R_env (game/segment_env.py::REWARD_MODES): "sparse" (success), "normalized_dense" (ManiSkill's shaped reward),
    # "dense_potential" (success + potential-based shaping by it). The demo rows carry the same reward: the dense
    # modes read the dataset's next.dense_reward, which magic-collect records.
    reward: str = "sparse"
    num_envs: int = 1  # sub-scenes of one env: 1 on physx_cpu, hundreds on physx_cuda
    num_workers: int = 1  # physx_cpu only: envs in this many worker processes, stepped in parallel
    # physx_cpu: the env steps in its worker process while this process runs the segment's Learner and Teacher
    # updates (one core on the sim, the rest on the math); those updates then see the replay without the segment
    # in flight, a lag of one segment (DESIGN.md "The game's two cores"). False: sim and updates take turns here.
    # LIBERO and arms always play in this process.
    overlap_sim: bool = True
    sim_backend: str = "cpu"  # "cpu" or "gpu"
    max_episode_steps: int | None = None  # default: the task's budget (envs/maniskill.py::TASKS)
    # An arm instead of a ManiSkill task (robots/online.py): "so100_sim" (the simulated SO-100 with a scripted
    # person at the leader arm), or the name of an arm the caller passes as Game(env=...). `task` is then free
    # text; takeovers are the person's (LeRobot's is_intervention events).
    robot: str | None = None
    # A real arm (--robot.type=... on GameConfig): its control rate, and the time a person gets to put the
    # scene back between episodes (lerobot-record's reset phase).
    hz: float = 30.0
    reset_time_s: float = 15.0


@dataclass
class GameConfig:
    policy: PolicySource = field(default_factory=PolicySource)
    env: GameEnvConfig = field(default_factory=GameEnvConfig)
    # The game on a real arm, with LeRobot's configs as lerobot-record takes them (robots/online.py::arm_game):
    # --robot.type=so101_follower|so100_follower|ur3e ..., --teleop.type=so101_leader|keyboard_ee|gamepad ... (the
    # person's takeovers), --events.type=keyboard ... when the teleoperator reports no events (a leader arm).
    robot: RobotConfig | None = None
    teleop: TeleoperatorConfig | None = None
    events: TeleoperatorConfig | None = None
    safety: SO101Safety = field(default_factory=SO101Safety)  # an SO-101's IK target limits (a UR3e has its own)
    dataset_root: Path = field(default_factory=shipped_dataset)  # expert demos: D_E and the demo replay
    dataset_repo_id: str = "local/pickcube_state"
    num_demos: int | None = None  # D_E = the first N episodes of the dataset (None: all), as magic-train's flag
    output_dir: Path = Path("outputs/finetune")
    resume: bool = False  # continue from output_dir/checkpoints/last
    preset: str = "A0"  # one of lerobot_magic.game.presets.PRESETS, or "custom" to use the fields below as given
    seed: int = 0
    env_seed: int = 100_000  # online episodes use seeds env_seed, env_seed + 1, ... (demos use 0..)

    # --- the clock ---
    env_steps: int = 20_000  # total env steps (all sub-envs) of the run
    learning_starts: int = 256  # env steps of online data before the first update
    updates_per_segment: int = 2  # Learner updates per decision (per sub-env)
    # Extra TD updates of Q_task alone per decision (per sub-env), after the joint ones: the task critic fits its
    # data more often than the actor moves (RLPD's high update ratio, TD3's delayed actor), without the cost of
    # the coupling's VJP; Q_task is the agreement coupling's reference and A1's actor signal (DESIGN.md).
    task_critic_updates: int = 0
    # A time-out ends the value (False) or bootstraps (True). False: Q_task estimates success within the
    # task's step budget, which evaluation counts; failing episodes then teach the critic at once instead
    # of through a long chain of bootstraps from an optimistic offline critic (DESIGN.md).
    timeout_bootstraps: bool = False

    # --- Learner ---
    batch_size: int = 128
    demo_fraction: float = 0.5  # share of each Learner batch drawn from D_E (the rest from the online buffer)
    learner_lr: float = 3e-4  # alpha^L_0
    learner_kappa: float = 0.9  # alpha^L_n = alpha^L_0 / (1 + n / schedule_n0)^learner_kappa
    subgoal_candidates: int = 1  # act with the best of this many Brain samples by Q_shaped (1: the sample itself)
    # Exploration, as DDPG / TD3 explore: the acting subgoal's translation gets Gaussian noise of this std (metres)
    # in the online episodes (never in evaluation), and the row stores the subgoal that ran. Without it every online
    # row holds one subgoal per state, close to the policy's, and grad_g Q_task is not constrained by data (DESIGN.md).
    explore_noise: float = 0.0
    # The outcome coupling's A/B (policy coupling "outcome", DESIGN.md "An outcome coupling"): every other episode of a
    # sub-env acts with the subgoal's position moved this far (metres) along the translation of the Teacher's direction
    # pulled back at it; beta = P(those episodes succeed more often than the others). Evaluation never steers. 4 cm told
    # a 200-demo Teacher from an adversarial one on PickCube where 2 cm did not (seed 0's probe, DESIGN.md).
    outcome_step: float = 0.04
    # How the A/B gives a sub-env's next episode an arm: "alternate" (both arms the same number of episodes and the
    # same stretches of a game in which the Learner changes) or "thompson" (steered with probability P(p_steered >
    # p_plain), one draw from each arm's posterior: a Teacher the trial finds worse steers ever fewer training
    # episodes, whose data the Learner then learns from; DESIGN.md "Thompson allocation").
    outcome_allocation: str = "alternate"
    # fql actor: pull of the one-step policy towards the flow Brain (FQL's alpha). 300 is FQL's value for OGBench's
    # cube tasks; at 10 (its locomotion value, the default before 2026-12-22) the actor climbed the critic's errors
    # and make demo's games fell from 85 % to 5-45 % by 5k env steps (DESIGN.md "The distillation pull on PickCube").
    distill_weight: float = 300.0
    actor_q: str = "mean"  # fql actor: climb the twin heads' "mean" (FQL's default) or their "min" (pessimistic)
    # fql actor: weight of the Teacher's direction v_T (pulled back to the subgoal, gated by beta_t) in the one-step
    # policy's update; 0: the Teacher acts only through the reward Q_shaped learns (the paper as printed)
    teacher_direction_weight: float = 0.0
    # The parts of the subgoal grad_g Q_task is read in, by the agreement coupling's cosine and the fql actor's -Q
    # step (segments.CRITIC_GRADIENT_PARTS: "all", "translation_gripper"); None keeps the checkpoint's own. Changing
    # it resets the coupling's margin to the new part's own random-cosine spread 1/sqrt(d) (DESIGN.md).
    critic_gradient_parts: str | None = None
    # Muscle Euler steps the game's coupling VJP differentiates (null: the Muscle's whole unroll, the game's default
    # before 2026-12-22). One pass, as offline: after the coupling's warm-up the unroll's VJP was the game's largest
    # cost, and on make demo's recipe over 3 training seeds one pass held as the unroll did (91 against 92 % at 10k)
    # while the game ran 1.17x faster (DESIGN.md "make demo's game over training seeds, and the game's coupling VJP
    # through one Muscle pass").
    coupling_flow_steps: int | None = 1
    # D_E rows turned about their hand by a random yaw for the Learner's and the Teacher's updates, as offline
    # (MagicConfig.yaw_augmentation: "none", "positions", "rigid"); None keeps the checkpoint's own setting.
    yaw_augmentation: str | None = None
    # D_E rows mirrored with probability 1/2 in the vertical plane through their hand, before any turn, as offline
    # (MagicConfig.mirror_augmentation); None keeps the checkpoint's own setting.
    mirror_augmentation: bool | None = None
    # The critic the fql actor climbs (isfm: weighs by): None = Q_task where no Teacher shapes, Q_shaped otherwise
    # (the paper); "task" or "shaped" to choose, e.g. a Teacher-guided game whose actor ignores the inherited
    # offline Q_shaped (DESIGN.md "Holding a working policy in the game").
    actor_critic: str | None = None
    alpha: float = 1.0  # isfm actor: entropy temperature (> 0, Proposition 1) ...
    alpha_relative: bool = True  # ... in units of the batch's mean spread (std) of Q among a state's candidates
    actor_candidates: int = 4  # isfm actor: Brain samples per state weighed against the buffer's subgoal
    finetune_muscle: bool = True  # keep fitting the Muscle to D_E's segments while it executes
    # Online episodes that reach success join D_E as demonstrations do (success-filtered self-imitation:
    # BC, the Muscle and the Teacher's positives grow with the Learner): "off", "frames" (every executed
    # step starts a row, as in a recorded demo) or "decisions" (only the episode's decision rows).
    successes_join_demos: str = "off"
    # The online buffer's rows: "decisions" (one per decision, scored at the Brain's own subgoal) or "frames"
    # (every executed step of a finished episode starts a row, scored at the executed window's end pose, as
    # demo rows are): n_action_steps times more transitions for the critics from the same env steps (DESIGN.md).
    online_rows: str = "decisions"
    warmup_steps: int = 200  # N_warm: Learner updates with beta = beta_0 (and no -Q actor term) before the critic is used
    grad_clip_norm: float = 10.0
    # What grad_clip_norm bounds: "joint" (one norm over every Learner parameter, critics included) or "per_module"
    # (Eye, Brain, Muscle, Q_task and Q_shaped each on its own, as SAC / TD3 / FQL clip their separate actor and critic
    # optimisers): jointly, a large Q_shaped TD error on R_T scales down the acting modules' steps (DESIGN.md).
    grad_clip: str = "joint"
    replay_capacity: int = 100_000  # online segments kept

    # --- Teacher (the fast player) ---
    teacher_steps: int = 2  # N_T Teacher updates per Learner update
    teacher_batch_size: int = 64
    teacher_lr: float = 1e-3  # alpha^T_0
    teacher_kappa: float = 0.6  # < learner_kappa, so alpha^L_n / alpha^T_n -> 0
    schedule_n0: float = 5000.0
    # The Learner's own segment at each expert state as a fifth negative (not in the paper): it made the
    # Teacher a discriminator of the Learner's style (InfoNCE accuracy 1.0, R_T saturated; DESIGN.md).
    learner_negatives: bool = False

    # --- set by the preset (see presets.py) ---
    teacher: str = "learned"
    actor: str = "fql"
    queries: str = "none"

    # --- interventions and expert queries ---
    query_budget: int = 200  # segments the expert may be asked for (takeovers or labels); -1 = unlimited
    query_probability: float = 0.1  # queries="random": chance a segment is taken over
    thrifty_novelty_quantile: float = 0.9  # novelty threshold = this quantile of the Brain's spread on demo states
    thrifty_risk_threshold: float = 0.5  # takeover when 1 - Q_task (success estimate) exceeds this
    thrifty_samples: int = 8  # Brain samples per state for the novelty estimate

    # --- observability, checkpoints ---
    log_freq: int = 50  # Learner updates between logged metric rows
    eval_freq: int = 0  # env steps between evaluations (0: only before and after)
    eval_episodes: int = 10
    eval_seed: int = 1_000_000
    save_freq: int = 5000  # env steps between atomic checkpoints
    rerun: str = "save"  # "spawn" a viewer, "save" output_dir/game.rrd, or "off"
    wandb: WandBConfig = field(default_factory=WandBConfig)
    push_to_hub: bool = False
    hub_repo_id: str | None = None
    progress: bool = True

    def __post_init__(self):
        # draccus reads flag values as YAML, where a bare `off` is the boolean false.
        if self.rerun in (False, "False", "false"):
            self.rerun = "off"
        if self.successes_join_demos in (False, "False", "false"):
            self.successes_join_demos = "off"

    def validate(self) -> None:
        from lerobot_magic.envs.libero import libero_task_id, libero_task_spec
        from lerobot_magic.envs.maniskill import task_spec

        if self.robot is not None and self.env.robot not in (None, self.robot.type):
            raise ValueError(f"--robot.type={self.robot.type} is the arm; drop --env.robot={self.env.robot}")
        arm = self.env.robot or (self.robot.type if self.robot is not None else None)
        if self.robot is not None and self.teleop is None:
            raise ValueError(f"--robot.type={self.robot.type}: the game on an arm needs the person's device, "
                             "--teleop.type=so101_leader (with --events.type=keyboard), keyboard_ee or gamepad")
        if arm is None and libero_task_id(self.env.task) is not None:
            libero_task_spec(self.env.task)  # the task id checked against the suite
            if self.env.num_envs != 1 or self.env.num_workers != 1 or self.env.reward != "sparse":
                raise ValueError(f"--env.task={self.env.task}: LIBERO runs one env in this process with its sparse "
                                 f"success reward; got --env.num_envs={self.env.num_envs}, --env.num_workers="
                                 f"{self.env.num_workers}, --env.reward={self.env.reward}")
        elif arm is None:
            task_spec(self.env.task)
        elif self.teacher == "oracle" or self.queries != "none" or self.env.num_workers != 1:
            raise ValueError(f"--robot {arm}: an arm plays one env with the human's takeovers; the "
                             f"oracle Teacher and expert queries need a simulator (got --teacher={self.teacher}, "
                             f"--queries={self.queries}, --env.num_workers={self.env.num_workers})")
        if not (Path(self.dataset_root) / "meta" / "info.json").exists():
            raise FileNotFoundError(f"--dataset_root: {missing_dataset_hint(Path(self.dataset_root))}")
        for name, value, allowed in (("teacher", self.teacher, TEACHERS), ("actor", self.actor, ACTORS),
                                     ("queries", self.queries, QUERIES), ("rerun", self.rerun, RERUN_MODES),
                                     ("successes_join_demos", self.successes_join_demos, SUCCESS_JOINS),
                                     ("online_rows", self.online_rows, ONLINE_ROWS),
                                     ("grad_clip", self.grad_clip, GRAD_CLIPS)):
            if value not in allowed:
                raise ValueError(f"--{name} must be one of {allowed}; got {value!r}")
        if self.env.reward not in REWARD_MODES:
            raise ValueError(f"--env.reward must be one of {REWARD_MODES}; got {self.env.reward!r}")
        if self.env.reward != "sparse" and (self.env.robot is not None or self.successes_join_demos == "frames"):
            raise ValueError(f"--env.reward={self.env.reward} is ManiSkill's dense reward: it needs a ManiSkill task "
                             f"(got --env.robot={self.env.robot}) and no per-frame joining of online episodes "
                             f"(got --successes_join_demos={self.successes_join_demos}; use decisions or off)")
        if self.online_rows == "frames" and (self.env.reward != "sparse" or self.teacher == "oracle"):
            raise ValueError(f"--online_rows=frames builds rows from the executed steps alone: it needs the sparse "
                             f"reward and a Teacher that does not read the expert's lookahead (got --env.reward="
                             f"{self.env.reward}, --teacher={self.teacher}); use --online_rows=decisions")
        if self.actor_critic not in (None, "task", "shaped"):
            raise ValueError(f"--actor_critic must be 'task', 'shaped' or unset (Q_task without a Teacher, Q_shaped "
                             f"with one); got {self.actor_critic!r}")
        if self.critic_gradient_parts not in (None, *CRITIC_GRADIENT_PARTS):
            raise ValueError(f"--critic_gradient_parts must be one of {sorted(CRITIC_GRADIENT_PARTS)} (or unset: the "
                             f"checkpoint's own); got {self.critic_gradient_parts!r}")
        if self.coupling_flow_steps is not None and self.coupling_flow_steps < 1:
            raise ValueError(f"--coupling_flow_steps must be >= 1 or null (the Muscle's whole unroll); got "
                             f"{self.coupling_flow_steps}")
        if self.num_demos is not None and self.num_demos < 1:
            raise ValueError(f"--num_demos must be >= 1 or None; got {self.num_demos}")
        if not 0.0 <= self.demo_fraction <= 1.0:
            raise ValueError(f"--demo_fraction must be in [0, 1]; got {self.demo_fraction}")
        if self.distill_weight < 0:
            raise ValueError(f"--distill_weight must be >= 0; got {self.distill_weight}")
        if self.explore_noise < 0:
            raise ValueError(f"--explore_noise (metres: the std of the acting subgoal's translation noise) must be "
                             f">= 0; got {self.explore_noise}")
        if self.outcome_step <= 0:
            raise ValueError(f"--outcome_step (metres along the Teacher's direction in the steered episodes) must be "
                             f"> 0; got {self.outcome_step}")
        if self.outcome_allocation not in OUTCOME_ALLOCATIONS:
            raise ValueError(f"--outcome_allocation must be one of {list(OUTCOME_ALLOCATIONS)}; got "
                             f"{self.outcome_allocation!r}")
        if self.alpha <= 0:
            raise ValueError(f"--alpha (entropy temperature) must be > 0 (Proposition 1); got {self.alpha}")
        if self.teacher_steps < 1 and self.teacher == "learned":
            raise ValueError(f"--teacher_steps (N_T) must be >= 1 with a learned Teacher; got {self.teacher_steps}")
        if self.env_steps < 1 or self.updates_per_segment < 0 or self.task_critic_updates < 0:
            raise ValueError(f"--env_steps must be >= 1, --updates_per_segment and --task_critic_updates >= 0; got "
                             f"{self.env_steps}, {self.updates_per_segment}, {self.task_critic_updates}")
        if self.push_to_hub and not self.hub_repo_id:
            raise ValueError("--push_to_hub=true needs --hub_repo_id=<user>/<name>")
        if self.env.sim_backend == "cpu" and self.env.num_envs != 1:
            raise ValueError(f"physx_cpu runs one env per process; got --env.num_envs={self.env.num_envs} "
                             "(use --env.num_workers for CPU parallelism)")
        if self.env.num_workers < 1 or (self.env.num_workers > 1 and self.env.sim_backend != "cpu"):
            raise ValueError(f"--env.num_workers must be >= 1, and > 1 only with --env.sim_backend=cpu; got "
                             f"{self.env.num_workers} with {self.env.sim_backend!r}")
