"""UR3e: DH kinematics, the ur_rtde fake against the real binding's signatures and documented behaviour,
and the `ur3e` LeRobot robot streaming, clamping, watching and recovering against the fake controller."""

import inspect
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_magic import se3
from lerobot_magic.robots.ur3e import UR3e, UR3eConfig
from lerobot_magic.robots.ur3e.arm import ur3e_kinematics
from lerobot_magic.robots.ur3e.fake_rtde import (
    FakeDashboardClient,
    FakeRTDE,
    FakeRTDEControlInterface,
    FakeRTDEIOInterface,
    FakeRTDEReceiveInterface,
    FakeURController,
    dh_forward,
)


def test_dh_chain_matches_the_controllers_own_kinematics_and_ur_zero_pose():
    kinematics = ur3e_kinematics(tcp_offset=(0.0, 0.0, 0.05))
    rng = np.random.default_rng(0)
    for q in rng.uniform(-math.pi, math.pi, size=(20, 6)):
        T, _ = dh_forward(q, (0.0, 0.0, 0.05))
        np.testing.assert_allclose(kinematics.forward(torch.tensor(q)[None])[0].numpy(), T, atol=1e-6)
    # UR's DH table: at q = 0 the flange sits at (-(a2 + a3), -(d4 + d6), d1 - d5).
    flange = ur3e_kinematics().tcp_pose(torch.zeros(1, 6))[0, :3].numpy()
    np.testing.assert_allclose(flange, [-0.45675, -0.22315, 0.0665], atol=1e-6)


def test_six_joints_reach_position_and_orientation():
    kinematics = ur3e_kinematics()
    torch.manual_seed(0)
    q = (torch.rand(100, 6, dtype=torch.float64) * 2 - 1) * 2.5
    result = kinematics.inverse(kinematics.forward(q), q + 0.05 * torch.randn_like(q))
    assert result.position_error.max() < 1e-4 and result.rotation_error.max() < 1e-3


def _signature(doc: str) -> list[tuple[str, bool]]:
    """(name, positional_only) of each parameter after self in a pybind11 docstring's first line."""
    params = re.search(r"\((.*)\)", doc.splitlines()[0]).group(1).split(", ")[1:]
    names = [p.split(":")[0].strip() for p in params]
    return [(n, bool(re.fullmatch(r"arg\d+", n))) for n in names]


FAKES = {"rtde_control.RTDEControlInterface": FakeRTDEControlInterface,
         "rtde_receive.RTDEReceiveInterface": FakeRTDEReceiveInterface,
         "rtde_io.RTDEIOInterface": FakeRTDEIOInterface,
         "dashboard_client.DashboardClient": FakeDashboardClient}


@pytest.mark.parametrize("real_name", sorted(FAKES))
def test_the_fake_has_the_real_bindings_methods_and_arguments(real_name):
    module_name, class_name = real_name.split(".")
    real = getattr(pytest.importorskip(module_name), class_name)
    fake = FAKES[real_name]
    methods = [m for m in dir(fake) if not m.startswith("_")]
    for method in methods:
        assert hasattr(real, method), f"{real_name} has no {method}: the fake invents it"
        expected = _signature(getattr(real, method).__doc__)
        params = list(inspect.signature(getattr(fake, method)).parameters.values())[1:]
        assert len(params) == len(expected), f"{method}: fake takes {params}, real {expected}"
        for param, (name, positional_only) in zip(params, expected):
            assert (param.kind == inspect.Parameter.POSITIONAL_ONLY) == positional_only, f"{method}({param.name}) vs {name}"
            if not positional_only:
                assert param.name == name, f"{method}: fake names {param.name!r}, real {name!r}"


def _fake():
    controller = FakeURController()
    return controller, FakeRTDEReceiveInterface(controller), FakeRTDEControlInterface(controller)


