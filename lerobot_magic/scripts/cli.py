"""One command-line convention for every MAGIC command and benchmark: LeRobot's.

Flags are the fields of a draccus dataclass, `--field=value` and `--group.field=value` (values read
as YAML: `--seeds='[0,1,2]'`, `--resume=true`), and `--config_path=<file>` replays a saved run
config (JSON or YAML; flags given beside it override it). Each run writes the config it ran with, so
it can be replayed. The argparse flags of earlier versions (`--num-demos 100`, `--no-progress`) are
refused with the flag that replaces them.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Sequence, TypeVar, get_type_hints

import draccus

T = TypeVar("T")

# argparse switches of earlier versions whose replacement is not a plain rename
SWITCHES = {"--no-progress": "--progress=false", "--no-only-success": "--only_success=false"}


def _bool_fields(config_class, prefix: str = "") -> set[str]:
    """Dotted names of the boolean fields (an argparse switch `--resume` maps to `--resume=true`)."""
    names, types = set(), get_type_hints(config_class)
    for f in fields(config_class):
        kind = types.get(f.name)
        if kind is bool:
            names.add(prefix + f.name)
        elif isinstance(kind, type) and is_dataclass(kind):
            names |= _bool_fields(kind, f"{prefix}{f.name}.")
    return names


def old_style_flags(argv: Sequence[str], config_class) -> list[str]:
    """'old -> new' for each argparse-style flag in argv: kebab-case names, and boolean switches
    given without a value."""
    switches = _bool_fields(config_class)
    hints = []
    for i, arg in enumerate(argv):
        if not arg.startswith("--"):
            continue
        name, has_value, value = arg[2:].partition("=")
        if arg in SWITCHES:
            hints.append(f"{arg} -> {SWITCHES[arg]}")
            continue
        new = name.replace("-", "_")
        if "-" not in name and not (not has_value and new in switches):
            continue
        following = argv[i + 1] if not has_value and i + 1 < len(argv) and not argv[i + 1].startswith("--") else None
        if has_value:
            hints.append(f"{arg} -> --{new}={value}")
        elif following is not None:
            hints.append(f"{arg} {following} -> --{new}={following}")
        else:
            hints.append(f"{arg} -> --{new}=true")
    return hints


def parse_config(config_class: type[T], prog: str, argv: Sequence[str] | None = None) -> T:
    """The config of a run from argv (default sys.argv[1:]), with LeRobot's flag syntax."""
    argv = list(sys.argv[1:] if argv is None else argv)
    hints = old_style_flags(argv, config_class)
    if hints:
        raise SystemExit(f"{prog}: flags are draccus fields now, as in lerobot-train (--field=value); "
                         f"replace {'; '.join(hints)}")
    return draccus.parse(config_class, args=argv, prog=prog)


def flags_given(argv: Sequence[str] | None = None) -> frozenset[str] | None:
    """The dotted names of the fields argv (default sys.argv[1:]) sets (`--distill_weight=300` -> "distill_weight"),
    so that a preset can give way to exactly the flags a person typed, even one equal to its default. None where a
    `--config_path` file sets fields too: which of them were chosen then cannot be told."""
    argv = list(sys.argv[1:] if argv is None else argv)
    names = frozenset(arg[2:].partition("=")[0] for arg in argv if arg.startswith("--") and len(arg) > 2)
    return None if "config_path" in names else names


def save_config(config, path: Path) -> Path:
    """Write the run's config (what `--config_path` reads back) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f"{path.suffix}.{os.getpid()}.tmp")  # processes of one benchmark may save at once
    tmp.write_text(json.dumps(draccus.encode(config), indent=2, default=str) + "\n")
    tmp.replace(path)
    return path
