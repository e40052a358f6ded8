"""The game on an arm: `RobotSegmentEnv` speaks the game's env interface (`game/segment_env.py`) over one
arm, so `Game` plays the same loop, buffers and presets on a robot as in ManiSkill:

    the Brain's segment  -> the arm's adapter (IK, safety clamps) tick by tick at the arm's rate
    a human's takeover   -> the LeRobot teleoperator drives the follower, as in `lerobot-record`; the segment
                            is stored as executed (FK of the joint targets sent), flagged `intervention`,
                            and joins D_E through the game's takeover path (BC, the Muscle, Teacher positives)

Who drives is LeRobot's human-in-the-loop protocol: a teleoperator (or a second device: keyboard, gamepad)
whose `get_teleop_events()` reports `is_intervention`. It is read before every decision and on every tick:
when the human grabs control inside the Brain's segment, the segment ends at that tick (cut as
`max_steps` cuts it; the episode goes on) so the next decision is the human's at once, and a human
segment ends when the human lets go. `success` / `failure` / `terminate_episode` events end the episode
(success is rewarded 1, as ManiSkill's sparse reward), or a `success` callable does (a simulator's check).
A real arm cannot simulate the expert ahead: the oracle Teacher (A4) and DAgger's labels (A9) need a sim.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import torch

from lerobot_magic.robots.driver import TickReport

INTERVENTION, SUCCESS, FAILURE, TERMINATE = "is_intervention", "success", "failure", "terminate_episode"


def read_events(device) -> dict[str, bool]:
    """A teleoperator's events with LeRobot's `TeleopEvents` keys as plain strings (no device: none)."""
    if device is None:
        return {}
    return {getattr(k, "value", k): bool(v) for k, v in device.get_teleop_events().items()}


class RobotSegmentEnv:
    """One arm as the game's env (num_envs = 1).

    `arm`: an adapter (`SO101Adapter`) with `observe()` -> the policy's raw batch, `command(ee)` -> the
    Brain's target to the arm, and `follow(teleop_action)` -> the teleoperator's action sent to the arm,
    returning the executed pd_ee_pose target (7,). `teleop`: `get_action()` (e.g. `so101_leader`).
    `events`: what reports interventions and episode ends (default: the teleoperator itself).
    `reset_scene(seed)`: puts the scene back for a new episode (a person on a real arm; the sim resets).
    `on_close`: what `close()` releases (default nothing: the caller connected the arm, it disconnects it).
    `obs_keys`: what the env keeps of the arm's observation (None: every `observation.*` entry).
    """

    num_envs = 1

    def __init__(self, arm, teleop, obs_keys: list[str] | None, horizon: int, max_episode_steps: int,
                 reset_scene: Callable[[int], None], success: Callable[[], bool] | None = None, events=None,
                 hz: float = 30.0, realtime: bool = True, seed: int = 0, on_close: Callable[[], None] | None = None):
        if events is None and not hasattr(teleop, "get_teleop_events"):
            raise TypeError(f"{type(teleop).__name__} reports no interventions (no get_teleop_events()); pass "
                            "events=<a keyboard or gamepad teleoperator> so the human can take over")
        self.arm, self.teleop, self.events = arm, teleop, teleop if events is None else events
        self.obs_keys = None if obs_keys is None else list(obs_keys)  # None: every observation.* the arm reports
        self.horizon, self.max_episode_steps = horizon, max_episode_steps
        self.reset_scene, self.success_check = reset_scene, success
        self.hz, self.realtime, self.on_close = hz, realtime, on_close
        self.report = TickReport(hz)
        self.next_seed = seed
        self.episode_seed = seed
        self.episode_steps = 0
        self.success_once = False
        self.obs: dict[str, np.ndarray] = {}
        self.finished_episodes: list[dict] = []
        self._next_tick = time.monotonic()

    # ------------------------------------------------------------------ observations and episodes
    def _observe(self) -> dict[str, np.ndarray]:
        batch = self.arm.observe()
        if self.obs_keys is None:
            self.obs_keys = sorted(k for k in batch if k.startswith("observation."))
        missing = [k for k in self.obs_keys if k not in batch]
        if missing:
            raise KeyError(f"the policy reads {missing}, which the arm's observation lacks (it has {sorted(batch)})")
        out = {}
        for k in self.obs_keys:
            v = batch[k]
            if k.startswith("observation.images."):  # the adapter's floats in [0, 1] back to the env's uint8 HWC
                v = (v * 255.0).round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1)
            out[k] = v.cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)
        return out

    @property
    def next_seeds(self) -> list[int]:
        return [self.next_seed]

    def reset(self) -> dict[str, np.ndarray]:
        self.episode_seed, self.next_seed = self.next_seed, self.next_seed + 1
        self.reset_scene(self.episode_seed)
        self.episode_steps, self.success_once = 0, False
        self.obs = self._observe()
        self._next_tick = time.monotonic()
        return self.obs

    def human_takeover(self) -> np.ndarray:
        """(1,) bool: the human holds the arm now (asked before each decision)."""
        return np.array([read_events(self.events).get(INTERVENTION, False)])

    # ------------------------------------------------------------------ segments
    def run_segment(self, actions: np.ndarray, takeover: np.ndarray | None = None, max_steps: int | None = None):
        from lerobot_magic.game.segment_env import SegmentResult, repeat_last_target

        H = self.horizon
        human = bool(takeover is not None and takeover[0])
        executed = np.zeros((1, H, 7), dtype=np.float32)
        rewards = np.zeros((1, H), dtype=np.float32)
        success = np.zeros((1, H), dtype=bool)
        step_obs = {k: np.zeros((1, H, *v.shape[1:]), dtype=v.dtype) for k, v in self.obs.items()}
        steps, terminated, truncated = 0, False, False
        for k in range(min(H, max_steps or H)):
            events = read_events(self.events)
            if k > 0 and events.get(INTERVENTION, False) != human:
                break  # the human grabbed the arm (or let go): the next decision is theirs (or the Brain's)
            started = time.monotonic()
            for key, v in self.obs.items():
                step_obs[key][0, k] = v[0]
            if human:
                executed[0, k] = np.asarray(self.arm.follow(self.teleop.get_action()), dtype=np.float32)
            else:
                target = torch.as_tensor(actions[0, k], dtype=torch.float32)
                self.arm.command(target)
                executed[0, k] = target.numpy()
            self.obs = self._observe()
            self._next_tick = self.report.tick(started, self._next_tick, self.realtime)
            steps += 1
            self.episode_steps += 1
            events = read_events(self.events)
            succeeded = events.get(SUCCESS, False) or (self.success_check is not None and self.success_check())
            success[0, k] = succeeded
            rewards[0, k] = float(succeeded)
            self.success_once |= succeeded
            if succeeded or events.get(FAILURE, False) or events.get(TERMINATE, False):
                terminated = True
                break
            if self.episode_steps >= self.max_episode_steps:
                truncated = True
                break
        repeat_last_target(executed, np.array([steps]))
        result = SegmentResult(executed, rewards, success, np.array([steps]), np.array([terminated]),
                               np.array([truncated]), {k: v.copy() for k, v in self.obs.items()},
                               took_over=np.array([human]), step_obs=step_obs)
        if terminated or truncated:
            self.finished_episodes.append({"seed": self.episode_seed, "length": self.episode_steps,
                                           "success_once": self.success_once})
            self.reset()
        return result

    def expert_lookahead(self):
        raise RuntimeError("an arm cannot simulate the expert ahead of time: the oracle Teacher (A4) and "
                           "DAgger's labels (A9) need a simulator; on an arm use the human's takeovers")

    def drain_finished(self) -> list[dict]:
        out, self.finished_episodes = self.finished_episodes, []
        return out

    def close(self) -> None:
        if self.on_close is not None:  # otherwise the caller owns the arm and the teleoperator (it connected them)
            self.on_close()


# ---------------------------------------------------------------------------- a real arm from the command line
def wait_for_reset(seconds: float, what: str = "episode"):
    """`reset_scene` for a person at a real arm: time to put the scene back, as `lerobot-record`'s reset
    phase gives (`--dataset.reset_time_s`)."""

    def reset(seed: int) -> None:
        if seconds > 0:
            print(f"{what} {seed}: reset the scene ({seconds:.0f} s)", flush=True)
            time.sleep(seconds)

    return reset


def arm_evaluator(adapter, events, reset_scene: Callable[[int], None], max_episode_steps: int, hz: float = 30.0):
    """The game's evaluation on a real arm: `n_episodes` episodes of the policy alone through the 30 Hz
    `MagicDriver` (the loop `magic-drive` runs), each ended by the person's `success` / `failure` /
    `terminate_episode` event or by `max_episode_steps`; success is the person's `success`."""
    from lerobot_magic.robots.driver import MagicDriver

    def run(policy, preprocessor, postprocessor, n_episodes: int, seed: int) -> dict:
        policy.eval()
        driver = MagicDriver(policy, preprocessor, postprocessor, adapter.observe, adapter.command, hz=hz)
        successes = 0
        for episode in range(n_episodes):
            reset_scene(seed + episode)
            outcome = {"success": False}

            def ended() -> bool:
                e = read_events(events)
                outcome["success"] |= e.get(SUCCESS, False)
                return e.get(SUCCESS, False) or e.get(FAILURE, False) or e.get(TERMINATE, False)

            driver.run(max_episode_steps, done=ended)
            successes += int(outcome["success"])
        return {"success_once": successes / max(n_episodes, 1), "success_at_end": successes / max(n_episodes, 1),
                "n_episodes": n_episodes, "ticks": driver.report.summary() if n_episodes else {}}

    return run