def test_fake_rejects_what_ur_rtde_rejects():
    controller, receive, control = _fake()
    pose = receive.getActualTCPPose()
    with pytest.raises(ValueError, match=re.escape("The value is not within [0.03;0.2]")):
        control.servoL(pose, 0.0, 0.0, 0.002, 0.02, 300.0)
    with pytest.raises(ValueError, match="considered NaN"):
        control.servoL(pose, 0.0, 0.0, 0.002, 0.1, float("nan"))
    with pytest.raises(TypeError):
        control.servoL(pose, 0.0, 0.0, 0.002, lookahead_time=0.1, gain=300.0)
    assert control.servoL(pose, 0.0, 0.0, 0.002, 0.1, 300.0) is True
    jump = list(pose)
    jump[0] += 0.2  # 20 cm in 2 ms: the joints would need far more than their speed limits
    assert control.servoL(jump, 0.0, 0.0, 0.002, 0.1, 300.0) is True  # non-blocking: sent, then the arm stops
    assert receive.isProtectiveStopped() and "speed" in controller.events[-1]
    assert control.servoL(pose, 0.0, 0.0, 0.002, 0.1, 300.0) is False  # never raises while stopped
    assert control.reuploadScript() is False  # not before the stop is unlocked
    FakeDashboardClient(controller).unlockProtectiveStop()
    assert control.reuploadScript() and control.isProgramRunning()
    control.stopScript()
    assert control.servoL(pose, 0.0, 0.0, 0.002, 0.1, 300.0) is False
    assert control.getInverseKinematics([5.0, 0.0, 0.0, 0.0, 0.0, 0.0]) == []  # out of reach: [] not an exception


def test_fake_arm_tracks_at_joint_speed_and_holds_the_last_target():
    now = [0.0]
    controller = FakeURController(clock=lambda: now[0])
    control = FakeRTDEControlInterface(controller)
    target = list(controller.q)
    target[0] += 0.5
    assert control.servoJ(target, 0.0, 0.0, 0.5, 0.1, 300.0)
    now[0] += 0.1  # base joint: pi rad/s
    controller.advance()
    assert controller.q[0] == pytest.approx(0.1 * math.pi)
    now[0] += 1.0  # no further commands: the script's servo thread keeps the last target
    controller.advance()
    assert controller.q[0] == pytest.approx(0.5)
    control.setWatchdog(10.0)
    now[0] += 0.5  # commands stopped for longer than 1 / 10 s
    assert not control.isProgramRunning() and "watchdog" in controller.events[-1]


@pytest.fixture
def robot(tmp_path):
    fake = FakeRTDE()
    config = UR3eConfig(host="fake", calibration_dir=Path(tmp_path), servo_hz=250.0, command_timeout_s=0.25)
    robot = UR3e(config, rtde=fake)
    robot.connect()
    yield robot, fake.controller
    if robot.control is not None:
        robot.disconnect()


def _target(robot, dx=0.0, dy=0.0, dz=0.0) -> dict:
    obs = robot.get_observation()
    euler = se3.matrix_to_euler_xyz(se3.quaternion_to_matrix(torch.tensor([[obs[f"tcp.q{c}"] for c in "wxyz"]])))[0]
    return {"x": obs["tcp.x"] + dx, "y": obs["tcp.y"] + dy, "z": obs["tcp.z"] + dz,
            "roll": float(euler[0]), "pitch": float(euler[1]), "yaw": float(euler[2]), "gripper": 1.0}


def _drive(robot, action, seconds):
    for _ in range(int(seconds * 30)):
        robot.send_action(action)
        time.sleep(1 / 30)


def test_robot_is_registered_with_lerobot(tmp_path):
    from lerobot.robots.config import RobotConfig
    from lerobot.robots.utils import make_robot_from_config

    assert RobotConfig.get_choice_class("ur3e") is UR3eConfig
    robot = make_robot_from_config(UR3eConfig(host="fake", calibration_dir=Path(tmp_path)))
    assert isinstance(robot, UR3e)
    assert list(robot.action_features) == ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
    assert "tcp.qw" in robot.observation_features and "wrist3.pos" in robot.observation_features


def test_robot_streams_to_the_target_within_the_tcp_speed_limit(robot):
    robot, controller = robot
    action = _target(robot, dx=0.08, dz=-0.04)
    _drive(robot, action, 1.5)
    obs = robot.get_observation()
    assert abs(obs["tcp.x"] - action["x"]) < 1e-3 and abs(obs["tcp.z"] - action["z"]) < 1e-3
    times, poses = zip(*controller.servo_log)
    positions, times = np.array(poses)[:, :3], np.array(times)
    speeds = np.linalg.norm(np.diff(positions, axis=0), axis=1) / (1.0 / robot.config.servo_hz)
    assert speeds.max() <= robot.config.max_tcp_speed * 1.001  # per streamed step, at the nominal servo period
    assert not controller.events and robot.status()["servo_ticks"] > 0


