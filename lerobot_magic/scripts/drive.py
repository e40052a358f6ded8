"""`magic-drive`: a MAGIC checkpoint driving a real arm at 30 Hz: an SO-101 through `SO101Bridge` (IK and
safety clamps), or a UR3e (the `ur3e` robot streams the targets within its limits).

    magic-drive --policy_path=outputs/so101/checkpoints/last/pretrained_model \\
        --robot.type=so101_follower --robot.port=/dev/ttyACM0 --robot.id=follower \\
        --robot.cameras='{front: {type: opencv, index_or_path: 0, width: 640, height: 480, fps: 30}}' --ticks=900
    magic-drive --policy_path=... --sim=true       # a dry run on ManiSkill's SO-100 (PickCubeSO100-v1)
    magic-drive --policy_path=... --robot.type=ur3e --robot.host=192.168.1.10   # (host=fake: the fake arm)

The robot is built by LeRobot (`make_robot_from_config`), so its calibration, `max_relative_target` and
cameras are LeRobot's. The run prints the tick report (budget, missed ticks, p50 / p99 tick time) and the
clamp counts, and writes them to --report when given.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.robots.config import RobotConfig

from lerobot_magic.robots.arms import ARM_TYPES, register_devices
from lerobot_magic.robots.so101.arm import SO101Safety
from lerobot_magic.scripts.cli import parse_config

log = logging.getLogger(__name__)


@dataclass
class DriveConfig:
    policy_path: str | None = None  # a MAGIC checkpoint (.../pretrained_model)
    robot: RobotConfig | None = None  # --robot.type=so101_follower ... (LeRobot's follower) or ur3e
    sim: bool = False  # drive ManiSkill's SO-100 instead of a robot (no hardware; not paced to wall time)
    seed: int = 0  # sim: the episode's seed
    hz: float = 30.0
    ticks: int = 900  # 30 s at 30 Hz
    task: str | None = None  # the language instruction; default: the one the checkpoint was trained on
    safety: SO101Safety = field(default_factory=SO101Safety)
    report: Path | None = None


def main(argv: list[str] | None = None) -> dict:
    register_devices()
    cfg = parse_config(DriveConfig, "magic-drive", argv)
    if cfg.policy_path is None:
        raise SystemExit("magic-drive: --policy_path=<MAGIC checkpoint> is required")
    if not cfg.sim and cfg.robot is None:
        raise SystemExit("magic-drive: give --robot.type=so101_follower --robot.port=... or --sim=true")
    if cfg.robot is not None and cfg.robot.type not in ARM_TYPES:  # before the checkpoint loads: a quick answer
        raise SystemExit(f"magic-drive drives one of {list(ARM_TYPES)}; got --robot.type={cfg.robot.type}")
    import lerobot_policy_magic  # noqa: F401  (registers the policy)
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    from lerobot_magic.robots.arms import connect_arm, policy_cameras
    from lerobot_magic.robots.driver import MagicDriver

    policy = MagicPolicy.from_pretrained(cfg.policy_path)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=cfg.policy_path)
    policy.eval()
    cameras = policy_cameras(policy.config)
    if cfg.sim:
        from lerobot_magic.robots.so101.arm import SO101Bridge
        from lerobot_magic.robots.so101.drive import SO101Adapter
        from lerobot_magic.robots.so101.sim import TASK_DESCRIPTION, SimSO100Follower, so100_kinematics, so100_safety

        robot = SimSO100Follower(max_episode_steps=cfg.ticks)
        robot.reset(cfg.seed)
        bridge = SO101Bridge(safety=so100_safety(), kinematics=so100_kinematics())
        adapter = SO101Adapter(robot, bridge, cfg.task or TASK_DESCRIPTION, cameras)
    else:
        try:
            robot, adapter = connect_arm(cfg.robot, cfg.task or "", cameras, cfg.safety)
        except ValueError as e:
            raise SystemExit(f"magic-drive: {e}") from e
    driver = MagicDriver(policy, pre, post, adapter.observe, adapter.command, hz=cfg.hz, realtime=not cfg.sim)
    try:
        ticks = driver.run(cfg.ticks, done=(lambda: robot.done) if cfg.sim else (lambda: False))
    finally:
        robot.close() if cfg.sim else robot.disconnect()
    summary = {"ticks": ticks, "arm": adapter.summary(), **({"placed": robot.placed} if cfg.sim else {})}
    if cfg.report is not None:
        Path(cfg.report).write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
