"""ManiSkill3 environments seen the way LeRobot sees robots: the one place that turns ManiSkill
observations into LeRobot feature keys. The recorder (demos -> LeRobotDataset), the `maniskill` eval
env type and the online loop all go through `ObservationAdapter`, so a dataset and a rollout can
never disagree on a key, a frame or a unit.

Frames: everything geometric is expressed in the robot *base* frame, because that is the frame in
which `pd_ee_pose` takes its targets and in which a real arm reports its TCP. ManiSkill reports
`tcp_pose` / `obj_pose` / `goal_pos` in the world frame; the adapter maps them with the inverse of
the robot root pose.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from lerobot_magic import se3

# Feature keys, shared with the policy. `observation.tcp_pose` stays un-normalised (see DESIGN.md).
OBS_STATE = "observation.state"
OBS_TCP_POSE = "observation.tcp_pose"
OBS_ENV_STATE = "observation.environment_state"
OBS_IMAGES_PREFIX = "observation.images."
ACTION = "action"

# The control mode whose actions are SE(3) targets: xyz + Euler XYZ in the base frame, + gripper.
CONTROL_MODE = "pd_ee_pose"
GRIPPER_OPEN, GRIPPER_CLOSED = 1.0, -1.0


# Width of each kind of `extra` entry in observation.environment_state.
ENV_STATE_KINDS = {"pose": 7, "cube_pose": 7, "position": 3, "vector": 3, "size": 3, "scalar": 1}
_COMPONENTS = {
    "pose": ("x", "y", "z", "qw", "qx", "qy", "qz"),
    "cube_pose": ("x", "y", "z", "qw", "qx", "qy", "qz"),
    "position": ("x", "y", "z"),
    "vector": ("x", "y", "z"),
    "size": ("x", "y", "z"),
    "scalar": ("",),
}


@dataclass(frozen=True)
class TaskSpec:
    """Per-task facts the rest of the project needs."""

    env_id: str
    difficulty: str  # the paper's Table 1 grouping: "easy", "medium", "hard"
    description: str  # natural-language task string stored in datasets and given to policies
    # `extra` observation entries that form observation.environment_state, with their kind:
    # "pose" (7: xyz + wxyz, mapped to the base frame), "cube_pose" (a pose of an object that looks the
    # same every 90 degrees: lerobot_magic/observation.py reads it modulo that symmetry),
    # "position" (3, mapped), "vector" (3, rotated),
    # "size" (3, frame-free half sizes) and "scalar" (1, frame-free, e.g. a hole radius).
    env_state: tuple[tuple[str, str], ...]
    # Step budget for collection and evaluation. ManiSkill's defaults (50 for the easy and medium
    # tasks) are tuned for its fast RL policies; a waypoint expert moving <= 3 cm per step needs more.
    max_episode_steps: int
    robot_uid: str = "panda"  # ManiSkill's default robot for the task (wristcam variants add hand_camera)
    cameras: tuple[str, ...] = ("base_camera",)  # sensors of the task's rgb observations

    @property
    def env_state_dim(self) -> int:
        return sum(ENV_STATE_KINDS[kind] for _, kind in self.env_state)

    @property
    def env_state_names(self) -> list[str]:
        """Column names of observation.environment_state, e.g. obj_pose_x ... goal_pos_z."""
        names = []
        for key, kind in self.env_state:
            names += [f"{key}_{c}" if c else key for c in _COMPONENTS[kind]]
        return names


_WRIST = dict(robot_uid="panda_wristcam", cameras=("base_camera", "hand_camera"))

# The nine Franka Panda tasks of the paper's Table 1.
TASKS: dict[str, TaskSpec] = {
    spec.env_id: spec
    for spec in (
        TaskSpec(
            "PickCube-v1", "easy", "Pick up the red cube and move it to the green goal position.",
            (("obj_pose", "cube_pose"), ("goal_pos", "position")), max_episode_steps=100,
        ),
        TaskSpec(
            "PushCube-v1", "easy", "Push the cube to the goal region in front of it.",
            (("obj_pose", "cube_pose"), ("goal_pos", "position")), max_episode_steps=100,
        ),
        TaskSpec(
            "PullCube-v1", "easy", "Pull the cube back to the goal region behind it.",
            (("obj_pose", "cube_pose"), ("goal_pos", "position")), max_episode_steps=100,
        ),
        TaskSpec(
            "StackCube-v1", "medium", "Pick up the red cube and stack it on top of the green cube.",
            (("cubeA_pose", "cube_pose"), ("cubeB_pose", "cube_pose")), max_episode_steps=150, **_WRIST,
        ),
        TaskSpec(
            "LiftPegUpright-v1", "medium", "Lift the peg lying on the table and stand it upright.",
            (("obj_pose", "pose"),), max_episode_steps=150,
        ),
        TaskSpec(
            "PokeCube-v1", "medium", "Grasp the peg and use it to poke the cube to the goal region.",
            (("cube_pose", "cube_pose"), ("peg_pose", "pose"), ("goal_pos", "position")), max_episode_steps=150,
        ),
        TaskSpec(
            "PegInsertionSide-v1", "hard", "Pick up the peg and insert it sideways into the hole of the box.",
            (("peg_pose", "pose"), ("peg_half_size", "size"), ("box_hole_pose", "pose"), ("box_hole_radius", "scalar")),
            max_episode_steps=200, **_WRIST,
        ),
        TaskSpec(
            "PlugCharger-v1", "hard", "Pick up the charger and plug it into the receptacle.",
            (("charger_pose", "pose"), ("receptacle_pose", "pose"), ("goal_pose", "pose")),
            max_episode_steps=300, **_WRIST,
        ),
        TaskSpec(
            "StackPyramid-v1", "hard", "Place the red cube beside the green one and stack the blue cube on both.",
            (("cubeA_pose", "cube_pose"), ("cubeB_pose", "cube_pose"), ("cubeC_pose", "cube_pose")), max_episode_steps=400, **_WRIST,
        ),
    )
}


def task_spec(task: str) -> TaskSpec:
    if task not in TASKS:
        raise ValueError(f"Unknown ManiSkill task {task!r}; supported: {sorted(TASKS)}")
    return TASKS[task]


def ensure_vulkan_icd() -> None:
    """Point Vulkan at the project's CPU lavapipe when no ICD was chosen and the project has one.

    `make test` installs Mesa's lavapipe into `.vulkan/` (see scripts/setup_vulkan.sh); on a machine
    with a GPU driver the variable is left alone and SAPIEN uses the GPU.
    """
    if os.environ.get("VK_ICD_FILENAMES"):
        return
    here = os.path.dirname(os.path.abspath(__file__))
    for root in (os.getcwd(), os.path.abspath(os.path.join(here, "..", ".."))):
        icd = os.path.join(root, ".vulkan", "lvp_icd.json")
        if os.path.exists(icd) and not os.path.exists("/usr/share/vulkan/icd.d/nvidia_icd.json"):
            os.environ["VK_ICD_FILENAMES"] = icd
            return


def state_dense_reward(base, info: dict, obs=None):
    """ManiSkill's normalized dense reward of `base`'s current states (N,), torch: the cube tasks compute it from
    `info` and the scene, not the action, so a zero action stands in (game/segment_env.py::REWARD_MODES)."""
    import torch

    action = torch.zeros(base.action_space.shape, device=base.device)
    return torch.as_tensor(base.compute_normalized_dense_reward(obs=obs, action=action, info=info)).reshape(-1)


def make_maniskill_env(
    task: str,
    obs_mode: str = "state",
    num_envs: int = 1,
    sim_backend: str = "physx_cpu",
    render_mode: str | None = None,
    max_episode_steps: int | None = None,
    **kwargs,
):
    """gym.make for a ManiSkill task in our control mode. obs_mode "state" or "rgb" (the adapter
    reads ManiSkill's *_dict variants underneath)."""
    from lerobot_magic.runtime import announce, quiet_known_warnings

    ensure_vulkan_icd()
    quiet_known_warnings()
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the tasks)

    announce(sim_backend)
    spec = task_spec(task)
    if obs_mode not in ("state", "rgb"):
        raise ValueError(f"obs_mode must be 'state' or 'rgb'; got {obs_mode!r}")
    return gym.make(
        spec.env_id,
        obs_mode="state_dict" if obs_mode == "state" else "rgb",
        control_mode=CONTROL_MODE,
        num_envs=num_envs,
        sim_backend=sim_backend,
        render_mode=render_mode,
        max_episode_steps=max_episode_steps or spec.max_episode_steps,
        **kwargs,
    )


