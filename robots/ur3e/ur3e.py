"""`UR3e`: a LeRobot `Robot` on ur_rtde that takes MAGIC's end-effector commands.

The policy (or a teleoperator) sends one pd_ee_pose target per tick (`command_hz`, 30 Hz); the UR
controller wants servoL targets at its own rate (500 Hz) or it moves in jerks. `ServoStreamer`, a thread,
closes that gap: it moves a commanded TCP pose toward the latest target under the configured TCP speed,
acceleration and angular-speed limits and streams it with servoL (`initPeriod` / `waitPeriod`, the loop
ur_rtde documents). Around it:
- targets outside the workspace box are clamped, every clamp counted (`robots/safety.py`);
- a target older than `command_timeout_s` (the caller stalled) stops the streaming with `servoStop`, so
  the arm holds where it is, counted as `stale_commands`; the next target resumes it. The controller's
  own watchdog (`setWatchdog`, kicked while holding) stops the program if this process dies altogether;
- a protective stop (or a stopped control script) ends the streaming; `send_action` then raises with
  what to do, and `recover()` unlocks it through the dashboard and re-uploads the control script;
- `freedrive(True)` puts the arm in teach mode for kinesthetic demonstrations.
Observations are the joints (rad), the TCP pose (xyz + wxyz, the project's `tcp_pose`) and the cameras.
"""

from __future__ import annotations

import logging
import threading
import time
from functools import cached_property

import torch
from lerobot.cameras import make_cameras_from_configs
from lerobot.robots.robot import Robot

from lerobot_magic import se3
from lerobot_magic.robots.driver import camera_batch
from lerobot_magic.robots.safety import ClampCounter
from lerobot_magic.robots.ur3e.arm import JOINTS, pd_ee_pose_to_rotvec_pose, rotvec_pose_to_tcp_pose
from lerobot_magic.robots.ur3e.config_ur3e import UR3eConfig

log = logging.getLogger(__name__)

ACTION_KEYS = ("x", "y", "z", "roll", "pitch", "yaw", "gripper")  # MAGIC's pd_ee_pose action names
TCP_KEYS = ("tcp.x", "tcp.y", "tcp.z", "tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz")


class RTDE:
    """The real ur_rtde interfaces (PyPI `ur_rtde`), built the way `FakeRTDE` builds its fakes."""

    def __init__(self):
        try:
            import dashboard_client
            import rtde_control
            import rtde_io
            import rtde_receive
        except ImportError as e:
            raise ImportError("the ur3e robot needs ur_rtde: pip install 'lerobot_policy_magic[ur3e]'") from e
        self._modules = (rtde_receive, rtde_control, rtde_io, dashboard_client)

    def receive(self, host: str, frequency: float):
        return self._modules[0].RTDEReceiveInterface(host, frequency)

    def control(self, host: str, frequency: float):
        return self._modules[1].RTDEControlInterface(host, frequency)

    def io(self, host: str):
        return self._modules[2].RTDEIOInterface(host)

    def dashboard(self, host: str):
        client = self._modules[3].DashboardClient(host)
        client.connect()
        return client


def rtde_for(host: str):
    """The interfaces to `host`: ur_rtde's, or for "fake" the in-process controller shared by everyone in
    this process who asks for it (the robot and a freedrive teleoperator see the same arm, as on a UR)."""
    if host == "fake":
        from lerobot_magic.robots.ur3e.fake_rtde import FakeRTDE

        return FakeRTDE.shared()
    return RTDE()


def pose_to_action(rotvec_pose: list[float], gripper: float) -> dict:
    """A UR pose [x, y, z, rx, ry, rz] -> the pd_ee_pose action dict (Euler XYZ on the project's roll branch)."""
    from lerobot_magic.segments import canonical_euler

    pose = torch.tensor([rotvec_pose], dtype=torch.float64)
    euler = se3.matrix_to_euler_xyz(se3.axis_angle_to_matrix(pose[:, 3:6]))
    action = canonical_euler(torch.cat([pose[:, :3], euler, torch.tensor([[gripper]], dtype=torch.float64)], dim=-1))[0]
    return {k: float(v) for k, v in zip(ACTION_KEYS, action)}


