"""One command-line convention: draccus fields everywhere, saved configs replayed with --config_path,
the old argparse flags refused with the flag that replaces each."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from lerobot_magic.scripts.cli import old_style_flags, parse_config
from lerobot_magic.scripts.collect import CONFIG_NAME as COLLECT_CONFIG, CollectConfig, main as collect_main
from lerobot_magic.scripts.convert import CONFIG_NAME as CONVERT_CONFIG, CanonicalRoll, main as convert_main


def test_old_flags_are_refused_with_their_replacements():
    with pytest.raises(SystemExit) as err:
        collect_main(["--task", "PickCube-v1", "--num-demos", "100", "--no-progress", "--resume", "--sim-backend=gpu"])
    message = str(err.value)
    for hint in ("--num-demos 100 -> --num_demos=100", "--no-progress -> --progress=false", "--resume -> --resume=true",
                 "--sim-backend=gpu -> --sim_backend=gpu"):
        assert hint in message, (hint, message)
    assert "--task" not in message  # a value in the next word is still fine for a field without a hyphen
    with pytest.raises(SystemExit, match=r"replace demos/t\.h5 with --trajectory=demos/t\.h5"):
        convert_main(["maniskill", "demos/t.h5", "--output=x", "--repo_id=local/x"])
    with pytest.raises(SystemExit, match=r"first word names the conversion.*canonical_roll.*maniskill"):
        convert_main(["--trajectory=demos/t.h5"])
    assert old_style_flags(["--num_demos=3", "--resume=true", "--config_path=a.json"], CollectConfig) == []


def test_bad_values_name_the_flag():
    with pytest.raises(SystemExit, match=r"--obs must be one of \['state', 'rgb'\]; got 'depth'"):
        collect_main(["--obs=depth", "--output=x", "--repo_id=local/x"])
    with pytest.raises(SystemExit, match="--output and --repo_id are required"):
        collect_main(["--num_demos=1"])
    with pytest.raises(SystemExit, match="maniskill needs --trajectory"):
        convert_main(["maniskill", "--output=x", "--repo_id=local/x"])


def test_a_run_saves_the_config_it_replays(state_dataset_root, tmp_path):
    """magic-convert canonical_roll on a copy of the shipped demos: the config lands in meta/ and
    --config_path gives the same run back (flags beside it still override)."""
    root = tmp_path / "demos"
    shutil.copytree(state_dataset_root, root)
    convert_main(["canonical_roll", f"--root={root}", "--progress=false"])
    saved = root / "meta" / CONVERT_CONFIG
    assert json.loads(saved.read_text()) == {"root": str(root), "output": None, "progress": False}
    replayed = parse_config(CanonicalRoll, "magic-convert canonical_roll", [f"--config_path={saved}"])
    assert replayed == CanonicalRoll(root=root, output=None, progress=False)
    override = parse_config(CanonicalRoll, "magic-convert canonical_roll", [f"--config_path={saved}", "--progress=true"])
    assert override.progress and override.root == root


def test_magic_collect_records_and_saves_its_config(tmp_path):
    root = tmp_path / "one"
    proc = subprocess.run([str(Path(sys.executable).with_name("magic-collect")), "--num_demos=1", f"--output={root}",
                           "--repo_id=local/one", "--progress=false"], capture_output=True, text=True, timeout=600,
                          cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])["demos"] == 1
    saved = json.loads((root / "meta" / COLLECT_CONFIG).read_text())
    assert saved["num_demos"] == 1 and saved["output"] == str(root) and saved["task"] == "PickCube-v1"
