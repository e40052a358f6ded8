"""LIBERO-Object seen the way MAGIC sees ManiSkill: LeRobot's `libero` env (`lerobot.envs.libero.LiberoEnv`), its
observation in MAGIC's keys, and pd_ee_pose-style absolute targets executed by LIBERO's own controller.

    --task=libero_object/<i>     task i of LeRobot's libero_object suite (10 tasks: "pick up the X and place it
                                 in the basket"); `libero_task_spec` is its TaskSpec, as `task_spec` is a
                                 ManiSkill task's.

Observation (`libero_observation`), one env, each (1, D) float32:
    observation.state (8)               LeRobot's LIBERO agent state (eef position, axis-angle, gripper qpos),
                                        computed by LeRobot's own `preprocess_observation` + `LiberoProcessorStep`
    observation.tcp_pose (7)            the same eef pose as xyz + quaternion wxyz (w >= 0)
    observation.environment_state (10)  privileged: the object's pose (7) and the basket's contain-region
                                        position (3); LiberoEnv does not emit it
All in the world frame, which is the frame robosuite's OSC controller takes its goals in.

Actions: MAGIC's segments are absolute targets (xyz, Euler XYZ, gripper +1 open / -1 closed), executed with
LiberoEnv's `control_mode="absolute"`: robosuite's OSC_POSE takes the goal position and an axis-angle goal
orientation (`absolute_command`). Frames: LIBERO records (and observation.state holds) the orientation of the
hand *body* (robosuite's `robot0_eef_quat`), while OSC controls the grip *site*, turned 90 degrees about the tool
axis from it; positions are the site's in both. Targets stay in the recorded frame, as the demos are, and
`absolute_command` turns them into the site's with the offset read from the sim (`tool_offset`). A demo's `magic.ee_target` is the goal its delta command set
(`convert_libero.osc_goal`), so the same controller in absolute mode replays it (tests/test_libero_env.py).

Episodes: demos start from the suite's fixed init states (LIBERO's protocol); MAGIC's env and evaluation use
placements LIBERO samples afresh from the BDDL regions for each seed (`init_states=False`, deterministic per
seed), so evaluation seeds 1 000 000... and 3 000 000... are scenes no demo started from. LIBERO ends an episode
on success (`terminated`), so success_once and success_at_end agree there.
"""

from __future__ import annotations

import numpy as np

from lerobot_magic.envs.maniskill import OBS_ENV_STATE, OBS_STATE, OBS_TCP_POSE, TaskSpec

LIBERO_OBJECT = "libero_object/"  # --task=libero_object/<task id>: LeRobot's libero env, not ManiSkill
SUITE = "libero_object"
LIBERO_EPISODE_STEPS = 280  # LeRobot's libero_object budget
# observation.environment_state: the object's pose, then the basket's contain region (collect_libero's names)
ENV_STATE_LAYOUT = (("obj", "pose"), ("basket", "position"))


def libero_task_id(task: str) -> int | None:
    """The libero_object task id of --task=libero_object/<i>, None for a ManiSkill task."""
    if not task.startswith(LIBERO_OBJECT):
        return None
    try:
        return int(task[len(LIBERO_OBJECT):])
    except ValueError as err:
        raise ValueError(f"--task={task}: LIBERO-Object tasks are {LIBERO_OBJECT}<task id 0-9>") from err


def libero_suite():
    from lerobot_magic.envs.libero_assets import use_libero_assets

    use_libero_assets()  # meshes, MUJOCO_GL, LIBERO_CONFIG_PATH: before LIBERO is imported
    from lerobot.envs.libero import _get_suite

    return _get_suite(SUITE)


def libero_task_spec(task: str) -> TaskSpec:
    """The TaskSpec of --task=libero_object/<i>: its language instruction and MAGIC's observation layout."""
    task_id = libero_task_id(task)
    suite = libero_suite()
    if task_id is None or not 0 <= task_id < len(suite.tasks):
        raise ValueError(f"--task={task}: LIBERO-Object tasks are {LIBERO_OBJECT}<task id 0-{len(suite.tasks) - 1}>")
    return TaskSpec(task, "libero", suite.get_task(task_id).language, ENV_STATE_LAYOUT,
                    max_episode_steps=LIBERO_EPISODE_STEPS, cameras=())


def stop_rendering(env) -> None:
    """Turn off LIBERO's cameras for state-only rollouts (about 3x faster on CPU).

    LiberoEnv always builds both cameras; this disables their robosuite observables on the inner env (kept across
    its hard resets) and has LiberoEnv format no images, so `obs["pixels"]` is empty from the next reset on."""
    env._ensure_env()
    inner = env._env.env
    for camera in inner.camera_names:
        inner.modify_observable(f"{camera}_image", "enabled", False)
    env.camera_name = []


