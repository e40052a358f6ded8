"""magic-convert: turn other tools' demonstrations into this project's LeRobotDataset v3.

    magic-convert maniskill --trajectory=demos/PickCube-v1/trajectory.h5 --output=datasets/pickcube_ms \\
        --repo_id=local/pickcube_ms --obs=state
    magic-convert maniskill --trajectory=demos/PickCube-v1/motionplanning/trajectory.h5 \\
        --replay_control_mode=true --output=datasets/pickcube_mp --repo_id=local/pickcube_mp   # pd_joint_pos -> pd_ee_pose
    magic-convert canonical_roll --root=datasets/pickcube_state   # migrate a pre-issue-9 dataset in place
    magic-convert so101 --root=<lerobot-record dataset> --output=datasets/so101_pick   # joints -> SE(3) by FK
    magic-convert ur3e --root=<lerobot-record dataset> --output=datasets/ur3e_pick     # TCP pose split out
    magic-convert libero pick_up_the_ketchup_demo.hdf5 --output=datasets/libero_ketchup  # LeRobot's LIBERO layout
    magic-convert libero_lerobot --root=<HuggingFaceVLA/libero-style dataset> --output=datasets/libero_ee  # + magic.*
    magic-convert libero_magic --root=datasets/libero_ketchup --output=datasets/libero_ketchup_magic  # what MAGIC trains on

The first word names the conversion; the flags after it are its config's fields (LeRobot's draccus
convention, lerobot_magic/scripts/cli.py; `--config_path` replays a saved config). The result has the
features, keys, frames and metadata that magic-collect writes, and the run's config in
<output>/meta/magic_convert_config.json. The output folder must not exist; nothing is left there if the
conversion fails.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_magic.scripts.cli import parse_config, save_config

CONFIG_NAME = "magic_convert_config.json"


@dataclass
class ManiSkillConversion:
    """A ManiSkill3 RecordEpisode trajectory (.h5 with its sibling .json). Observations are re-read by
    restoring each recorded env state; actions must be pd_ee_pose targets (or --replay_control_mode)."""

    trajectory: Path | None = None  # the .h5; its .json must sit next to it
    output: Path | None = None  # dataset root; must not exist yet
    repo_id: str | None = None  # dataset repo id stored in the metadata, e.g. local/pickcube_ms
    obs: str = "state"  # observation mode of the dataset: "state" or "rgb"
    only_success: bool = True  # keep only trajectories whose recorded success is true at the last step
    max_episodes: int | None = None  # stop after this many episodes are kept
    # A file not recorded in pd_ee_pose (pd_joint_pos only): first convert its actions with ManiSkill's
    # replay tool (mani_skill.trajectory.replay_trajectory -c pd_ee_pose).
    replay_control_mode: bool = False
    progress: bool = True

    def run(self) -> dict:
        from lerobot_magic.data.convert_maniskill import convert_maniskill

        missing = [f"--{k}" for k in ("trajectory", "output", "repo_id") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"maniskill needs {', '.join(missing)}")
        if self.obs not in ("state", "rgb"):
            raise ValueError(f"--obs must be 'state' or 'rgb'; got {self.obs!r}")
        if self.max_episodes is not None and self.max_episodes < 1:
            raise ValueError("--max_episodes must be >= 1")
        summary = convert_maniskill(trajectory=self.trajectory, output=self.output, repo_id=self.repo_id,
                                    obs_mode=self.obs, only_success=self.only_success,
                                    max_episodes=self.max_episodes, replay_control_mode=self.replay_control_mode,
                                    progress=self.progress)
        save_config(self, Path(self.output) / "meta" / CONFIG_NAME)
        return summary


@dataclass
class CanonicalRoll:
    """Rewrite the action column of a pd_ee_pose LeRobotDataset with the roll on [0, 2 pi) (same rotations,
    no +-pi jump for LeRobot's normalisation). In place unless --output is given."""

    root: Path | None = None  # dataset root (meta/info.json)
    output: Path | None = None  # write the migrated dataset here instead of replacing root
    progress: bool = True

    def run(self) -> dict:
        from lerobot_magic.data.migrate import canonicalise_roll

        if self.root is None:
            raise ValueError("canonical_roll needs --root=<dataset root>")
        summary = canonicalise_roll(self.root, self.output, progress=self.progress)
        save_config(self, Path(self.output or self.root) / "meta" / CONFIG_NAME)
        return summary


@dataclass
class SO101Conversion:
    """A `lerobot-record --robot.type=so101_follower` dataset (joint positions in degrees) -> the same dataset
    with the TCP pose and end-effector actions by forward kinematics (lerobot_magic/data/convert_robots.py)."""

    root: Path | None = None  # the recording (meta/info.json)
    output: Path | None = None  # dataset root; must not exist yet
    repo_id: str | None = None  # default local/<output folder name>
    urdf: Path | None = None  # default: the shipped so101_new_calib.urdf
    tcp_link: str | None = None  # default: gripper_frame_link (LeRobot's target frame)
    tcp_offset: tuple[float, float, float] | None = None  # metres in tcp_link's frame (another gripper's TCP)
    episodes_succeed: bool = True  # no next.reward recorded: every kept episode ends in success

    def run(self) -> dict:
        from lerobot_magic.data.convert_robots import convert_so101

        missing = [f"--{k}" for k in ("root", "output") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"so101 needs {', '.join(missing)}")
        summary = convert_so101(self.root, self.output, self.repo_id, self.urdf, self.episodes_succeed,
                                self.tcp_link, self.tcp_offset)
        save_config(self, Path(self.output) / "meta" / CONFIG_NAME)
        return summary


@dataclass
class UR3eConversion:
    """A `lerobot-record --robot.type=ur3e` dataset -> the same dataset with the TCP pose as its own feature
    (lerobot_magic/data/convert_robots.py)."""

    root: Path | None = None  # the recording (meta/info.json)
    output: Path | None = None  # dataset root; must not exist yet
    repo_id: str | None = None  # default local/<output folder name>
    episodes_succeed: bool = True  # no next.reward recorded: every kept episode ends in success

    def run(self) -> dict:
        from lerobot_magic.data.convert_robots import convert_ur3e

        missing = [f"--{k}" for k in ("root", "output") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"ur3e needs {', '.join(missing)}")
        summary = convert_ur3e(self.root, self.output, self.repo_id, self.episodes_succeed)
        save_config(self, Path(self.output) / "meta" / CONFIG_NAME)
        return summary


@dataclass
class LiberoConversion:
    """LIBERO's demo files (robomimic-style hdf5, one task each) -> one LeRobotDataset in LeRobot's LIBERO layout
    plus the end-effector trajectory MAGIC's Teacher scores (lerobot_magic/data/convert_libero.py)."""

    files: list[Path] = field(default_factory=list)  # the .hdf5 demo files
    output: Path | None = None  # dataset root; must not exist yet
    repo_id: str | None = None  # default local/<output folder name>
    fps: int = 20  # LIBERO's control rate
    use_videos: bool = True  # encode the cameras as videos (LeRobot's default), else PNG frames in parquet

    def run(self) -> dict:
        from lerobot_magic.data.convert_libero import convert_libero

        if not self.files or self.output is None:
            raise ValueError("libero needs --files='[<demo.hdf5>, ...]' and --output=<dir>")
        summary = convert_libero(self.files, self.output, self.repo_id, self.fps, self.use_videos)
        save_config(self, Path(self.output) / "meta" / CONFIG_NAME)
        return summary


@dataclass
class LiberoLeRobotConversion:
    """A LeRobot-format LIBERO dataset (HuggingFaceVLA/libero's layout) -> the same dataset plus the end-effector
    columns MAGIC reads, derived as `libero` derives them (lerobot_magic/data/convert_libero.py)."""

    root: Path | None = None  # the dataset (meta/info.json)
    output: Path | None = None  # dataset root; must not exist yet
    repo_id: str | None = None  # default local/<output folder name>
    episodes_succeed: bool = True  # no next.reward: every episode ends in success (LIBERO's human demos do)

    def run(self) -> dict:
        from lerobot_magic.data.convert_libero import add_magic_columns

        missing = [f"--{k}" for k in ("root", "output") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"libero_lerobot needs {', '.join(missing)}")
        summary = add_magic_columns(self.root, self.output, self.repo_id, self.episodes_succeed)
        save_config(self, Path(self.output) / "meta" / CONFIG_NAME)
        return summary


@dataclass
class LiberoMagicLayout:
    """A LeRobot-format LIBERO dataset -> the layout MAGIC trains on: action = the pd_ee_pose target each OSC
    command set, observation.tcp_pose, and the OSC command kept as osc_action (convert_libero.to_magic_layout)."""

    root: Path | None = None  # the dataset (meta/info.json), with or without magic.* columns
    output: Path | None = None  # dataset root; must not exist yet
    repo_id: str | None = None  # default local/<output folder name>
    episodes_succeed: bool = True  # no next.reward: every episode ends in success (LIBERO's human demos do)

    def run(self) -> dict:
        from lerobot_magic.data.convert_libero import to_magic_layout

        missing = [f"--{k}" for k in ("root", "output") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"libero_magic needs {', '.join(missing)}")
        summary = to_magic_layout(self.root, self.output, self.repo_id, self.episodes_succeed)
        save_config(self, Path(self.output) / "meta" / CONFIG_NAME)
        return summary


CONVERSIONS = {"maniskill": ManiSkillConversion, "canonical_roll": CanonicalRoll, "so101": SO101Conversion,
               "ur3e": UR3eConversion, "libero": LiberoConversion, "libero_lerobot": LiberoLeRobotConversion,
               "libero_magic": LiberoMagicLayout}


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    name = argv[0].replace("-", "_") if argv else None
    if name not in CONVERSIONS:
        raise SystemExit(f"magic-convert: the first word names the conversion, one of {sorted(CONVERSIONS)}; "
                         f"got {argv[:1] or 'nothing'} (e.g. magic-convert maniskill --trajectory=<file.h5> "
                         f"--output=<dir> --repo_id=<id>)")
    if name == "libero":  # `magic-convert libero a.hdf5 b.hdf5 --output=...`: the demo files may come bare
        files = [a for a in argv[1:] if not a.startswith("--")]
        if files:
            argv = [argv[0], *[a for a in argv[1:] if a.startswith("--")], f"--files=[{','.join(files)}]"]
    positional = [a for a in argv[1:2] if not a.startswith("--")]
    if positional:
        field_name = "trajectory" if name == "maniskill" else "root"
        raise SystemExit(f"magic-convert: paths are flags now, as in lerobot-train: replace {positional[0]} "
                         f"with --{field_name}={positional[0]}")
    config = parse_config(CONVERSIONS[name], f"magic-convert {name}", argv[1:])
    try:
        summary = config.run()
    except (FileExistsError, FileNotFoundError, KeyError, ValueError) as err:  # ConversionError is a ValueError
        raise SystemExit(f"magic-convert: {err}") from err
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
