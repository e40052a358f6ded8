"""`pip install .` ships what LeRobot's plugin discovery needs, under the names it looks for."""

import subprocess
import sys
import zipfile
from importlib.metadata import distribution

from conftest import REPO_ROOT


def test_wheel_holds_the_policy_triple_and_no_datasets_package(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(tmp_path), str(REPO_ROOT)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("*.whl")
    assert wheel.name.startswith("lerobot_policy_magic-")  # discovery matches the distribution name
    names = set(zipfile.ZipFile(wheel).namelist())
    for module in ("configuration_magic", "modeling_magic", "processor_magic"):
        assert f"lerobot_policy_magic/{module}.py" in names
    assert "lerobot_magic/robots/so101/__init__.py" in names and "lerobot_magic/robots/ur3e/__init__.py" in names
    assert not any(n.startswith("datasets/") for n in names)  # would shadow Hugging Face datasets


def test_installed_distribution_is_discoverable_by_lerobot():
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    assert distribution("lerobot_policy_magic").metadata["Name"] == "lerobot_policy_magic"
    register_third_party_plugins()
    assert "magic" in PreTrainedConfig.get_known_choices()
