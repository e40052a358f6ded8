"""Scripted pick-and-place expert for LIBERO-Object ("pick up the X and place it in the basket") in LeRobot's
`libero` env (`lerobot.envs.libero.LiberoEnv`, OSC_POSE, `control_mode="relative"`).

It reads the simulator's true state, not the observation. From a LiberoEnv `env` (after its first reset):

  inner = env._env.env                          LeRobot LiberoEnv -> LIBERO OffScreenRenderEnv -> the BDDL problem
                                                (a robosuite env, `Libero_Floor_Manipulation` for libero_object)
  obj, basket = inner.obj_of_interest           the BDDL's :obj_of_interest, e.g. ["alphabet_soup_1", "basket_1"]
  site = inner.robots[0].eef_site_id            "gripper0_grip_site", the point OSC controls (raw obs robot0_eef_pos)
  ee position / rotation                        inner.sim.data.site_xpos[site], site_xmat[site].reshape(3, 3)
  object position                               inner.sim.data.body_xpos[inner.obj_body_id[obj]]
  basket target                                 inner.sim.data.get_site_xpos(f"{basket}_contain_region"): the box
                                                the goal `(In obj basket_contain_region)` tests the object's origin in

All in the world frame (floor at z = 0), which is also OSC's delta frame. Actions: (dx, dy, dz) scaled by the
controller's `output_max` (0.05 m per unit), world-frame axis-angle (0.5 rad per unit), gripper -1 open, +1 close.

Phases: APPROACH above the object, DESCEND to its centre, CLOSE, LIFT, CARRY over the basket, LOWER, RELEASE,
RETREAT. A reset expert reads its phase from the scene at its first step (`_resume`): from an episode's start that
is APPROACH, as before; from a state the Learner reached (an expert lookahead in the game, a takeover mid-episode)
it carries on from there (a held object is carried, not dropped to approach it again). The gripper's default
top-down yaw closes the fingers along world y, across the narrow side of every
libero_object item as it lies in its init states (e.g. the cream cheese box: 8.1 cm along x, 4.3 cm along y), so
the orientation is simply held. Success over init states: docs/results/libero_expert_success.json.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# Tool z down, fingers closing along world y: LIBERO's Panda starts (within 3 degrees) in this pose.
TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
OPEN, CLOSE = -1.0, 1.0

APPROACH, DESCEND, CLOSING, LIFT, CARRY, LOWER, RELEASE, RETREAT = range(8)
PHASES = ("approach", "descend", "close", "lift", "carry", "lower", "release", "retreat")


def libero_state(env) -> dict[str, np.ndarray]:
    """The privileged state the expert needs, world frame, from LeRobot's LiberoEnv (see the module docstring)."""
    inner = env._env.env
    obj, basket = inner.obj_of_interest[:2]
    data, site = inner.sim.data, inner.robots[0].eef_site_id
    return {
        "ee_pos": np.array(data.site_xpos[site]),
        "ee_rot": np.array(data.site_xmat[site]).reshape(3, 3),
        "obj_pos": np.array(data.body_xpos[inner.obj_body_id[obj]]),
        "basket_pos": np.array(data.get_site_xpos(f"{basket}_contain_region")),
    }


