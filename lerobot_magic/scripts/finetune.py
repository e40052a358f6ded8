"""`magic-finetune`: the MAGIC game online, from an offline checkpoint or from scratch.

    magic-finetune --policy.path=outputs/demo/train/checkpoints/last/pretrained_model \\
        --env.task=PickCube-v1 --preset=A0 --env_steps=20000 --output_dir=outputs/finetune_a0
    magic-finetune ... --resume=true            # continue output_dir from checkpoints/last
    magic-finetune --policy.path=... --robot.type=so101_follower --robot.port=/dev/ttyACM0 --robot.id=follower \
        --teleop.type=so101_leader --teleop.port=/dev/ttyACM1 --teleop.id=leader --events.type=keyboard \
        --env.task="Pick up the cube." --preset=A1 --env_steps=9000   # on a real arm: the person takes over
"""

from __future__ import annotations

import json

from lerobot_magic.game.config import GameConfig
from lerobot_magic.scripts.cli import flags_given, parse_config


def main() -> None:
    from lerobot_magic.robots.arms import register_devices

    register_devices()  # --robot.type / --teleop.type / --events.type name LeRobot's devices (and ur3e)
    cfg = parse_config(GameConfig, "magic-finetune")
    from lerobot_magic.game.loop import run_game

    summary = run_game(cfg, given_flags=flags_given())
    print(json.dumps({k: summary[k] for k in ("preset", "task", "env_steps", "success_before", "success_after",
                                               "beta", "checkpoint")}, indent=2))


if __name__ == "__main__":
    main()
