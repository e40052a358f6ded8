"""The comparison harnesses at toy budgets: every method trains, is evaluated by the same evaluator on
the same seeds, and the report and plot are written; finished runs are reused."""

import json
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT, STATE_DATASET, TINY_POLICY_CLI

sys.path.insert(0, str(REPO_ROOT / "benchmarks"))


@pytest.mark.timeout(900)
def test_peers_train_magic_and_act_for_the_same_budget_and_share_the_evaluator(tmp_path):
    import peers

    cfg = peers.PeersConfig(dataset_root=STATE_DATASET, num_demos=3, methods=["magic", "act"], seeds=[0], budget_s=6.0,
                            magic_args=TINY_POLICY_CLI, peer_save_freq=2, eval_episodes=1, eval_seed=3_000_000,
                            output_root=tmp_path / "runs", results_dir=tmp_path / "results", num_workers=0)
    report = peers.run(cfg)
    for method in ("magic", "act"):
        row = report["methods"][method]
        assert row["steps"][0] >= 2 and row["train_s"][0] <= 6.0 + 5  # stopped at the budget (+ one step)
        assert 0.0 <= row["success_once"]["mean"] <= 1.0
    assert any("--policy.type=act" in part for part in report["methods"]["act"]["command"])
    assert (tmp_path / "results" / "peers.png").read_bytes()[:4] == b"\x89PNG"
    saved = json.loads((tmp_path / "results" / "peers.json").read_text())
    assert saved["eval_seed"] == 3_000_000 and saved["budget_s"] == 6.0
    # a finished run is reused, not retrained
    (tmp_path / "runs" / "magic_s0").rename(tmp_path / "moved")
    again = peers.run(cfg)
    assert again["methods"]["magic"]["steps"] == report["methods"]["magic"]["steps"]
    assert not (tmp_path / "runs" / "magic_s0").exists()
