"""The demos that ship with the project: `datasets/` in a clone, `lerobot_magic/demos/` in a wheel.

`pip install .` copies `datasets/pickcube_state` (50 PickCube demos, under 1 MB) into the package as
`lerobot_magic.demos`, so `magic-demo`, `magic-train` and `magic-finetune` find their default demos
from an installed package too. The import name is not `datasets`, which would shadow Hugging Face's.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

CLONE_DATASETS = Path(__file__).resolve().parents[2] / "datasets"
DEFAULT_DEMOS = "pickcube_state"


def _packaged(name: str) -> Path | None:
    try:
        return Path(str(files("lerobot_magic.demos") / name))
    except ModuleNotFoundError:
        return None


def shipped_dataset(name: str = DEFAULT_DEMOS) -> Path:
    """The shipped LeRobotDataset `name`: the clone's copy, else the installed package's. When neither
    exists the clone's path is returned, and opening it fails with `missing_dataset_hint`."""
    for root in (CLONE_DATASETS / name, _packaged(name)):
        if root is not None and (root / "meta" / "info.json").exists():
            return root
    return CLONE_DATASETS / name


def missing_dataset_hint(root: Path) -> str:
    return (f"no LeRobotDataset at {str(root)!r} (meta/info.json missing). Record demos with "
            f"magic-collect --task=PickCube-v1 --num_demos=50 --output=<dir> --repo_id=local/pickcube_state "
            f"and pass --dataset_root=<dir>")