class LiberoObjectExpert:
    name = "libero_object_pick_place"

    hover = 0.10  # m above the object's origin before descending: clears every libero_object item
    finger_reach = 0.03  # m from the grip site up to the palm (it stops at 3.6 cm below a bottle's top)
    grasp_min_z = 0.015  # grip site no lower than this, so the fingertips do not dig into the floor
    carry_z = 0.30  # grip site height while carrying: the salad dressing (14.6 cm) clears the basket rim (15 cm)
    release_above_rim = 0.05  # m between the held object's bottom and the basket's rim when opening
    basket_rim_z = 0.15  # m, top of the basket's collision geometry (measured, the same in every task)
    tolerance = 0.01  # m, position error that ends a move
    close_steps = 12  # the Panda's fingers close in ~10 steps at 20 Hz
    release_steps = 10
    phase_timeout = 80  # a move that cannot finish (e.g. blocked by the floor) moves on anyway
    drop_distance = 0.04  # m the object may drift from its grasp offset before it counts as dropped
    # a resumed expert that finds the object already held has not seen it rest: its half height if not told
    default_half_height = 0.04
    in_basket_radius = 0.05  # m, object origin to the basket's contain region (xy) that counts as placed

    def __init__(self):
        self.reset()

    def reset(self, rest_z: float | None = None) -> None:
        """Forget the episode. `rest_z`: the object's origin height as it rested when the episode began, which
        LOWER needs once the object is held and a resumed expert cannot have seen (default_half_height if None)."""
        self.phase, self.steps = APPROACH, 0
        self.resume, self.rest_z = True, rest_z  # the phase is read from the scene at the next act
        self.grasp_xy = None  # where it grasped: LIFT rises straight up from there
        self.offset = None  # object minus grip site at the grasp, to notice a drop
        self.half_height = 0.0  # the object's origin is its centre: its height when resting on the floor

    def _resume(self, env, s: dict[str, np.ndarray]) -> None:
        """The phase the scene is in, for an expert that did not play the episode so far. Held (the gripper's
        command closing, both pads on the object): LOWER over the basket, else LIFT below the carry height,
        else CARRY. Not held: RETREAT once the object is in the basket, DESCEND with the hand open right above the
        object, else APPROACH (an episode's start)."""
        ee, obj, basket = s["ee_pos"], s["obj_pos"], s["basket_pos"]
        inner = env._env.env
        gripper = inner.robots[0].gripper
        closing = float(gripper.current_action[1]) > 0  # robosuite integrates the command: [-a, a], a > 0 closing
        # both finger pads touching the object (robosuite's own grasp test, which its rewards use)
        touching = inner._check_grasp(gripper=gripper, object_geoms=inner.objects_dict[inner.obj_of_interest[0]])
        if closing and touching:
            self.offset = obj - ee
            self.half_height = self.rest_z if self.rest_z is not None else self.default_half_height
            self.grasp_xy = ee[:2].copy()
            over_basket = np.linalg.norm(obj[:2] - basket[:2]) < 1.5 * self.tolerance
            self.phase = LOWER if over_basket else (LIFT if ee[2] < self.carry_z - 2 * self.tolerance else CARRY)
        elif np.linalg.norm(obj[:2] - basket[:2]) < self.in_basket_radius:
            self.phase = RETREAT
        elif not closing and np.linalg.norm(ee[:2] - obj[:2]) < 2 * self.tolerance and ee[2] < obj[2] + self.hover:
            self.phase = DESCEND
        else:
            self.phase = APPROACH

    def _next(self, phase: int) -> None:
        self.phase, self.steps = phase, 0

    def act(self, env) -> np.ndarray:
        """The (7,) OSC_POSE delta action for the env's current state."""
        s = libero_state(env)
        if self.resume:
            self._resume(env, s)
            self.resume = False
        ee, obj, basket = s["ee_pos"], s["obj_pos"], s["basket_pos"]
        held = self.offset is not None and np.linalg.norm(obj - ee - self.offset) < self.drop_distance
        if self.phase in (LIFT, CARRY, LOWER) and not held:  # dropped it: open and start over
            self.reset()
        self.steps += 1
        timed_out = self.steps > self.phase_timeout
        gripper = OPEN
        # Grasp at the object's centre (its origin: 2 * origin z is its top when it stands on the floor), but no
        # deeper than `finger_reach` below its top, where the palm would hit a tall bottle's cap.
        grasp_z = max(obj[2], 2 * obj[2] - self.finger_reach, self.grasp_min_z)
        grasp = np.array([obj[0], obj[1], grasp_z])

        if self.phase == APPROACH:
            target = grasp + [0.0, 0.0, self.hover]
            if np.linalg.norm(ee[:2] - obj[:2]) > 0.03:  # cross at no lower than now: the fingers sweep nothing
                target[2] = max(target[2], ee[2])
            if self._reached(ee, target, 2 * self.tolerance) or timed_out:
                self._next(DESCEND)
        elif self.phase == DESCEND:
            target = grasp
            if self._reached(ee, target, self.tolerance) or timed_out:
                self.grasp_xy = ee[:2].copy()
                self._next(CLOSING)
        elif self.phase == CLOSING:
            target, gripper = np.array([*self.grasp_xy, grasp[2]]), CLOSE
            if self.steps >= self.close_steps:
                self.offset, self.half_height = obj - ee, obj[2]
                self._next(LIFT)
        elif self.phase == LIFT:
            target, gripper = np.array([*self.grasp_xy, self.carry_z]), CLOSE
            if self._reached(ee, target, 2 * self.tolerance) or timed_out:
                self._next(CARRY)
        elif self.phase in (CARRY, LOWER):
            # move so that the object, not the grip site, ends over the basket's centre
            xy = ee[:2] + basket[:2] - obj[:2]
            z = self.carry_z
            if self.phase == LOWER:  # bring the held object's bottom to a little above the rim
                z = ee[2] + self.basket_rim_z + self.release_above_rim - (obj[2] - self.half_height)
            target, gripper = np.array([xy[0], xy[1], z]), CLOSE
            if self._reached(ee, target, 1.5 * self.tolerance) or timed_out:
                self._next(LOWER if self.phase == CARRY else RELEASE)
        elif self.phase == RELEASE:
            target = ee.copy()
            if self.steps >= self.release_steps:
                self._next(RETREAT)
        else:  # RETREAT: rise clear of the basket and wait for the object to settle
            target = np.array([ee[0], ee[1], self.carry_z])
        return self._command(env, ee, s["ee_rot"], target, gripper)

    @staticmethod
    def _reached(ee: np.ndarray, target: np.ndarray, tolerance: float) -> bool:
        return bool(np.linalg.norm(target - ee) < tolerance)

    @staticmethod
    def _command(env, ee, ee_rot, target, gripper) -> np.ndarray:
        """Proportional step to `target` in OSC's delta units, top-down orientation held, clipped to [-1, 1]."""
        scale = np.asarray(env._env.env.robots[0].controller.output_max, dtype=float)  # (0.05,)*3 + (0.5,)*3
        rotation_error = Rotation.from_matrix(TOP_DOWN @ ee_rot.T).as_rotvec()  # world frame, as OSC applies it
        action = np.concatenate([(target - ee) / scale[:3], rotation_error / scale[3:], [gripper]])
        return np.clip(action, -1.0, 1.0)


def rollout(env, expert: LiberoObjectExpert, init_state: int, max_steps: int = 280) -> int | None:
    """Run `expert` from the suite's init state `init_state` (LiberoEnv's reset settles it for 10 no-op steps);
    the number of steps to the env's own `is_success` (LIBERO's `_check_success`), or None within `max_steps`
    (280: LeRobot's libero_object budget)."""
    env.init_state_id = init_state
    env.reset(seed=init_state)
    expert.reset()
    for t in range(max_steps):
        _, _, terminated, _, info = env.step(expert.act(env))
        if info["is_success"]:
            return t + 1
        if terminated:
            return None
    return None
