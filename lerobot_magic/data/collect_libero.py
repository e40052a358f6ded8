"""Scripted LIBERO-Object demonstrations, clean or degraded, straight into a LeRobotDataset (issue 12).

THESE ARE NOT LIBERO'S HUMAN DEMOS. LIBERO's 50 teleoperated demos per task cannot be downloaded here, so
`LiberoObjectExpert` (experts/libero_object.py, privileged simulator state) stands in for them, and the
`TeacherVariant` presets (experts/variants.py) stand in for human noise and suboptimality. Every dataset says so
in `meta/magic_collection.json` ("demonstrator": "scripted", "stand_in_for").

Episodes run in LeRobot's own `libero` env (`LiberoEnv`, OSC_POSE relative, 20 Hz) from the suite's init states
0, 1, 2, ... (`env.init_state_id` before reset, as `rollout` does). Frame t holds the observation *before*
action t, the executed (degraded) action, and what followed it: next.reward (1.0 on success frames),
next.success (the env's `is_success`, LIBERO's `_check_success`), next.done (last frame). An episode ends once
success has held `hold_steps` more frames (LIBERO's `done` is its success, so the hold frames step on past it;
robosuite's 1000-step horizon is the only hard stop), or at `max_steps` (LeRobot's 280 for
libero_object); it counts as a success when its last frame does. Failed episodes are kept only for variants whose
`keep_failed` is true (adversarial); otherwise the next init state is tried.

Features: LeRobot's LIBERO layout, so `lerobot-eval --env.type=libero` feeds a policy the same keys,
    observation.state (8,)      LeRobot's agent state: robot0_eef_pos, axis-angle of robot0_eef_quat, gripper qpos,
                                computed by LeRobot's own `preprocess_observation` + `LiberoProcessorStep`; the same
                                definition as the hdf5's ee_states + gripper_states that `convert_libero` reads
                                (LIBERO's create_dataset.py stores eef_pos and robosuite's quat2axisangle(eef_quat);
                                tests/test_collect_libero.py checks the two agree)
    action (7,)                 the executed OSC_POSE delta command in [-1, 1] (gripper -1 open, +1 close)
    observation.images.image / image2   only with `render=True`: agentview / eye-in-hand, rotated 180 degrees
                                (LiberoEnv returns OpenGL-convention frames; LiberoProcessorStep flips H and W)
plus `magic.tcp_pose` / `magic.ee_target` from `convert_libero.ee_columns` (the very function the hdf5 converter
uses) and
    observation.environment_state (10,)  privileged: object position (3), object quaternion (w, x, y, z; w >= 0),
                                the basket's contain-region position (3), world frame.
State-only is what the CPU budget here allows (rendering costs ~3x); without images a policy cannot see the object,
hence the privileged environment state. LeRobot's LiberoEnv does not emit it, so a policy that reads it needs the
same state at evaluation time (lerobot_magic's env wrapper, not plain `lerobot-eval`).

Variants on a delta controller: the expert's command implies a target p_target = ee + delta * 0.05 m (OSC's
`output_max`) and R_target = R(delta_rot * 0.5 rad) R_ee. Each preset's parameters act on that implied target
exactly as `VariantExpert` acts on ManiSkill's absolute target: position noise (m) adds noise / 0.05 to the delta,
rotation noise (rad, random axis) left-multiplies the delta rotation; a detour bends p_target by a smooth bump; a
hesitation holds the current pose (zero delta, gripper as the expert says); the decoy heads for a point 15-30 cm
away at 3 cm per step; a stale step re-sends the previous executed command. The result is clipped to [-1, 1].
Noise for attempt k comes from numpy's generator seeded with variant_seed * 1_000_003 + k (k is the init state
until the init states wrap around), so an episode is reproduced by (init state, variant, variant seed, attempt).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_magic.data.convert_libero import (ACTION_NAMES, EE_TARGET, IMAGE_KEYS, LIBERO_FPS, STATE_NAMES, TCP_POSE,
                                               ee_columns)
from lerobot_magic.data.recorder import NEXT_DONE, NEXT_REWARD, NEXT_SUCCESS, DemoRecorder
from lerobot_magic.envs.libero import LIBERO_OBJECT, SUITE, agent_state, environment_state, libero_suite
from lerobot_magic.experts.variants import TeacherVariant, teacher_variant


OBS_STATE, OBS_ENV_STATE, ACTION = "observation.state", "observation.environment_state", "action"
ENV_STATE_NAMES = ["obj_x", "obj_y", "obj_z", "obj_qw", "obj_qx", "obj_qy", "obj_qz",
                   "basket_x", "basket_y", "basket_z"]
CAMERAS = {"image": IMAGE_KEYS["agentview_rgb"], "image2": IMAGE_KEYS["eye_in_hand_rgb"]}  # LiberoEnv's pixel keys
HOLD_STEPS = 5
STAND_IN = ("Scripted stand-ins for LIBERO's human-teleoperated demonstrations (which cannot be downloaded here): "
            "LiberoObjectExpert on privileged simulator state, degraded by the named TeacherVariant. "
            "Not LIBERO's released demos.")


def libero_object_task_count() -> int:
    return len(libero_suite().tasks)


class LiberoVariantTeacher:
    """`base` (a LiberoObjectExpert) degraded as `variant` says, on OSC_POSE delta commands (see the module doc).
    Call `reset(seed)` before each episode."""

    max_translation_per_step = 0.03  # m per step toward the decoy (as VariantExpert)

    def __init__(self, base, variant: TeacherVariant, variant_seed: int = 0, max_episode_steps: int = 280):
        self.base, self.variant, self.variant_seed = base, variant, variant_seed
        self.max_episode_steps = max_episode_steps
        self.name = base.name if variant.is_clean else f"{base.name}+{variant.name}"
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.base.reset()
        v = self.variant
        self.rng = np.random.default_rng((self.variant_seed * 1_000_003 + int(seed)) % (2**63))
        self.step, self.previous = 0, None
        self.detour_left, self.detour_dir, self.hesitate_left = 0, np.zeros(3), 0
        lo, hi = v.decoy_start
        self.decoy_step = int((lo + (hi - lo) * self.rng.random()) * self.max_episode_steps)
        self.decoy_angle = 2 * math.pi * self.rng.random()
        self.decoy_radius = v.decoy_distance[0] + (v.decoy_distance[1] - v.decoy_distance[0]) * self.rng.random()
        self.decoy = None

    def act(self, env) -> np.ndarray:
        command = np.asarray(self.base.act(env), dtype=np.float64)
        v, rng = self.variant, self.rng
        if v.is_clean:
            return command
        from lerobot_magic.experts.libero_object import libero_state

        scale = np.asarray(env._env.env.robots[0].controller.output_max, dtype=np.float64)  # (0.05,)*3 + (0.5,)*3
        ee = libero_state(env)["ee_pos"]
        move, turn, gripper = command[:3] * scale[:3], command[3:6] * scale[3:], command[6]  # p_target - ee; rotvec

        if v.decoy:
            if self.step == self.decoy_step and self.decoy is None:  # a point at the TCP's height, off to one side
                a = self.decoy_angle
                self.decoy = ee + self.decoy_radius * np.array([math.cos(a), math.sin(a), 0.0])
            if self.decoy is not None:
                toward = self.decoy - ee
                norm = np.linalg.norm(toward)
                move = toward * min(1.0, self.max_translation_per_step / max(norm, 1e-9))
                turn = np.zeros(3)
        if v.detour_prob > 0:
            direction = rng.standard_normal(3)
            if self.detour_left == 0 and rng.random() < v.detour_prob:
                self.detour_dir = direction / max(np.linalg.norm(direction), 1e-9)
                self.detour_left = v.detour_steps
            if self.detour_left > 0:
                phase = 1.0 - self.detour_left / v.detour_steps  # 0 -> 1 over the detour
                move = move + v.detour_size * math.sin(math.pi * phase) * self.detour_dir
                self.detour_left -= 1
        if v.hesitation_prob > 0:
            length = int(rng.integers(v.hesitation_steps[0], v.hesitation_steps[1] + 1))
            if self.hesitate_left == 0 and rng.random() < v.hesitation_prob:
                self.hesitate_left = length
            if self.hesitate_left > 0:  # hold the current pose; the gripper does what the expert asks
                move, turn = np.zeros(3), np.zeros(3)
                self.hesitate_left -= 1
        if v.position_noise > 0 or v.rotation_noise > 0:
            move = move + v.position_noise * rng.standard_normal(3)
            axis = rng.standard_normal(3)
            axis = axis / max(np.linalg.norm(axis), 1e-9)
            noise = Rotation.from_rotvec(axis * v.rotation_noise * rng.standard_normal())
            turn = (noise * Rotation.from_rotvec(turn)).as_rotvec()  # noise on the implied target rotation
        out = np.clip(np.concatenate([move / scale[:3], turn / scale[3:], [gripper]]), -1.0, 1.0)
        if v.stale_prob > 0 and rng.random() < v.stale_prob and self.previous is not None:
            out = self.previous.copy()  # a late controller: the previous command again
        self.previous = out
        self.step += 1
        return out


def _features(render: bool, image_size: int) -> dict:
    vector = lambda n, names: {"dtype": "float32", "shape": (n,), "names": names}  # noqa: E731
    flag = {"dtype": "bool", "shape": (1,), "names": None}
    features = {OBS_STATE: vector(8, STATE_NAMES), OBS_ENV_STATE: vector(10, ENV_STATE_NAMES),
                ACTION: vector(7, ACTION_NAMES),
                TCP_POSE: vector(7, ["x", "y", "z", "qw", "qx", "qy", "qz"]),
                EE_TARGET: vector(7, ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]),
                NEXT_REWARD: vector(1, None), NEXT_SUCCESS: dict(flag), NEXT_DONE: dict(flag)}
    if render:
        for key in CAMERAS.values():
            features[key] = {"dtype": "image", "shape": (image_size, image_size, 3),
                             "names": ["height", "width", "channel"]}
    return features


def run_episode(env, teacher: LiberoVariantTeacher, init_state: int, seed: int, max_steps: int, hold_steps: int,
                render: bool) -> dict:
    """One episode from init state `init_state` (noise seed `seed`): per-frame arrays and its success."""
    env.init_state_id = init_state
    obs, _ = env.reset(seed=init_state)
    teacher.reset(seed)
    columns = {OBS_STATE: [], OBS_ENV_STATE: [], ACTION: [], NEXT_SUCCESS: []}
    images = {key: [] for key in CAMERAS.values()} if render else {}
    streak = 0
    for _ in range(max_steps):
        columns[OBS_STATE].append(agent_state(obs))
        columns[OBS_ENV_STATE].append(environment_state(env))
        for name, key in CAMERAS.items() if render else ():
            images[key].append(np.ascontiguousarray(obs["pixels"][name][::-1, ::-1]))  # as LiberoProcessorStep
        action = np.asarray(teacher.act(env), dtype=np.float64)
        obs, _, _, _, info = env.step(action)
        success = bool(info["is_success"])
        columns[ACTION].append(action.astype(np.float32))
        columns[NEXT_SUCCESS].append(success)
        streak = streak + 1 if success else 0
        # LIBERO's step returns done = success; robosuite's own `done` (its 1000-step horizon) is what forbids
        # further steps, and the hold frames step on past the first success.
        if streak > hold_steps or env._env.env.done:
            break
    episode = {k: np.stack(v) for k, v in columns.items()}
    episode.update({k: np.stack(v) for k, v in images.items()})
    episode["success"] = bool(episode[NEXT_SUCCESS][-1])
    return episode


def collect_libero_object(task_id: int, num_demos: int, root: str | Path, repo_id: str | None = None,
                          variant: str | TeacherVariant = "clean", variant_seed: int = 0, render: bool = False,
                          image_size: int = 128, max_steps: int = 280, progress: bool = True,
                          hold_steps: int = HOLD_STEPS, max_attempts: int | None = None) -> dict:
    """Record `num_demos` scripted demos of libero_object task `task_id` into a new LeRobotDataset at `root`
    (see the module doc; these stand in for LIBERO's human demos and are labelled so). Staged beside `root` and
    renamed into place; nothing is left at `root` on failure, including too few kept episodes within
    `max_attempts` (default: one pass over the task's init states for the clean expert, which is deterministic,
    else 2 * num_demos + 10, wrapping around the init states with fresh noise). Returns a summary."""
    from tqdm.auto import tqdm

    from lerobot_magic.envs.libero import make_libero_object_env
    from lerobot_magic.experts.libero_object import LiberoObjectExpert

    variant = teacher_variant(variant) if isinstance(variant, str) else variant
    if not isinstance(variant, TeacherVariant):
        raise TypeError(f"variant must be a TeacherVariant preset name or a TeacherVariant; got {variant!r}")
    if variant.records != "executed":
        raise ValueError(f"variant {variant.name!r} records the expert's intended command (DART); the LIBERO "
                         "collection records what ran, so it supports only variants with records='executed'")
    root = Path(root).resolve()
    if root.exists():
        raise FileExistsError(f"Output dataset root {str(root)!r} already exists; remove it or choose another output")
    if num_demos < 1:
        raise ValueError(f"num_demos must be >= 1; got {num_demos}")
    if max_steps < 1 or hold_steps < 0:
        raise ValueError(f"max_steps must be >= 1 and hold_steps >= 0; got {max_steps}, {hold_steps}")
    num_tasks = libero_object_task_count()
    if not isinstance(task_id, int) or not 0 <= task_id < num_tasks:
        raise ValueError(f"task_id must be an integer in [0, {num_tasks - 1}] (libero_object has {num_tasks} tasks); "
                         f"got {task_id!r}")
    repo_id = repo_id or f"local/{root.name}"
    started = time.time()
    env = make_libero_object_env(task_id, render=render, size=image_size)
    bar = tqdm(total=num_demos, desc=f"libero_object[{task_id}] {variant.name}", unit="demo", disable=not progress)
    try:
        env._ensure_env()  # LiberoEnv builds the scene lazily (at once when rendering is off): time it here
        num_init = len(env._init_states)
        if max_attempts is None:
            max_attempts = num_init if variant.is_clean else 2 * num_demos + 10
        teacher = LiberoVariantTeacher(LiberoObjectExpert(), variant, variant_seed, max_steps)
        recorder = DemoRecorder(root, repo_id, _features(render, image_size), env.task_description, fps=LIBERO_FPS)
        with recorder:
            built = time.time()
            attempts, kept, frames = [], [], 0
            while len(kept) < num_demos and len(attempts) < max_attempts:
                k = len(attempts)
                t0 = time.time()
                ep = run_episode(env, teacher, k % num_init, k, max_steps, hold_steps, render)
                attempts.append({"attempt": k, "init_state": k % num_init, "success": ep["success"],
                                 "frames": len(ep[ACTION]), "seconds": round(time.time() - t0, 2)})
                if not (ep["success"] or variant.keep_failed):
                    bar.set_postfix(success=f"{sum(a['success'] for a in attempts)}/{len(attempts)}")
                    continue
                tcp_pose, ee_target = ee_columns(ep[OBS_STATE][:, :6], ep[ACTION])  # as convert_libero does
                T = len(ep[ACTION])
                done = np.zeros((T, 1), dtype=bool)
                done[-1] = True
                success = ep[NEXT_SUCCESS].reshape(T, 1)
                recorder.add_episode({**{k: v for k, v in ep.items() if k != "success"}, TCP_POSE: tcp_pose,
                                      EE_TARGET: ee_target, NEXT_REWARD: success.astype(np.float32),
                                      NEXT_SUCCESS: success, NEXT_DONE: done})
                kept.append({"episode_index": len(kept), **attempts[-1]})
                frames += T
                bar.update(1)
                bar.set_postfix(success=f"{sum(a['success'] for a in attempts)}/{len(attempts)}")
            if len(kept) < num_demos:
                raise RuntimeError(f"only {len(kept)}/{num_demos} demos kept after {len(attempts)} attempts "
                                   f"(max_attempts {max_attempts}) on libero_object task {task_id} with variant "
                                   f"{variant.name!r}; nothing was written. Raise max_attempts or use a variant that "
                                   "keeps failed episodes.")
            successes = sum(a["success"] for a in attempts)
            recorder.extra_info.update({
                "demonstrator": "scripted",
                "stand_in_for": "LIBERO human teleoperation demos",
                "label": STAND_IN,
                "env_id": f"{LIBERO_OBJECT}{task_id}",  # magic-train's and magic-finetune's --task
                "suite": SUITE, "task_id": task_id, "task": env.task, "task_description": env.task_description,
                "expert": teacher.name,
                "variant": variant.to_dict(), "variant_seed": variant_seed,
                "noise_seed": "numpy default_rng(variant_seed * 1_000_003 + attempt); attempt == init_state until "
                              "the init states wrap around",
                "env": "lerobot.envs.libero.LiberoEnv (hf-libero, robosuite 1.4), OSC_POSE relative, 20 Hz, hard "
                       f"resets, {'rendered' if render else 'no rendering'}",
                "action": "executed OSC_POSE delta command in [-1, 1]: xyz * 0.05 m, axis-angle * 0.5 rad (world "
                          "frame), gripper -1 open / +1 close",
                "observation.environment_state": "privileged: object position (3), object quaternion wxyz w>=0 (4), "
                                                 "basket contain-region position (3), world frame; not in LiberoEnv's obs",
                "max_steps": max_steps, "hold_steps": hold_steps, "max_attempts": max_attempts,
                "num_init_states": num_init,
                "init_states": [e["init_state"] for e in kept],
                "attempts": len(attempts), "successes": successes, "success_rate": successes / len(attempts),
                "episodes": kept,
                "skipped": [a for a in attempts if not (a["success"] or variant.keep_failed)],
            })
        rollout_seconds = sum(a["seconds"] for a in attempts)
        return {"root": str(root), "repo_id": repo_id, "task_id": task_id, "task": env.task_description,
                "variant": variant.name, "variant_seed": variant_seed, "episodes": len(kept),
                "successful_episodes": int(sum(e["success"] for e in kept)), "attempts": len(attempts),
                "success_rate": successes / len(attempts), "frames": frames,
                "init_states": recorder.extra_info["init_states"], "seconds": round(time.time() - started, 1),
                "build_seconds": round(built - started, 1),
                "seconds_per_episode": round(rollout_seconds / len(attempts), 2)}
    finally:
        bar.close()
        env.close()