def test_robot_clamps_the_workspace_and_holds_when_commands_go_stale(robot):
    robot, controller = robot
    action = _target(robot)
    action["z"] = -0.3  # into the table
    sent = robot.send_action(action)
    assert sent["z"] == robot.config.workspace_low[2] and robot.clamps.counts["workspace"] == 1
    _drive(robot, _target(robot, dz=0.01), 0.3)
    time.sleep(0.6)  # the caller stalls
    assert robot.clamps.counts["stale_commands"] >= 1 and not robot.streamer.streaming
    held = list(controller.q)
    time.sleep(0.1)
    assert controller.q == held
    _drive(robot, _target(robot, dy=0.01), 0.5)  # the next command resumes streaming
    assert robot.streamer.streaming


def test_robot_stops_on_a_protective_stop_and_recovers(robot):
    robot, controller = robot
    _drive(robot, _target(robot, dx=0.01), 0.2)
    controller.protective_stop("test: collision")
    time.sleep(0.1)
    with pytest.raises(RuntimeError, match="protective stop"):
        robot.send_action(_target(robot))
    robot.recover()
    _drive(robot, _target(robot, dx=0.01), 0.3)
    assert robot.streamer.fault is None and controller.runtime_state == 2


def test_robot_freedrive_follows_the_hand(robot):
    robot, controller = robot
    robot.freedrive(True)
    assert controller.teach
    controller.q[0] += 0.2  # the operator moves the arm
    assert robot.get_observation()["base.pos"] == pytest.approx(controller.q[0])
    with pytest.raises(RuntimeError, match="paused"):
        robot.send_action(_target(robot))
    time.sleep(0.3)  # longer than the controller's watchdog period: the paused streamer keeps it fed
    assert controller.runtime_state == 2 and controller.teach
    robot.freedrive(False)
    _drive(robot, _target(robot), 0.2)
    assert robot.streamer.streaming


def test_robot_errors_name_what_is_wrong(tmp_path):
    class Unreachable(FakeRTDE):
        def receive(self, host, frequency):
            raise RuntimeError(f"Error: Could not connect to: {host} at 30004, verify the IP")

    robot = UR3e(UR3eConfig(host="10.0.0.9", calibration_dir=Path(tmp_path)), rtde=Unreachable())
    with pytest.raises(ConnectionError, match="10.0.0.9"):
        robot.connect()
    robot = UR3e(UR3eConfig(host="fake", calibration_dir=Path(tmp_path)))
    robot.connect()
    try:
        with pytest.raises(KeyError, match="yaw"):
            robot.send_action({"x": 0.0, "y": 0.0, "z": 0.2})
    finally:
        robot.disconnect()
    with pytest.raises(ValueError, match="lookahead_time"):
        UR3eConfig(host="fake", lookahead_time=0.5)