def make_libero_object_env(task_id: int, render: bool = False, size: int = 64, control_mode: str = "relative",
                           init_states: bool = True):
    """LeRobot's LiberoEnv for libero_object task `task_id`, meshes from the `[libero]` extra's wheels; state-only
    (no rendering) unless `render`. With `init_states` its `init_state_id` picks the suite's init state the next
    reset loads; without, each reset samples a placement from the seed."""
    suite = libero_suite()
    from lerobot.envs.libero import LiberoEnv

    env = LiberoEnv(suite, task_id, SUITE, obs_type="pixels_agent_pos", observation_width=size,
                    observation_height=size, init_states=init_states, control_mode=control_mode)
    if not render:
        stop_rendering(env)
    return env


# ---------------------------------------------------------------------------- observations
def agent_state(obs: dict) -> np.ndarray:
    """observation.state (8,) float32 from a LiberoEnv observation, through LeRobot's own conversion (what a policy
    sees under `lerobot-eval --env.type=libero`)."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.processor.env_processor import LiberoProcessorStep

    eef, gripper = obs["robot_state"]["eef"], obs["robot_state"]["gripper"]
    batched = {"robot_state": {"eef": {"pos": np.asarray(eef["pos"])[None], "quat": np.asarray(eef["quat"])[None]},
                               "gripper": {"qpos": np.asarray(gripper["qpos"])[None]}}}
    state = LiberoProcessorStep().observation(preprocess_observation(batched))[OBS_STATE]
    return state[0].numpy().astype(np.float32)


def environment_state(env) -> np.ndarray:
    """observation.environment_state (10,): object position, object quaternion (w >= 0), basket target, world frame."""
    from lerobot_magic.experts.libero_object import libero_state

    inner = env._env.env
    s = libero_state(env)
    quat = np.array(inner.sim.data.body_xquat[inner.obj_body_id[inner.obj_of_interest[0]]], dtype=np.float64)  # wxyz
    quat = quat / np.linalg.norm(quat)
    if quat[0] < 0:
        quat = -quat
    return np.concatenate([s["obj_pos"], quat, s["basket_pos"]]).astype(np.float32)


def libero_observation(env, obs: dict) -> dict[str, np.ndarray]:
    """MAGIC's observation (see the module doc) of one LiberoEnv, each (1, D) float32."""
    from lerobot_magic.data.convert_libero import ee_columns

    state = agent_state(obs)
    tcp_pose, _ = ee_columns(state[None, :6], np.zeros((1, 7)))
    return {OBS_STATE: state[None], OBS_TCP_POSE: tcp_pose, OBS_ENV_STATE: environment_state(env)[None]}


# ---------------------------------------------------------------------------- actions
def hand_rotation(env) -> np.ndarray:
    """(3, 3) the hand body's rotation, the frame of observation.state and of the targets (see the module doc)."""
    inner = env._env.env
    return np.array(inner.sim.data.get_body_xmat(inner.robots[0].robot_model.eef_name)).reshape(3, 3)


def tool_offset(env) -> np.ndarray:
    """(3, 3) R_body^T R_site: the grip site OSC controls, in the hand body's frame (fixed by the robot model)."""
    inner = env._env.env
    site = np.array(inner.sim.data.site_xmat[inner.robots[0].eef_site_id]).reshape(3, 3)
    return hand_rotation(env).T @ site


def absolute_command(target: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
    """A pd_ee_pose target (7,) (xyz, Euler XYZ of the hand body, gripper +1 open) -> LiberoEnv's absolute OSC_POSE
    action (7,): goal position, axis-angle goal orientation of the grip site (`offset` = `tool_offset(env)`;
    None: the identity), LIBERO's gripper (+1 close)."""
    import torch

    from lerobot_magic import se3

    target = np.asarray(target, dtype=np.float64)
    if target.shape != (7,) or not np.isfinite(target).all():
        raise ValueError(f"a LIBERO target must be 7 finite numbers (xyz, Euler XYZ, gripper); got {target}")
    R = se3.euler_xyz_to_matrix(torch.as_tensor(target[3:6])[None])[0]
    if offset is not None:
        R = R @ torch.as_tensor(offset, dtype=R.dtype)
    rotvec = se3.matrix_to_axis_angle(R[None])[0].numpy()
    return np.concatenate([target[:3], rotvec, [-np.clip(target[6], -1.0, 1.0)]])


def delta_to_target(env, command: np.ndarray) -> np.ndarray:
    """A delta OSC_POSE command (the scripted expert's) -> the pd_ee_pose target it amounts to from the env's
    present eef pose (`convert_libero.osc_goal`), so an expert drives the absolute-mode env exactly."""
    import torch

    from lerobot_magic import se3
    from lerobot_magic.data.convert_libero import osc_goal
    from lerobot_magic.experts.libero_object import libero_state

    c = torch.as_tensor(np.asarray(command, dtype=np.float64))
    # OSC left-multiplies the turn onto the site's rotation; the body's turns the same (R_site = R_body offset)
    position, rotation = osc_goal(torch.as_tensor(libero_state(env)["ee_pos"]), torch.as_tensor(hand_rotation(env)), c)
    euler = se3.matrix_to_euler_xyz(rotation[None])[0]
    return np.concatenate([position.numpy(), euler.numpy(), [-float(c[6].clamp(-1, 1))]])
