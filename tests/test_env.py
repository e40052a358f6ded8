"""The `maniskill` env type against real ManiSkill CPU sim: the keys a rollout produces are the keys
the shipped dataset holds, and success follows the documented convention."""

import numpy as np
import pytest
import torch
from lerobot.envs.utils import env_to_policy_features, preprocess_observation

from conftest import RGB_DATASET, STATE_DATASET, TINY_POLICY
from lerobot_magic.envs.lerobot_env import ManiSkillEnvConfig, ManiSkillLeRobotEnv
from lerobot_magic.envs.maniskill import TASKS
from lerobot_magic.evaluation import add_batch_axis


@pytest.fixture(scope="module")
def env():
    env = ManiSkillLeRobotEnv("PickCube-v1", obs_mode="state", render_mode=None)
    yield env
    env.close()


def test_rollout_keys_and_shapes_match_the_dataset(env):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    obs, info = env.reset(seed=3)
    batch = preprocess_observation(add_batch_axis(obs))
    meta = LeRobotDatasetMetadata("local/pickcube_state", root=STATE_DATASET)
    dataset_obs = {k: tuple(f["shape"]) for k, f in meta.features.items() if k.startswith("observation.")}
    assert {k: tuple(v.shape[1:]) for k, v in batch.items()} == dataset_obs
    # env features as LeRobot derives them for a policy built from the env config
    features = env_to_policy_features(ManiSkillEnvConfig(task="PickCube-v1"))
    assert {k: f.shape for k, f in features.items() if k.startswith("observation.")} == dataset_obs
    # base frame: the TCP starts above the table, in front of the robot base
    assert 0.0 < obs["tcp_pose"][2] < 0.4 and abs(obs["tcp_pose"][1]) < 0.1
    assert info["is_success"] is False


def test_rgb_rollout_keys_match_the_camera_dataset():
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    env = ManiSkillLeRobotEnv("PickCube-v1", obs_mode="rgb", render_mode=None)
    try:
        obs, _ = env.reset(seed=0)
    finally:
        env.close()
    batch = preprocess_observation(add_batch_axis(obs))
    meta = LeRobotDatasetMetadata("local/pickcube_rgb", root=RGB_DATASET)
    expected = {k: tuple(f["shape"]) for k, f in meta.features.items() if k.startswith("observation.")}
    expected["observation.images.base_camera"] = (3, 128, 128)  # LeRobot serves images channel-first
    assert {k: tuple(v.shape[1:]) for k, v in batch.items()} == expected
    img = batch["observation.images.base_camera"]
    assert img.dtype == torch.float32 and 0.0 <= img.min() and img.max() <= 1.0 and img.std() > 0.01


def test_scripted_expert_through_the_wrapper_terminates_on_success(env):
    from lerobot_magic.experts.base import make_expert

    expert = make_expert("PickCube-v1")
    env.reset(seed=5)
    expert.reset()
    for step in range(env._max_episode_steps):
        action = expert.act(env._env).cpu().numpy()[0]
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and info["success_once"] and info["success_at_end"]


def test_unknown_task_and_obs_type_are_named():
    with pytest.raises(ValueError, match="Unknown ManiSkill task 'PickBanana-v1'"):
        ManiSkillEnvConfig(task="PickBanana-v1")
    with pytest.raises(ValueError, match="env.obs_type must be"):
        ManiSkillEnvConfig(task="PickCube-v1", obs_type="depth")


def test_evaluate_policy_reports_maniskill_convention(state_dataset_root):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot_policy_magic import MagicConfig

    from lerobot_magic.evaluation import evaluate_policy

    meta = LeRobotDatasetMetadata("local/pickcube_state", root=state_dataset_root)
    cfg = MagicConfig(**TINY_POLICY)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    result = evaluate_policy(policy, pre, post, n_episodes=2, max_episode_steps=10, progress=False)
    assert result.n_episodes == 2 and result.seeds == [1_000_000, 1_000_001]
    assert len(result.episode_success_once) == 2
    assert 0.0 <= result.success_at_end <= result.success_once <= 1.0


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_table1_task_speaks_the_dataset_keys(task):
    """All nine tasks: the env's observations, the env config's features and a collected dataset's
    features (dataset_features) agree on keys and shapes; object state is finite and in the base frame."""
    from lerobot_magic.data.recorder import dataset_features

    spec = TASKS[task]
    env = ManiSkillLeRobotEnv(task, obs_mode="state", render_mode=None)
    try:
        obs, _ = env.reset(seed=0)
        _, _, _, _, info = env.step(_hold_action(obs))
    finally:
        env.close()
    batch = preprocess_observation(add_batch_axis(obs))
    from_env = {k: tuple(v.shape[1:]) for k, v in batch.items()}
    features = env_to_policy_features(ManiSkillEnvConfig(task=task))
    assert {k: f.shape for k, f in features.items() if k.startswith("observation.")} == from_env
    recorded = {k: tuple(f["shape"]) for k, f in dataset_features("state", task=task).items() if k.startswith("observation.")}
    assert recorded == from_env
    assert from_env["observation.environment_state"] == (spec.env_state_dim,) == (len(spec.env_state_names),)
    assert np.isfinite(obs["environment_state"]).all()
    # Objects sit on the table in front of the base (the first pose's xyz): 0.3 - 0.9 m ahead, near z = 0.
    x, y, z = obs["environment_state"][:3]
    assert 0.3 < x < 0.9 and abs(y) < 0.4 and -0.05 < z < 0.2, (task, x, y, z)
    assert set(info) >= {"is_success", "success_once", "success_at_end"}


def _hold_action(obs) -> np.ndarray:
    """pd_ee_pose action that holds the current TCP pose with the gripper open."""
    from lerobot_magic import se3

    q = torch.as_tensor(obs["tcp_pose"][None, 3:], dtype=torch.float64)
    euler = se3.matrix_to_euler_xyz(se3.quaternion_to_matrix(q))[0].numpy()
    return np.concatenate([obs["tcp_pose"][:3], euler, [1.0]]).astype(np.float32)


def test_wrist_camera_tasks_serve_both_cameras():
    env = ManiSkillLeRobotEnv("StackCube-v1", obs_mode="rgb", render_mode=None)
    try:
        obs, _ = env.reset(seed=0)
    finally:
        env.close()
    assert set(obs["pixels"]) == {"base_camera", "hand_camera"}
    features = env_to_policy_features(ManiSkillEnvConfig(task="StackCube-v1", obs_type="rgb"))
    assert {k for k in features if k.startswith("observation.images.")} == {
        "observation.images.base_camera", "observation.images.hand_camera"}
    batch = preprocess_observation(add_batch_axis(obs))
    assert batch["observation.images.hand_camera"].shape == (1, 3, 128, 128)
