from lerobot_magic.scripts.demo import parse_training_log, plot_losses

LINE = ("INFO 2026-12-14 00:46:34 ot_train.py:641 step:1K smpl:8 ep:0 epch:0.00 loss:19.338 grdn:18.566 "
        "lr:3.0e-04 updt_s:0.051 data_s:0.339 teacher/infonce_loss:1.635 critic/q_task_loss:5.843 "
        "coupling/beta_mean:0.500")


def test_training_log_is_parsed_and_plotted(tmp_path):
    log = tmp_path / "train.log"
    log.write_text("Training: 10%\n" + LINE + "\n" + LINE.replace("loss:19.338", "loss:9.5") + "\n")
    rows = parse_training_log(log)
    assert [r["loss"] for r in rows] == [19.338, 9.5]
    assert rows[0]["teacher/infonce_loss"] == 1.635 and rows[0]["lr"] == 3.0e-4 and rows[0]["coupling/beta_mean"] == 0.5
    plot_losses(rows, 25, tmp_path / "losses.png")
    assert (tmp_path / "losses.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_main_job_runs_offline_then_the_game(tmp_path):
    """make demo's pipeline at toy size: magic-train, then an A0 game with evaluation before and after."""
    import json

    from conftest import STATE_DATASET, TINY_POLICY_CLI
    from lerobot_magic.scripts.demo import DemoConfig, run_demo

    out = tmp_path / "demo"
    summary = run_demo(DemoConfig(dataset_root=STATE_DATASET, output_dir=out, steps=4, batch_size=4, num_workers=0,
                                  log_freq=2, eval_episodes=1, game_steps=48, policy_args=TINY_POLICY_CLI))
    assert summary["game"]["env_steps"] == 48 and summary["game"]["preset"] == "A0"
    assert set(summary["success_before"]) == {"success_once", "success_at_end"}
    for name in ("training_losses.png", "game/game_curves.png", "game/game.rrd", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["success_after"] == summary["success_after"]