class ServoStreamer(threading.Thread):
    """Streams servoL targets toward the latest command at the servo rate, within the TCP limits."""

    def __init__(self, robot: "UR3e"):
        super().__init__(name="ur3e-servo", daemon=True)
        self.robot = robot
        cfg = robot.config
        self.dt = 1.0 / cfg.servo_hz
        self.command_period = 1.0 / cfg.command_hz
        self.lock = threading.Lock()
        self.target: tuple[torch.Tensor, torch.Tensor] | None = None  # (position, rotation matrix)
        self.target_time = 0.0
        self.position = self.rotation = None  # the commanded TCP pose being streamed
        self.velocity = torch.zeros(3, dtype=torch.float64)
        self.streaming = False
        self.fault: str | None = None
        self.missed_ticks = 0
        self.ticks = 0
        self._halt = threading.Event()
        self.paused = threading.Event()  # freedrive: stream nothing, keep the controller's watchdog fed

    def set_target(self, position: torch.Tensor, rotation: torch.Tensor) -> None:
        with self.lock:
            self.target, self.target_time = (position, rotation), time.monotonic()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2.0)

    def run(self) -> None:
        control, receive, cfg = self.robot.control, self.robot.receive, self.robot.config
        while not self._halt.is_set():
            start = control.initPeriod()
            tick_start = time.monotonic()
            if receive.isProtectiveStopped():
                self.fault = "protective stop"
                break
            if self.paused.is_set():
                self.streaming = False  # on resume, start again from wherever the hands left the arm
                control.kickWatchdog()
                control.waitPeriod(start)
                continue
            with self.lock:
                target, age = self.target, time.monotonic() - self.target_time
            if target is None or age > cfg.command_timeout_s:
                if self.streaming:
                    control.servoStop(4.0)
                    self.robot.clamps.record("stale_commands", f"no command for {age:.3f} s: servoStop, holding")
                    self.streaming = False
                control.kickWatchdog()  # holding on purpose: this process is alive, keep the program running
            else:
                if not self.streaming:  # (re)start from where the arm is
                    pose = torch.tensor(receive.getActualTCPPose(), dtype=torch.float64)
                    self.position, self.rotation = pose[:3], se3.axis_angle_to_matrix(pose[3:6])
                    self.velocity.zero_()
                    self.streaming = True
                self._step(*target)
                pose = torch.cat([self.position, se3.matrix_to_axis_angle(self.rotation)]).tolist()
                if not control.servoL(pose, 0.0, 0.0, self.dt, cfg.lookahead_time, cfg.gain):
                    self.fault = ("protective stop" if receive.isProtectiveStopped()
                                  else "the controller refused servoL (control script not running)")
                    break
            self.ticks += 1
            if time.monotonic() - tick_start > self.dt:
                self.missed_ticks += 1
            control.waitPeriod(start)
        self.streaming = False

    def _step(self, target_position: torch.Tensor, target_rotation: torch.Tensor) -> None:
        """One servo tick toward the target: reach it over a command period, within speed and acceleration."""
        cfg, dt = self.robot.config, self.dt
        error = target_position - self.position
        distance = float(error.norm())
        # Reach the target over one command period, no faster than the speed limit, and slow enough
        # to stop at it under the acceleration limit (v <= sqrt(2 a d)): no overshoot.
        speed = min(distance / self.command_period, cfg.max_tcp_speed, (2 * cfg.max_tcp_acceleration * distance) ** 0.5)
        wanted = error * (speed / distance) if distance > 0 else torch.zeros_like(error)
        change = wanted - self.velocity
        limit = cfg.max_tcp_acceleration * dt
        if change.norm() > limit:
            change = change * (limit / change.norm())
        self.velocity = self.velocity + change
        self.position = self.position + self.velocity * dt
        omega = se3.matrix_to_axis_angle(target_rotation @ self.rotation.T)  # base frame
        step = omega * min(1.0, dt / self.command_period)
        max_step = cfg.max_tcp_angular_speed * dt
        if step.norm() > max_step:
            step = step * (max_step / step.norm())
        self.rotation = se3.axis_angle_to_matrix(step) @ self.rotation


