"""A real arm from its LeRobot config, with MAGIC's adapter for it: what `magic-drive` and
`magic-finetune --robot.type=...` both connect.

    so101_follower / so100_follower   LeRobot's `SOFollower` (its calibration, `max_relative_target`, cameras),
                                      behind `SO101Adapter` (FK in, IK and the counted safety clamps out)
    ur3e                              this project's `UR3e` robot on ur_rtde (host "fake": the in-process arm),
                                      behind `UR3eAdapter` (the robot streams and clamps the targets itself)

The robot is built by LeRobot's `make_robot_from_config` and connected here; the caller disconnects it.
"""

from __future__ import annotations

ARM_TYPES = ("so101_follower", "so100_follower", "ur3e")


def register_devices() -> None:
    """Make `--robot.type` / `--teleop.type` / `--events.type` know the arms and the person's devices (LeRobot
    registers a device type when its module is imported, as lerobot-record imports them)."""
    import lerobot.robots.so_follower  # noqa: F401  (so100_follower, so101_follower)
    import lerobot.teleoperators.gamepad  # noqa: F401
    import lerobot.teleoperators.keyboard  # noqa: F401  (keyboard, keyboard_ee)
    import lerobot.teleoperators.so_leader  # noqa: F401  (so100_leader, so101_leader)

    import lerobot_magic.robots.ur3e  # noqa: F401  (ur3e, ur3e_freedrive)


def policy_cameras(policy_config) -> tuple[str, ...]:
    """The camera names a MAGIC checkpoint reads (`observation.images.<name>`), as the robot names them."""
    return tuple(k.removeprefix("observation.images.") for k in policy_config.camera_keys)


def connect_arm(robot_config, task: str, camera_keys: tuple[str, ...] = (), safety=None):
    """(robot, adapter) for `--robot.type=<one of ARM_TYPES>`, connected. `safety` (`SO101Safety`) bounds
    an SO-101's IK targets; a UR3e carries its limits in its own config."""
    from lerobot.robots.utils import make_robot_from_config

    register_devices()
    if robot_config.type not in ARM_TYPES:
        raise ValueError(f"MAGIC drives an SO-101 (so101_follower, so100_follower) or a UR3e (ur3e); got "
                         f"--robot.type={robot_config.type}")
    missing = [c for c in camera_keys if c not in robot_config.cameras]
    if missing:
        raise ValueError(f"the policy reads cameras {list(camera_keys)}; --robot.cameras lacks {missing}")
    robot = make_robot_from_config(robot_config)
    robot.connect()
    if robot_config.type == "ur3e":
        from lerobot_magic.robots.ur3e.ur3e import UR3eAdapter

        return robot, UR3eAdapter(robot, task, camera_keys)
    from lerobot_magic.robots.so101.arm import SO101Bridge, SO101Safety
    from lerobot_magic.robots.so101.drive import SO101Adapter

    return robot, SO101Adapter(robot, SO101Bridge(safety=safety or SO101Safety()), task, camera_keys)