@pytest.fixture(scope="module")
def ur3e_run(tmp_path_factory):
    """lerobot-record itself, with the ur3e robot in freedrive and the ur3e_freedrive teleoperator (both on
    the in-process fake arm), then magic-convert ur3e and two magic-train steps."""
    import os
    import subprocess
    import sys

    from lerobot_magic.data.convert_robots import convert_ur3e
    from lerobot_magic.scripts.train import TrainConfig, train

    tmp_path = tmp_path_factory.mktemp("ur3e_run")
    record = [str(Path(sys.executable).parent / "lerobot-record"), "--robot.type=ur3e", "--robot.host=fake",
              "--robot.freedrive=true", f"--robot.calibration_dir={tmp_path / 'cal'}", "--teleop.type=ur3e_freedrive",
              "--teleop.host=fake", f"--teleop.calibration_dir={tmp_path / 'cal'}", "--dataset.repo_id=local/ur3e_demo",
              f"--dataset.root={tmp_path / 'rec'}", "--dataset.num_episodes=2", "--dataset.episode_time_s=1",
              "--dataset.reset_time_s=0", "--dataset.single_task=Pick up the cube.", "--dataset.push_to_hub=false",
              "--dataset.fps=10", "--display_data=false"]
    proc = subprocess.run(record, capture_output=True, text=True, timeout=300, env=dict(os.environ, HF_HUB_OFFLINE="1"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = convert_ur3e(tmp_path / "rec", tmp_path / "magic")
    result = train(TrainConfig(dataset_root=tmp_path / "magic", dataset_repo_id="local/magic", output_dir=tmp_path / "train",
                               steps=2, batch_size=8, eval_episodes=0, progress=False))
    return {"root": tmp_path, "conversion": summary, "train": result}


def test_kinesthetic_demos_with_lerobot_record_then_magic_trains_on_them(ur3e_run):
    """The recording, its conversion and the training of the fixture above, then the checkpoint driving the
    (fake) arm at 30 Hz through magic-drive."""
    import json

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    tmp_path, summary, result = ur3e_run["root"], ur3e_run["conversion"], ur3e_run["train"]
    info = json.loads((tmp_path / "rec" / "meta" / "info.json").read_text())
    assert info["features"]["action"]["names"] == ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
    assert summary["episodes"] == 2 and summary["rewards_added"]
    frame = LeRobotDataset("local/magic", root=tmp_path / "magic")[0]
    controller_pose = FakeURController()  # the fake arm starts at HOME_Q and nobody moved it
    expected = torch.tensor(controller_pose.tcp_pose(), dtype=torch.float64)
    np.testing.assert_allclose(frame["observation.tcp_pose"][:3].numpy(), expected[:3].numpy(), atol=1e-5)
    np.testing.assert_allclose(frame["action"][:3].numpy(), expected[:3].numpy(), atol=1e-5)  # the pose it was held at
    assert frame["observation.state"].shape == (7,)  # six joints and the gripper
    assert result["steps"] == 2

    from lerobot_magic.scripts.drive import main as drive

    before = FakeRTDE.shared().controller.servo_commands
    summary = drive([f"--policy_path={result['checkpoint']}", "--robot.type=ur3e", "--robot.host=fake",
                     f"--robot.calibration_dir={tmp_path / 'cal'}", "--ticks=15"])
    assert summary["ticks"]["ticks"] == 15 and summary["arm"]["commands"] == 15
    assert FakeRTDE.shared().controller.servo_commands > before  # the targets were streamed with servoL


def test_magic_finetune_plays_on_the_fake_ur3e_with_a_persons_takeovers(ur3e_run, tmp_path):
    """`magic-finetune --robot.type=ur3e --teleop.type=...`: LeRobot's factories build the arm (here the in-process
    fake controller) and the person's end-effector teleoperator (scripted: LeRobot's Teleoperator interface and
    keyboard_ee's action layout); when they take over, their deltas drive the arm through `UR3eAdapter.follow`,
    and those segments are flagged and join D_E; evaluation runs on the arm and ends on the person's success."""
    import arm_helpers  # noqa: F401  (registers --teleop.type=scripted_person)

    from lerobot_magic.game.config import GameConfig
    from lerobot_magic.game.loop import Game
    from lerobot_magic.robots.arms import register_devices
    from lerobot_magic.scripts.cli import parse_config

    register_devices()
    root = ur3e_run["root"]
    args = [f"--policy.path={ur3e_run['train']['checkpoint']}", f"--dataset_root={root / 'magic'}",
            "--dataset_repo_id=local/magic", "--robot.type=ur3e", "--robot.host=fake",
            f"--robot.calibration_dir={root / 'cal'}", "--teleop.type=scripted_person", "--teleop.intervene_from=12",
            "--teleop.intervene_for=24", "--teleop.success_at=5", "--env.task=Pick up the cube.",
            "--env.max_episode_steps=20", "--env.reset_time_s=0", "--preset=A1", "--env_steps=40", "--learning_starts=8",
            "--batch_size=8", "--eval_episodes=1", "--rerun=off", "--progress=false"]
    with pytest.raises(ValueError, match="needs the person's device"):
        parse_config(GameConfig, "magic-finetune", [a for a in args if not a.startswith("--teleop")]
                     + [f"--output_dir={tmp_path / 'refused'}"]).validate()
    cfg = parse_config(GameConfig, "magic-finetune", args + [f"--output_dir={tmp_path / 'game'}"])
    before = FakeRTDE.shared().controller.servo_commands
    game = Game(cfg)
    person = game.env.teleop
    demo_rows = len(game.expert_buffer)
    arm = game.env.arm
    followed = []  # (the TCP xyz the adapter read, the target it streamed) for each of the person's actions
    real_follow, real_read = arm.follow, arm.robot.get_observation

    def spying_follow(action):
        reads = []
        arm.robot.get_observation = lambda: reads.append(real_read()) or reads[-1]
        try:
            sent = real_follow(action)
        finally:
            arm.robot.get_observation = real_read
        followed.append((torch.tensor([reads[-1][f"tcp.{c}"] for c in "xyz"]), sent))
        return sent

    arm.follow = spying_follow
    summary = game.run()
    assert summary["env_steps"] == 40 and summary["human_takeovers"] >= 1 and person.actions == len(followed) > 0
    # the person's "success" at the 6th event read ended the evaluation episode before it: success once
    assert game.state["evals"][0]["success_once"] == 1.0 and [e["n_episodes"] for e in game.state["evals"]] == [1, 1]
    online = game.online.ordered()
    taken = online["intervention"]
    assert taken.any() and not taken[0]  # the policy drives first
    assert len(game.expert_buffer) == demo_rows + int(taken.sum())  # the person's segments joined D_E
    first = int(torch.nonzero(taken)[0])
    # The person held (+1, 0, -0.5) and "close": each streamed target is the TCP read at that moment plus
    # ee_step_m times the deltas (orientation held). Where the arm itself goes between reads depends on wall-clock
    # time and the fake controller's joint-space tracking (under CPU load it drifted 3 mm sideways over 11 reads
    # while moving 3 mm along x; other CI runs: 3.1 mm along x but 0.5 mm down against 1.55 commanded, 0.8 mm along x
    # and 4.2 mm sideways), so the contract is checked per read, not on the path.
    step = arm.ee_step_m * torch.tensor([1.0, 0.0, -0.5])
    for tcp, sent in followed:
        assert torch.allclose(sent[:3].double() - tcp.double(), step.double(), atol=1e-6), (tcp, sent)
    # the flagged segment records what was streamed, in the order it was streamed (tau is relative to the
    # decision's TCP, so its steps are compared)
    n = int(online["num_steps"][first])
    targets = online["tau"][first, :n, :3] * game.policy.config.position_scale
    streamed = torch.stack([sent[:3] for _, sent in followed[:n]])
    assert n >= 2 and torch.allclose(targets - targets[0], streamed - streamed[0], atol=1e-5)
    assert (online["tau"][first, :n, 9] == -1.0).all()
    assert FakeRTDE.shared().controller.servo_commands > before and not person.is_connected  # closed by the game
    assert (tmp_path / "game" / "summary.json").exists()


def test_ur3e_follows_a_pose_or_end_effector_deltas(robot):
    """`UR3eAdapter.follow`: an absolute pose teleoperator's target is sent as it is; LeRobot's end-effector
    teleoperators' deltas (keyboard_ee, gamepad) step the present TCP by `ee_step_m`, orientation held, and
    their gripper 0 / 1 / 2 closes / keeps / opens; anything else is refused by name."""
    from lerobot_magic.robots.ur3e.ur3e import UR3eAdapter

    robot, _ = robot
    adapter = UR3eAdapter(robot, "task", ee_step_m=0.02)
    pose = _target(robot, dx=0.01)
    sent = adapter.follow(pose)
    assert sent.tolist() == pytest.approx([pose[k] for k in ("x", "y", "z", "roll", "pitch", "yaw", "gripper")], abs=1e-6)
    here = _target(robot)
    sent = adapter.follow({"delta_x": 0.0, "delta_y": -1.0, "delta_z": 0.5, "gripper": 0.0})
    assert sent[:3].tolist() == pytest.approx([here["x"], here["y"] - 0.02, here["z"] + 0.01], abs=1e-6)
    assert sent[3:6].tolist() == pytest.approx([here["roll"], here["pitch"], here["yaw"]], abs=1e-5)
    assert sent[6] == -1.0  # 0: close
    assert adapter.follow({"delta_x": 0.0, "delta_y": 0.0, "delta_z": 0.0, "gripper": 1.0})[6] == -1.0  # 1: stay
    with pytest.raises(KeyError, match="neither a pose"):
        adapter.follow({"shoulder.pos": 0.0})