class UR3e(Robot):
    config_class = UR3eConfig
    name = "ur3e"

    def __init__(self, config: UR3eConfig, rtde=None):
        super().__init__(config)
        self.config = config
        self._rtde = rtde  # an RTDE-like factory; default: FakeRTDE for host "fake", else the real ur_rtde
        self.cameras = make_cameras_from_configs(config.cameras)
        self.receive = self.control = self.io = None
        self.clamps = ClampCounter("ur3e")
        self.streamer: ServoStreamer | None = None
        self.gripper_command = 1.0  # open

    @cached_property
    def observation_features(self) -> dict:
        cameras = {name: (c.height, c.width, 3) for name, c in self.config.cameras.items()}
        return {**{f"{j}.pos": float for j in JOINTS}, **{k: float for k in TCP_KEYS}, "gripper.pos": float, **cameras}

    @cached_property
    def action_features(self) -> dict:
        return {k: float for k in ACTION_KEYS}

    @property
    def is_connected(self) -> bool:
        return self.control is not None and self.control.isConnected() and all(c.is_connected for c in self.cameras.values())

    @property
    def is_calibrated(self) -> bool:
        return True  # factory-calibrated kinematics live in the controller

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def _factory(self):
        if self._rtde is None:
            self._rtde = rtde_for(self.config.host)
        return self._rtde

    def connect(self, calibrate: bool = True) -> None:
        from lerobot.utils.errors import DeviceAlreadyConnectedError

        if self.control is not None:
            raise DeviceAlreadyConnectedError(f"{self} already connected")
        cfg, rtde = self.config, self._factory()
        try:
            self.receive = rtde.receive(cfg.host, cfg.servo_hz)
            self.control = rtde.control(cfg.host, cfg.servo_hz)
            self.io = rtde.io(cfg.host) if cfg.gripper_digital_out is not None else None
        except RuntimeError as e:
            self.receive = self.control = None
            raise ConnectionError(f"ur3e: cannot reach the controller at {cfg.host!r}: {e}. Check the address, that "
                                  "the arm is powered on and released, and that remote control is enabled on the pendant") from e
        if self.receive.isProtectiveStopped():
            raise RuntimeError("ur3e: the arm is in a protective stop; clear it on the pendant (or robot.recover())")
        self.control.setWatchdog(cfg.controller_watchdog_hz)
        for camera in self.cameras.values():
            camera.connect()
        self._start_streaming()
        if cfg.freedrive:
            self.freedrive(True)
        log.info("%s connected to %s%s", self, cfg.host, " in freedrive" if cfg.freedrive else "")

    def _start_streaming(self) -> None:
        self.streamer = ServoStreamer(self)
        self.streamer.start()

    def _require_connected(self) -> None:
        from lerobot.utils.errors import DeviceNotConnectedError

        if self.control is None:
            raise DeviceNotConnectedError(f"{self} is not connected; call connect() first")

    def get_observation(self) -> dict:
        self._require_connected()
        q = self.receive.getActualQ()
        tcp = rotvec_pose_to_tcp_pose(torch.tensor([self.receive.getActualTCPPose()], dtype=torch.float64))[0]
        obs = {**{f"{j}.pos": float(v) for j, v in zip(JOINTS, q)}, **{k: float(v) for k, v in zip(TCP_KEYS, tcp)},
               "gripper.pos": self.gripper_command}
        for name, camera in self.cameras.items():
            obs[name] = camera.async_read()
        return obs

    def send_action(self, action: dict) -> dict:
        """One pd_ee_pose target {x, y, z, roll, pitch, yaw, gripper}; returns the target as streamed."""
        self._require_connected()
        missing = [k for k in ACTION_KEYS if k not in action]
        if missing:
            raise KeyError(f"ur3e action lacks {missing}; it takes {list(ACTION_KEYS)} (pd_ee_pose, metres and radians)")
        if self.config.freedrive:  # the operator moves the arm; the action is what they did (the teleop's pose)
            return {k: float(action[k]) for k in ACTION_KEYS}
        if self.streamer is None or self.streamer.fault or not self.streamer.is_alive() or self.streamer.paused.is_set():
            why = (self.streamer and self.streamer.fault) or "streaming is paused (freedrive, or stopped)"
            raise RuntimeError(f"ur3e: {why}. Clear the cause (pendant), then call robot.recover() before sending again")
        self.clamps.commands += 1
        command = torch.tensor([float(action[k]) for k in ACTION_KEYS], dtype=torch.float64)
        command[:3] = self.clamps.clamp("workspace", command[:3], torch.tensor(self.config.workspace_low, dtype=torch.float64),
                                        torch.tensor(self.config.workspace_high, dtype=torch.float64))
        command[6] = self.clamps.clamp("gripper_range", command[6:7], -1.0, 1.0)[0]
        pose = pd_ee_pose_to_rotvec_pose(command[None])[0]
        self.streamer.set_target(pose[:3], se3.axis_angle_to_matrix(pose[3:6]))
        if self.io is not None and (command[6] < 0) != (self.gripper_command < 0):
            self.io.setStandardDigitalOut(self.config.gripper_digital_out, bool(command[6] < 0))
        self.gripper_command = float(command[6])
        return {k: float(v) for k, v in zip(ACTION_KEYS, command)}

    def freedrive(self, enable: bool) -> None:
        """Teach mode on or off, for kinesthetic demonstrations. Streaming pauses meanwhile, but the
        streamer keeps kicking the controller's watchdog, which would otherwise stop the program (and
        teach mode with it)."""
        self._require_connected()
        if enable:
            self.streamer.paused.set()
            ok = self.control.teachMode()
        else:
            ok = self.control.endTeachMode()
            self.streamer.paused.clear()
        if not ok:
            raise RuntimeError(f"ur3e: the controller refused {'teachMode' if enable else 'endTeachMode'}")

    def recover(self) -> None:
        """After a protective stop: unlock it, re-upload the control script, stream again."""
        self._require_connected()
        self.streamer.stop()
        if self.receive.isProtectiveStopped():
            self._rtde.dashboard(self.config.host).unlockProtectiveStop()
        if not self.control.reuploadScript():
            raise RuntimeError("ur3e: reuploadScript failed; is the arm still stopped?")
        self.control.setWatchdog(self.config.controller_watchdog_hz)
        self._start_streaming()

    def status(self) -> dict:
        """Counters for the run's log: clamps, stale commands, servo ticks and missed ticks."""
        s = self.streamer
        return {**self.clamps.summary(), "servo_ticks": s.ticks if s else 0, "missed_servo_ticks": s.missed_ticks if s else 0,
                "fault": s.fault if s else None}

    def disconnect(self) -> None:
        self._require_connected()
        if self.streamer is not None:
            if self.streamer.paused.is_set():
                self.control.endTeachMode()
            self.streamer.stop()
        self.control.servoStop(4.0)
        self.control.stopScript()
        self.control.disconnect()
        self.receive.disconnect()
        for camera in self.cameras.values():
            camera.disconnect()
        log.info("%s disconnected: %s", self, self.status())
        self.control = self.receive = self.io = None