class ObservationAdapter:
    """ManiSkill observation dict (batched torch) -> LeRobot-keyed numpy arrays (batched).

    observation.state             (N, 18)  qpos (9) + qvel (9)
    observation.tcp_pose          (N, 7)   TCP xyz + quaternion wxyz, base frame
    observation.environment_state (N, D)   task objects, base frame (state mode only)
    observation.images.<camera>   (N, H, W, 3) uint8 (rgb mode only)
    """

    def __init__(self, env, task: str, obs_mode: str):
        self.env = env.unwrapped
        self.spec = task_spec(task)
        self.obs_mode = obs_mode

    def base_from_world(self) -> torch.Tensor:
        root = self.env.agent.robot.pose.raw_pose  # (N, 7) world pose of the robot base
        return se3.pose_inverse(se3.pose_from_pos_quat(root.double()))

    def to_base_pose(self, world_pose: torch.Tensor) -> torch.Tensor:
        return se3.pose_to_pos_quat(self.base_from_world() @ se3.pose_from_pos_quat(world_pose.double()))

    def to_base_position(self, world_pos: torch.Tensor) -> torch.Tensor:
        T = self.base_from_world()
        return (T[:, :3, :3] @ world_pos.double()[..., None]).squeeze(-1) + T[:, :3, 3]

    def to_base_vector(self, world_vec: torch.Tensor) -> torch.Tensor:
        return (self.base_from_world()[:, :3, :3] @ world_vec.double()[..., None]).squeeze(-1)

    def __call__(self, obs: dict) -> dict[str, np.ndarray]:
        agent, extra = obs["agent"], obs["extra"]
        out = {
            OBS_STATE: torch.cat([agent["qpos"], agent["qvel"]], dim=-1),
            OBS_TCP_POSE: self.to_base_pose(extra["tcp_pose"]),
        }
        if self.obs_mode == "state":
            convert = {
                "pose": self.to_base_pose,
                "cube_pose": self.to_base_pose,
                "position": self.to_base_position,
                "vector": self.to_base_vector,
                "size": lambda v: v.double().reshape(len(v), 3),
                "scalar": lambda v: v.double().reshape(len(v), 1),
            }
            parts = []
            for key, kind in self.spec.env_state:
                if key not in extra:
                    raise KeyError(f"{self.spec.env_id}: observation extra lacks {key!r}; has {sorted(extra)}")
                parts.append(convert[kind](extra[key]))
            out[OBS_ENV_STATE] = torch.cat(parts, dim=-1)
        else:
            for cam, data in obs["sensor_data"].items():
                out[OBS_IMAGES_PREFIX + cam] = data["rgb"]
        return {
            k: v.cpu().numpy().astype(np.uint8 if k.startswith(OBS_IMAGES_PREFIX) else np.float32)
            for k, v in out.items()
        }

    def feature_shapes(self, obs: dict) -> dict[str, tuple[int, ...]]:
        return {k: tuple(v.shape[1:]) for k, v in self(obs).items()}
