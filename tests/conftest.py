import os
from pathlib import Path

import pytest

# Tests never reach the Hub; LeRobot reads this at import time.
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO_ROOT = Path(__file__).resolve().parents[1]
STATE_DATASET = REPO_ROOT / "datasets" / "pickcube_state"
RGB_DATASET = REPO_ROOT / "datasets" / "pickcube_rgb"

# A tiny MAGIC: same code paths as the default, small enough for CPU tests.
TINY_POLICY = dict(hidden_dim=32, feature_dim=16, teacher_state_dim=16, num_layers=2, brain_flow_steps=3,
                   muscle_flow_steps=3, warmup_steps=2, device="cpu")
TINY_POLICY_CLI = [f"--policy.{k}={v}" for k, v in TINY_POLICY.items()]


@pytest.fixture(scope="session")
def state_dataset_root() -> Path:
    assert (STATE_DATASET / "meta" / "info.json").exists(), f"shipped dataset missing at {STATE_DATASET}"
    return STATE_DATASET


@pytest.fixture(scope="module")
def libero_meshes():
    """LIBERO's installed meshes (the `[libero]` extra); the test is skipped, naming why, when they are absent."""
    from lerobot_magic.envs.libero_assets import LiberoAssetsMissing, libero_assets

    try:
        return libero_assets()
    except LiberoAssetsMissing as e:
        pytest.skip(f"LIBERO's meshes are not installed: {e}")