class UR3eAdapter:
    """The `ur3e` robot as MAGIC's driver sees it (robots/driver.py): the observation in the layout of a
    converted ur3e recording (`magic-convert ur3e`: joints and gripper as the state, the TCP pose apart,
    the cameras), and each end-effector target sent as it is (the robot streams and clamps it)."""

    def __init__(self, robot: UR3e, task: str, camera_keys: tuple[str, ...] = (), ee_step_m: float = 0.01):
        self.robot, self.task, self.camera_keys = robot, task, camera_keys
        self.ee_step_m = ee_step_m  # metres per unit of an end-effector teleoperator's delta (keyboard_ee, gamepad)

    def observe(self) -> dict:
        obs = self.robot.get_observation()
        state = [obs[f"{j}.pos"] for j in JOINTS] + [obs["gripper.pos"]]
        batch = {"observation.state": torch.tensor([state], dtype=torch.float32),
                 "observation.tcp_pose": torch.tensor([[obs[k] for k in TCP_KEYS]], dtype=torch.float32)}
        batch.update(camera_batch(obs, self.camera_keys))
        batch["task"] = [self.task]
        return batch

    def command(self, ee: torch.Tensor) -> None:
        self.robot.send_action({k: float(v) for k, v in zip(ACTION_KEYS, ee)})

    def follow(self, action: dict) -> torch.Tensor:
        """A person's teleoperator action sent to the arm during a takeover; returns the pd_ee_pose target it
        amounts to (7,), as streamed (after the robot's workspace clamp). Two kinds of teleoperator:
          absolute   {x, y, z, roll, pitch, yaw, gripper} (a pose teleoperator), sent as it is;
          deltas     LeRobot's end-effector teleoperators (keyboard_ee, gamepad): {delta_x, delta_y, delta_z}
                     in [-1, 1] times `ee_step_m` onto the present TCP, orientation held, and `gripper`
                     0 close / 1 stay / 2 open."""
        if all(k in action for k in ACTION_KEYS):
            target = {k: float(action[k]) for k in ACTION_KEYS}
        elif all(f"delta_{c}" in action for c in "xyz"):
            obs = self.robot.get_observation()
            rotation = se3.quaternion_to_matrix(torch.tensor([[obs[k] for k in TCP_KEYS[3:]]], dtype=torch.float64))
            roll, pitch, yaw = (float(v) for v in se3.matrix_to_euler_xyz(rotation)[0])
            gripper = {0: -1.0, 2: 1.0}.get(int(round(float(action.get("gripper", 1)))), self.robot.gripper_command)
            target = {**{c: obs[f"tcp.{c}"] + self.ee_step_m * float(action[f"delta_{c}"]) for c in "xyz"},
                      "roll": roll, "pitch": pitch, "yaw": yaw, "gripper": gripper}
        else:
            raise KeyError(f"the teleoperator's action {sorted(action)} is neither a pose {list(ACTION_KEYS)} nor "
                           "end-effector deltas (delta_x, delta_y, delta_z[, gripper])")
        sent = self.robot.send_action(target)
        return torch.tensor([sent[k] for k in ACTION_KEYS], dtype=torch.float32)

    def summary(self) -> dict:
        return self.robot.status()
