"""magic-convert: turn other tools' demonstrations into this project's LeRobotDataset v3.

    magic-convert maniskill demos/PickCube-v1/trajectory.h5 --output datasets/pickcube_ms \
        --repo-id local/pickcube_ms --obs state
    magic-convert maniskill demos/PickCube-v1/motionplanning/trajectory.h5 --replay-control-mode \
        --output datasets/pickcube_mp --repo-id local/pickcube_mp   # pd_joint_pos file -> pd_ee_pose
    magic-convert canonical-roll datasets/pickcube_state            # migrate a pre-issue-9 dataset in place

The result has the features, keys, frames and metadata that magic-collect writes. The output
folder must not exist; nothing is left there if the conversion fails.
"""

from __future__ import annotations

import argparse
import json


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="magic-convert", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="source", required=True, metavar="SOURCE")
    ms = sub.add_parser(
        "maniskill",
        help="a ManiSkill3 RecordEpisode trajectory (.h5 with its sibling .json)",
        description="Convert a ManiSkill3 RecordEpisode trajectory file (.h5 + sibling .json) into a LeRobotDataset. "
        "Observations are re-read by restoring each recorded env state; actions must be pd_ee_pose targets.",
    )
    ms.add_argument("trajectory", help="path to the .h5; its .json must sit next to it")
    ms.add_argument("--output", required=True, help="dataset root; must not exist yet")
    ms.add_argument("--repo-id", required=True, help="dataset repo id stored in the metadata, e.g. local/pickcube_ms")
    ms.add_argument("--obs", choices=("state", "rgb"), default="state", help="observation mode of the dataset")
    ms.add_argument(
        "--only-success",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="keep only trajectories whose recorded success is true at the last step (default: on)",
    )
    ms.add_argument("--max-episodes", type=int, help="stop after this many episodes are kept")
    ms.add_argument(
        "--replay-control-mode",
        action="store_true",
        help="for a file not recorded in pd_ee_pose (pd_joint_pos only): first convert its actions with "
        "ManiSkill's replay tool (mani_skill.trajectory.replay_trajectory -c pd_ee_pose)",
    )
    ms.add_argument("--no-progress", action="store_true")
    roll = sub.add_parser(
        "canonical-roll",
        help="migrate a dataset recorded before issue 9: pd_ee_pose roll onto [0, 2 pi)",
        description="Rewrite the action column of a pd_ee_pose LeRobotDataset with the roll on [0, 2 pi) "
        "(same rotations, no +-pi jump for LeRobot's normalisation). In place unless --output is given.",
    )
    roll.add_argument("root", help="dataset root (meta/info.json)")
    roll.add_argument("--output", help="write the migrated dataset here instead of replacing root")
    roll.add_argument("--no-progress", action="store_true")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    if args.source == "canonical-roll":
        from lerobot_magic.data.migrate import canonicalise_roll

        try:
            summary = canonicalise_roll(args.root, args.output, progress=not args.no_progress)
        except (FileExistsError, FileNotFoundError, ValueError) as err:
            raise SystemExit(f"magic-convert: {err}") from err
        print(json.dumps(summary))
        return
    if args.max_episodes is not None and args.max_episodes < 1:
        raise SystemExit("magic-convert: --max-episodes must be >= 1")
    from lerobot_magic.data.convert_maniskill import convert_maniskill

    try:
        summary = convert_maniskill(
            trajectory=args.trajectory,
            output=args.output,
            repo_id=args.repo_id,
            obs_mode=args.obs,
            only_success=args.only_success,
            max_episodes=args.max_episodes,
            replay_control_mode=args.replay_control_mode,
            progress=not args.no_progress,
        )
    except (FileExistsError, ValueError) as err:  # ConversionError is a ValueError
        raise SystemExit(f"magic-convert: {err}") from err
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