def arm_game(robot_config, teleop_config, events_config, policy_config, obs_keys: list[str], task: str,
             max_episode_steps: int, reset_time_s: float, hz: float = 30.0, seed: int = 0, safety=None):
    """(env, evaluator) for `magic-finetune --robot.type=... --teleop.type=... [--events.type=...]`: the arm
    (`robots/arms.py`), the person's teleoperator, and what reports their takeovers and episode ends
    (`--events`, default the teleoperator itself: a leader arm reports none, so pair it with a keyboard),
    all built by LeRobot's factories and connected; the env's `close()` disconnects them."""
    from lerobot.teleoperators.utils import make_teleoperator_from_config

    from lerobot_magic.robots.arms import connect_arm, policy_cameras

    if teleop_config is None:
        raise ValueError("a game on an arm needs the person's device: --teleop.type=so101_leader (or keyboard_ee, "
                         "gamepad, ...) so they can take over")
    robot, adapter = connect_arm(robot_config, task, policy_cameras(policy_config), safety)
    devices = []

    def release() -> None:  # what the env's close() disconnects, or a failed setup leaves behind
        for device in devices:
            device.disconnect()
        robot.disconnect()

    try:
        teleop = make_teleoperator_from_config(teleop_config)
        teleop.connect()
        devices.append(teleop)
        events = None
        if events_config is not None:
            events = make_teleoperator_from_config(events_config)
            events.connect()
            devices.append(events)
        env = RobotSegmentEnv(adapter, teleop, obs_keys, policy_config.horizon, max_episode_steps,
                              reset_scene=wait_for_reset(reset_time_s), events=events, hz=hz, realtime=True, seed=seed,
                              on_close=release)
    except BaseException:
        release()
        raise
    return env, arm_evaluator(adapter, events or teleop, wait_for_reset(reset_time_s, "evaluation episode"),
                              max_episode_steps, hz)
