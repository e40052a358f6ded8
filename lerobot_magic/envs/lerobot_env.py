"""`--env.type=maniskill` for lerobot-eval: a LeRobot EnvConfig and the gym.Env it makes.

LeRobot has no ManiSkill integration. This wraps one ManiSkill env (physx_cpu allows one per
process; LeRobot vectorises with gym's Sync/AsyncVectorEnv) and speaks LeRobot's gym dialect:
observation keys `agent_pos`, `environment_state`, `tcp_pose`, `pixels/<camera>` (mapped by
`preprocess_observation` to observation.state / .environment_state / .tcp_pose / .images.<camera>),
`info["is_success"]`, `task_description`, `_max_episode_steps`.

Success follows ManiSkill's evaluation convention: `success_once` (succeeded at any step) and
`success_at_end` (succeeded at the last step) are both in `info`. By default an episode terminates on
success, as LeRobot's own sim envs do, so `is_success` = success_once; with
`ignore_terminations=True` (ManiSkill's convention) it runs the full horizon and
`is_success` = success_at_end.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from lerobot_magic.envs.maniskill import (
    ACTION,
    OBS_ENV_STATE,
    OBS_IMAGES_PREFIX,
    OBS_STATE,
    OBS_TCP_POSE,
    TASKS,
    ObservationAdapter,
    make_maniskill_env,
    task_spec,
)

GYM_NAMESPACE = "magic_maniskill"
_LEROBOT_TO_GYM = {OBS_STATE: "agent_pos", OBS_TCP_POSE: "tcp_pose", OBS_ENV_STATE: "environment_state"}


class ManiSkillLeRobotEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str, obs_mode: str = "state", render_mode: str | None = "rgb_array",
                 max_episode_steps: int | None = None, ignore_terminations: bool = False,
                 sim_backend: str = "physx_cpu", render_size: int = 256):
        spec = task_spec(task)
        self.task = task
        self.task_description = spec.description
        self.render_mode = render_mode
        self.ignore_terminations = ignore_terminations
        self._max_episode_steps = max_episode_steps or spec.max_episode_steps
        # lerobot-eval renders videos of its first episodes; ManiSkill's 512x512 render camera costs
        # most of a CPU step through lavapipe, so render smaller unless asked.
        self._env = make_maniskill_env(task, obs_mode, num_envs=1, sim_backend=sim_backend, render_mode=render_mode,
                                       max_episode_steps=self._max_episode_steps,
                                       human_render_camera_configs=dict(width=render_size, height=render_size))
        self._adapter = ObservationAdapter(self._env, task, obs_mode)
        self._success_once = False

        obs, _ = self._env.reset(seed=0)
        example = self._convert(obs)
        self.observation_space = spaces.Dict({
            key: (spaces.Dict({cam: spaces.Box(0, 255, img.shape, np.uint8) for cam, img in value.items()})
                  if key == "pixels" else spaces.Box(-np.inf, np.inf, value.shape, np.float32))
            for key, value in example.items()
        })
        low, high = self._env.action_space.low, self._env.action_space.high
        self.action_space = spaces.Box(low.reshape(-1)[-7:], high.reshape(-1)[-7:], dtype=np.float32)

    def _convert(self, obs) -> dict:
        lerobot_obs = self._adapter(obs)
        out: dict = {}
        for key, value in lerobot_obs.items():
            if key.startswith(OBS_IMAGES_PREFIX):
                out.setdefault("pixels", {})[key.removeprefix(OBS_IMAGES_PREFIX)] = value[0]
            else:
                out[_LEROBOT_TO_GYM[key]] = value[0]
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, _ = self._env.reset(seed=seed, options=options)
        self._success_once = False
        return self._convert(obs), {"is_success": False, "success_once": False, "success_at_end": False}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32).reshape(1, -1)
        obs, reward, terminated, truncated, info = self._env.step(action)
        success = bool(info["success"][0])
        self._success_once |= success
        terminated = False if self.ignore_terminations else bool(terminated[0])
        out_info = {
            "is_success": success if self.ignore_terminations else self._success_once,
            "success_once": self._success_once,
            "success_at_end": success,
        }
        return self._convert(obs), float(reward[0]), terminated, bool(truncated[0]), out_info

    def render(self):
        frame = self._env.render()
        return frame[0].cpu().numpy() if hasattr(frame, "cpu") else np.asarray(frame)[0]

    def close(self):
        self._env.close()


for _task in TASKS:
    gym.register(id=f"{GYM_NAMESPACE}/{_task}", entry_point=f"{__name__}:ManiSkillLeRobotEnv",
                 kwargs={"task": _task}, disable_env_checker=True)


@EnvConfig.register_subclass("maniskill")
@dataclass
class ManiSkillEnvConfig(EnvConfig):
    task: str | None = "PickCube-v1"  # a ManiSkill3 task id supported by lerobot_magic.envs.maniskill.TASKS
    fps: int = 20  # ManiSkill's Panda control frequency
    obs_type: str = "state"  # "state" (proprio + object state) or "rgb" (proprio + the task's 128x128 cameras)
    episode_length: int | None = None  # None: the task's default from TASKS
    ignore_terminations: bool = False  # ManiSkill convention: run to the horizon, report success_at_end
    sim_backend: str = "physx_cpu"  # "physx_cpu" or "physx_cuda"
    render_mode: str = "rgb_array"
    image_size: int = 128  # ManiSkill's default sensor resolution (height = width)
    render_size: int = 256  # side of the video frames lerobot-eval records
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        spec = task_spec(self.task)
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(7,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(18,)),
            "tcp_pose": PolicyFeature(type=FeatureType.STATE, shape=(7,)),
        }
        self.features_map = {ACTION: ACTION, **{v: k for k, v in _LEROBOT_TO_GYM.items()}}
        if self.obs_type == "state":
            self.features["environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(spec.env_state_dim,))
        elif self.obs_type == "rgb":
            for cam in spec.cameras:
                self.features[f"pixels/{cam}"] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3))
                self.features_map[f"pixels/{cam}"] = f"{OBS_IMAGES_PREFIX}{cam}"
        else:
            raise ValueError(f"env.obs_type must be 'state' or 'rgb'; got {self.obs_type!r}")

    @property
    def package_name(self) -> str:
        return __name__

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_mode": self.obs_type,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
            "ignore_terminations": self.ignore_terminations,
            "sim_backend": self.sim_backend,
            "render_size": self.render_size,
        }
