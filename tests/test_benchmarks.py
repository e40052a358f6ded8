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


def test_game_curves_average_over_seeds_and_h1_reads_them():
    import game_presets

    def run(*points):
        return {"evals": [{"env_step": s, "success_once": v} for s, v in points]}

    a0 = game_presets.curve([run((0, 0.1), (5003, 0.5), (10000, 0.9)), run((0, 0.3), (4998, 0.7), (10000, 0.7))])
    a1 = game_presets.curve([run((0, 0.1), (5001, 0.3), (10000, 0.5)), run((0, 0.3), (5000, 0.3), (10000, 0.7))])
    assert a0["env_step"] == [0, 5000, 10000]  # points a few steps apart (the last segment) are one point
    assert a0["success_once_mean"] == pytest.approx([0.2, 0.6, 0.8]) and a0["success_once_std"][0] == pytest.approx(0.1)
    h1 = game_presets.h1(a0, a1)
    assert h1["a0_at_or_above_a1_everywhere"] and h1["a1_final_success_once"] == pytest.approx(0.6)
    assert h1["a0_env_steps_to_reach_it"] == 5000 and h1["a0_within_half"]
    assert h1["a0_gain"] == pytest.approx(0.6) and h1["a1_gain"] == pytest.approx(0.4)
    assert not game_presets.h1(a1, a0)["a0_at_or_above_a1_everywhere"]


def test_failure_modes_reads_the_sims_grasp_and_distances():
    """A policy that holds still never grasps: the rollout says so, and its closest TCP-cube distance is the
    one the scene started with."""
    import failure_modes
    import torch

    from lerobot_magic import se3

    class HoldStill:
        def eval(self):
            pass

        def reset(self):
            pass

        def select_action(self, batch):
            tcp = batch["observation.tcp_pose"].double()
            euler = se3.matrix_to_euler_xyz(se3.quaternion_to_matrix(tcp[:, 3:]))
            return torch.cat([tcp[:, :3], euler, torch.ones(len(tcp), 1, dtype=tcp.dtype)], -1).float()

    identity = lambda x: x  # noqa: E731
    rows = failure_modes.rollout(HoldStill(), identity, identity, seed=3_000_000, episodes=1)
    summary = failure_modes.summarise(rows)
    assert summary == {**summary, "episodes": 1, "success": 0, "failed_never_grasped": 1, "failed_after_grasping": 0}
    row = rows[0]
    assert row["first_close_offset_m"] is None and row["max_lift_m"] < 0.005  # never closed, cube on the table
    from lerobot_magic.envs.lerobot_env import ManiSkillLeRobotEnv

    env = ManiSkillLeRobotEnv("PickCube-v1", obs_mode="state", render_mode=None)
    try:
        env.reset(seed=3_000_000)
        sim = env._env.unwrapped
        start = float(torch.linalg.norm(sim.agent.tcp.pose.p[0] - sim.cube.pose.p[0]))
        cube, goal = sim.cube.pose.p[0], sim.goal_site.pose.p[0]
        turn = se3.quaternion_to_matrix(sim.cube.pose.q[0].double())
    finally:
        env.close()
    assert abs(row["min_tcp_cube_distance_m"] - start) < 0.01
    scene = row["scene"]  # the cube never moved, so the recorded scene is the reset's
    assert scene["cube_xy_m"] == pytest.approx(cube[:2].tolist(), abs=1e-3)
    assert scene["goal_m"] == pytest.approx(goal.tolist(), abs=1e-3)
    assert scene["goal_horizontal_distance_m"] == pytest.approx(float(torch.linalg.norm(goal[:2] - cube[:2])), abs=1e-3)
    yaw = float(torch.rad2deg(torch.atan2(turn[1, 0], turn[0, 0]))) % 90
    assert min(abs(scene["cube_yaw_mod90_deg"] - yaw), 90 - abs(scene["cube_yaw_mod90_deg"] - yaw)) < 0.2


def test_teacher_on_policy_scores_a_teacher_that_points_at_the_expert_as_right():
    """At a real PickCube decision with the expert's own lookahead segment: a Teacher whose direction is the
    way to the expert's segment is pulled back along the oracle's direction (cosine 1, the same Muscle noise
    for both); the other figures are what they say; `summarise` groups by outcome and grasp."""
    import teacher_on_policy
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from conftest import TINY_POLICY
    from lerobot_magic.envs.maniskill import OBS_TCP_POSE
    from lerobot_magic.game.config import GameConfig
    from lerobot_magic.game.players import Players
    from lerobot_magic.game.replay import to_tensor_obs
    from lerobot_magic.game.segment_env import SegmentEnv
    from lerobot_magic.segments import actions_to_segment
    from lerobot_policy_magic import MagicConfig

    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata("local/pickcube_state", root=STATE_DATASET)
    policy = make_policy(MagicConfig(**TINY_POLICY), ds_meta=meta)
    pre, _ = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    env = SegmentEnv("PickCube-v1", horizon=policy.config.horizon, seed=3_000_000, with_expert=True)
    try:
        env.reset()
        obs = to_tensor_obs({k: env.obs[k] for k in policy.config.input_features})
        decision = Players(policy, pre, GameConfig(teacher="learned")).decide(obs)
        lookahead = env.expert_lookahead()
    finally:
        env.close()
    tau_expert = actions_to_segment(torch.from_numpy(lookahead.actions), obs[OBS_TCP_POSE], policy.config.position_scale)
    policy.teacher.direction = lambda teacher_obs, tau: tau_expert - tau  # the oracle's direction
    row = teacher_on_policy.score_decision(policy, decision, tau_expert, direction_times=[0.5])
    assert row["teacher_cos"] == pytest.approx(1.0, abs=1e-4)
    assert -1.0 <= row["critic_cos"] <= 1.0 and -1.0 <= row["teacher_cos_t0.5"] <= 1.0 and 0.0 <= row["beta"] <= 1.0
    expected_error = float((decision.subgoal[0, :3] - tau_expert[0, -1, :3]).norm()) * policy.config.position_scale
    assert row["subgoal_error_m"] == pytest.approx(expected_error, rel=1e-5)
    assert row["ranks_expert_higher"] == (row["r_teacher_expert"] > row["r_teacher_learner"])
    # the critic's cosine per part of the chart: a critic whose gradient is reversed is wrong in every part
    gradient = policy.critic.task_value_gradient
    torch.manual_seed(1)
    forward = teacher_on_policy.score_decision(policy, decision, tau_expert)
    policy.critic.task_value_gradient = lambda s, g: -gradient(s, g)
    torch.manual_seed(1)
    reverse = teacher_on_policy.score_decision(policy, decision, tau_expert)
    policy.critic.task_value_gradient = gradient
    for part in ("critic_cos", "critic_cos_position", "critic_cos_rotation"):
        assert reverse[part] == pytest.approx(-forward[part], abs=1e-5) and -1.0 <= forward[part] <= 1.0, part
    assert reverse["critic_gripper_agrees"] != forward["critic_gripper_agrees"]
    rows = [{"episode": 0, "succeeded": True, "grasped": False, **row},
            {"episode": 1, "succeeded": False, "grasped": True, **row, "teacher_cos": -1.0}]
    summary = teacher_on_policy.summarise(rows)
    assert summary["episodes"] == 2 and summary["succeeded"] == 1
    assert summary["failed_episodes"]["teacher_cos_mean"] == -1.0 and summary["before_grasp"]["teacher_cos_mean"] == 1.0
    assert summary["all"]["teacher_cos_positive"] == 0.5 and "teacher_cos_t0.5_mean" in summary["all"]
    assert summary["all"]["critic_gripper_agrees_mean"] == float(row["critic_gripper_agrees"])


def test_gather_games_reports_mean_and_std_over_seeds_and_names_unfinished_runs(tmp_path, monkeypatch):
    """Hand-written run summaries (the fields `magic-finetune` writes) -> the curve's mean and std per evaluation
    point, H1 against the named label, and a label with a missing seed left out by name."""
    import gather_games

    def summary(seed: int, gain: float) -> dict:
        evals = [{"env_step": 0, "success_once": 0.3, "success_at_end": 0.2, "n_episodes": 10},
                 {"env_step": 5003, "success_once": 0.3 + gain * (1 + seed), "success_at_end": 0.3, "n_episodes": 10}]
        return {"description": "d", "task": "PickCube-v1", "env_steps": 5000, "eval_episodes": 10, "evals": evals,
                "success_before": evals[0], "success_after": evals[-1], "beta": {"mean": 0.5 if gain else None},
                "queries": {"used": 0}, "wall_s": 1.0}

    for label, gain in (("a0", 0.1), ("a1", 0.0), ("a2", -0.1)):
        for seed in (0, 1):
            (tmp_path / f"{label}_s{seed}").mkdir()
            (tmp_path / f"{label}_s{seed}" / "summary.json").write_text(json.dumps(summary(seed, gain)))
    (tmp_path / "half_s0").mkdir()
    (tmp_path / "half_s0" / "summary.json").write_text(json.dumps(summary(0, 0.2)))
    runs = json.dumps({k: str(tmp_path / f"{k}_s{{seed}}") for k in ("a0", "a1", "a2", "half")})
    monkeypatch.setattr(sys, "argv", ["gather_games.py", f"--runs={runs}", "--seeds=[0,1]", "--name=games",
                                      "--h1_against=a1", f"--output_dir={tmp_path / 'out'}"])
    gather_games.main()
    result = json.loads((tmp_path / "out" / "games.json").read_text())
    curve = result["presets"]["a0"]["curve"]
    assert curve["env_step"] == [0, 5000] and curve["success_once_mean"] == pytest.approx([0.3, 0.45])
    assert curve["success_once_std"] == pytest.approx([0.0, 0.05])
    assert result["h1"]["a0_at_or_above_a1_everywhere"] and result["h1"]["a1_gain"] == pytest.approx(0.0)
    each = result["h1_each"]  # every label run here against a1: a0 above it, a2 below
    assert set(each) == {"a0", "a2"} and each["a0"]["a0_at_or_above_a1_everywhere"] and each["a0"]["a0_within_half"]
    assert not each["a2"]["a0_at_or_above_a1_everywhere"] and each["a2"]["a0_gain"] == pytest.approx(-0.15)
    assert result["presets"]["a1"]["beta_mean"] is None and result["presets"]["a0"]["beta_mean"] == 0.5
    assert list(result["missing"]) == ["half"] and (tmp_path / "out" / "games.png").exists()
    # rows of an earlier results file beside new runs, marked with the file; a label it lacks is named
    earlier = json.dumps({str(tmp_path / "out" / "games.json"): ["a1"]})
    monkeypatch.setattr(sys, "argv", ["gather_games.py", f"--runs={json.dumps({'a0': str(tmp_path / 'a0_s{seed}')})}",
                                      "--seeds=[0,1]", "--name=again", f"--earlier={earlier}",
                                      f"--output_dir={tmp_path / 'out'}"])
    gather_games.main()
    again = json.loads((tmp_path / "out" / "again.json").read_text())["presets"]
    assert list(again) == ["a0", "a1 (games)"] and again["a1 (games)"]["from"].endswith("games.json")
    assert again["a1 (games)"]["curve"] == result["presets"]["a1"]["curve"]
    monkeypatch.setattr(sys, "argv", ["gather_games.py", f"--runs={json.dumps({'a0': str(tmp_path / 'a0_s{seed}')})}",
                                      "--seeds=[0,1]", "--name=again", f"--earlier={json.dumps({str(tmp_path / 'out' / 'games.json'): ['a7']})}",
                                      f"--output_dir={tmp_path / 'out'}"])
    with pytest.raises(SystemExit, match=r"has no rows \['a7'\]"):
        gather_games.main()
    # a run resumed past the figure's budget is read as it stood at --up_to; a point it never evaluated is refused
    monkeypatch.setattr(sys, "argv", ["gather_games.py", f"--runs={json.dumps({'a0': str(tmp_path / 'a0_s{seed}')})}",
                                      "--seeds=[0,1]", "--name=early", "--up_to=0", f"--output_dir={tmp_path / 'out'}"])
    gather_games.main()
    early = json.loads((tmp_path / "out" / "early.json").read_text())
    assert early["env_steps"] == 0 and early["presets"]["a0"]["curve"]["env_step"] == [0]
    assert early["presets"]["a0"]["success_once_after"] == pytest.approx(0.3)
    # beta as the run's metrics logged it up to that point, not the whole run's
    for seed in (0, 1):
        rows = [{"env_step": 0, "coupling/beta_mean": 0.2}, {"env_step": 4000, "coupling/beta_mean": 0.9}]
        (tmp_path / f"a0_s{seed}" / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows))
    gather_games.main()
    assert json.loads((tmp_path / "out" / "early.json").read_text())["presets"]["a0"]["beta_mean"] == pytest.approx(0.2)
    monkeypatch.setattr(sys, "argv", ["gather_games.py", f"--runs={json.dumps({'a0': str(tmp_path / 'a0_s{seed}')})}",
                                      "--seeds=[0,1]", "--name=early", "--up_to=2500", f"--output_dir={tmp_path / 'out'}"])
    with pytest.raises(SystemExit, match=r"a0_s0/summary.json has no evaluation at --up_to=2500"):
        gather_games.main()


def test_teacher_on_policy_splits_beta_by_whether_the_teacher_points_right():
    """beta_t's mean where the Teacher's direction agrees with the oracle's (cos > 0) and where it does not, per
    group; an empty side is None, not a number."""
    import teacher_on_policy

    def row(episode, succeeded, teacher_cos, beta):
        return {"episode": episode, "succeeded": succeeded, "grasped": False, "ranks_expert_higher": True,
                "teacher_cos": teacher_cos, "critic_cos": 0.0, "teacher_critic_cos": 0.0, "beta": beta,
                "subgoal_error_m": 0.01}

    rows = [row(0, True, 0.8, 0.9), row(0, True, 0.4, 0.7), row(1, False, -0.5, 0.1), row(1, False, 0.6, 0.5)]
    rows[2]["subgoal_error_m"] = 0.05  # the Learner 5 cm from the expert's plan
    summary = teacher_on_policy.summarise(rows)
    assert summary["off_plan"]["decisions"] == 1 and summary["off_plan"]["beta_mean_teacher_wrong"] == pytest.approx(0.1)
    assert summary["all"]["beta_mean_teacher_right"] == pytest.approx(0.7)
    assert summary["all"]["beta_mean_teacher_wrong"] == pytest.approx(0.1)
    assert summary["succeeded_episodes"]["beta_mean_teacher_wrong"] is None
    assert summary["failed_episodes"]["beta_mean_teacher_right"] == pytest.approx(0.5)


def test_libero_harness_averages_beta_where_the_teacher_is_right_and_wrong_over_seeds():
    """The LIBERO harness's coupling row: per-seed teacher_on_policy summaries averaged, a side no seed saw is None."""
    import libero_object

    def summary(beta_right, beta_wrong, right_share):
        group = {"decisions": 10, "beta_mean": 0.5, "beta_mean_teacher_right": beta_right,
                 "beta_mean_teacher_wrong": beta_wrong, "teacher_cos_mean": 0.1, "teacher_cos_positive": right_share,
                 "critic_cos_mean": 0.0, "ranks_expert_higher": 0.5}
        return {"episodes": 2, "succeeded": 1, "all": group, "off_plan": {"decisions": 0}}

    row = libero_object.on_policy_row([summary(0.6, 0.2, 0.7), summary(0.8, None, 1.0)])
    assert row["episodes"] == 4 and row["succeeded"] == 2 and row["decisions"] == 20
    assert row["off_plan_decisions"] == 0 and row["off_plan_beta_mean"] is None
    assert row["beta_mean_teacher_right"] == pytest.approx(0.7) and row["beta_mean_teacher_right_std"] == pytest.approx(0.1)
    assert row["beta_mean_teacher_wrong"] == pytest.approx(0.2) and row["teacher_cos_positive"] == pytest.approx(0.85)
    assert libero_object.on_policy_row([summary(0.6, None, 1.0)])["beta_mean_teacher_wrong"] is None


def test_libero_harness_freezes_a_transplanted_bad_teacher_and_shares_the_no_teacher_game(tmp_path, monkeypatch):
    """A bad-Teacher row: the clean Learner with the variant's Teacher, frozen in its games (teacher_lr 0); the
    game without a Teacher is the clean row's own run, not a second one. The steps are recorded, not run."""
    import libero_object

    calls = []

    def fake_offline(args, task, variant, seed, data):
        return {"success_once": 1.0, "train_s": 1.0}, tmp_path / f"offline_{variant}_s{seed}"

    def fake_game(args, task, row, seed, preset, data, checkpoint, teacher_lr=None):
        calls.append((row, preset, Path(checkpoint).name, teacher_lr))
        return {"description": preset, "success_after": {"success_once": 1.0, "success_at_end": 1.0},
                "success_before": {"success_once": 1.0, "success_at_end": 1.0}, "beta": {"mean": None},
                "queries": {"used": 0}, "wall_s": 1.0, "evals": [{"env_step": 0, "success_once": 1.0}]}

    monkeypatch.setattr(libero_object, "dataset", lambda args, task, variant: tmp_path / f"data_{variant}")
    monkeypatch.setattr(libero_object, "offline", fake_offline)
    monkeypatch.setattr(libero_object, "game", fake_game)
    monkeypatch.setattr(libero_object, "transplanted",
                        lambda args, task, bad, seed, learner, teacher: tmp_path / f"{learner.name}+{teacher.name}")
    args = libero_object.LiberoObjectConfig(variants=["clean"], bad_teachers=["adversarial"], presets=["A0_dir", "A1"],
                                            magic_dir=tmp_path / "runs", output_dir=tmp_path / "results", name="t")
    result = libero_object.run(args, "test")
    assert ("clean+adversarial_teacher", "A0_dir", "offline_clean_s0+offline_adversarial_s0", 0.0) in calls
    assert calls.count(("clean", "A1", "offline_clean_s0", None)) == 2  # the clean row's, reused by the bad row
    assert ("clean", "A0_dir", "offline_clean_s0", None) in calls  # a clean Teacher keeps learning
    row = result["tasks"]["0"]["clean+adversarial_teacher"]
    assert row["learner"] == "clean" and row["teacher"] == "adversarial" and "A1" in row
    assert (tmp_path / "results" / "t.png").exists()


def test_libero_harness_passes_the_clip_to_its_games_and_keeps_their_folders_apart(tmp_path, monkeypatch):
    """--grad_clip=per_module reaches each game's GameConfig, in a run folder of its own ("_pm"); joint keeps the old;
    so does --coupling_flow_steps (null, the committed games' whole unroll, keeps the untagged folder)."""
    import libero_object
    import lerobot_magic.game.loop as loop

    played = []

    def fake_run_game(cfg, given_flags=None):
        played.append(cfg)
        assert "distill_weight" in given_flags  # the harness's pull wins over a preset's, as a typed flag does
        cfg.output_dir.mkdir(parents=True)
        (cfg.output_dir / "summary.json").write_text("{}")

    monkeypatch.setattr(loop, "run_game", fake_run_game)
    for grad_clip in ("joint", "per_module"):
        args = libero_object.LiberoObjectConfig(distill_weight=300, grad_clip=grad_clip, magic_dir=tmp_path,
                                                coupling_flow_steps=None)
        libero_object.game(args, 1, "clean", 0, "A0", tmp_path / "task1_clean", tmp_path / "ckpt")
    # the game's one-pass coupling VJP (the default) plays in a folder of its own, apart from the committed unroll's
    libero_object.game(libero_object.LiberoObjectConfig(distill_weight=300, magic_dir=tmp_path), 1, "clean", 0, "A0",
                       tmp_path / "task1_clean", tmp_path / "ckpt")
    assert [(c.output_dir.name, c.grad_clip, c.coupling_flow_steps) for c in played] == [
        ("game_task1_clean_A0_distill300_s0", "joint", None), ("game_task1_clean_A0_distill300_pm_s0", "per_module", None),
        ("game_task1_clean_A0_distill300_vjp1_s0", "joint", 1)]


def test_libero_harness_gather_only_reports_what_exists_and_names_what_is_missing(tmp_path):
    """--gather_only starts nothing: a row without its offline run is left out, a preset without its game too,
    and each absent run is named."""
    import libero_object

    runs = tmp_path / "runs"
    for variant in ("clean", "noisy_high"):
        (tmp_path / "raw" / f"task0_{variant}").mkdir(parents=True)
        (runs / f"task0_{variant}").mkdir(parents=True)
    (runs / "train_task0_clean_s0").mkdir()
    (runs / "train_task0_clean_s0" / "summary.json").write_text(json.dumps({"success_once": 0.9, "train_s": 5.0}))
    args = libero_object.LiberoObjectConfig(variants=["clean", "noisy_high"], presets=["A1"], gather_only=True,
                                            work_dir=tmp_path / "raw", magic_dir=runs, coupling_flow_steps=None,
                                            output_dir=tmp_path / "results", name="g")
    result = libero_object.run(args, "test")
    assert list(result["tasks"]["0"]) == ["clean"] and "A1" not in result["tasks"]["0"]["clean"]
    assert result["tasks"]["0"]["clean"]["offline_success_once"] == pytest.approx(0.9)
    assert sorted(Path(m).name for m in result["missing"]) == ["game_task0_clean_A1_s0", "train_task0_noisy_high_s0"]
    # games with another distillation weight are other runs: their own folders, never the default's reused
    args.distill_weight = 300.0
    assert "game_task0_clean_A1_distill300_s0" in [Path(m).name for m in libero_object.run(args, "test")["missing"]]


def test_critic_probe_puts_the_subgoal_in_each_objects_frame():
    """critic_probe's `eye+frames` input: the anchors are the layout's objects and goal relative to the TCP in
    segment units, and the critic's gradient w.r.t. the subgoal flows through g - anchor as well as through g."""
    import critic_probe
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from conftest import TINY_POLICY
    from lerobot_magic.envs.maniskill import OBS_ENV_STATE, OBS_TCP_POSE
    from lerobot_policy_magic import MagicConfig

    meta = LeRobotDatasetMetadata("local/pickcube_state", root=STATE_DATASET)
    policy = make_policy(MagicConfig(**TINY_POLICY), ds_meta=meta)
    assert [kind for _, kind in policy.env_state_layout][:1] == ["cube_pose"]
    tcp = torch.tensor([[0.1, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0]])
    width = policy.config.input_features[OBS_ENV_STATE].shape[0]
    env_state = torch.zeros(1, width)
    env_state[0, :3] = torch.tensor([0.1, 0.05, 0.02])  # the cube's position
    anchors = critic_probe.anchors_of(policy, {OBS_TCP_POSE: tcp, OBS_ENV_STATE: env_state})
    scale = policy.config.position_scale
    torch.testing.assert_close(anchors[0, 0], torch.tensor([0.0, 0.05, -0.18]) / scale)
    torch.manual_seed(0)
    s, g = torch.zeros(1, 8), torch.zeros(1, 10)
    for frames in (True, False):  # only the frames input reads where the objects are
        critic = critic_probe.ProbeCritic(8, anchors.shape[1], 16, frames=frames)
        moved = critic(s, anchors + 1.0, g) - critic(s, anchors, g)
        assert bool(moved.abs().max() > 1e-6) == frames


def test_transplant_takes_only_the_named_modules_and_refuses_unknown_ones(tmp_path, monkeypatch):
    """A checkpoint given back one module of another (`--parts`): those tensors are the donor's, every other one
    and the config stay the receiver's; a prefix that names nothing is an error naming the prefixes there are."""
    import torch
    import transplant_teacher
    from safetensors.torch import load_file, save_file

    def checkpoint(name: str, value: float) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        save_file({k: torch.full((2,), value) for k in ("teacher.ebm.w", "brain.one_step.w", "muscle.velocity.w")},
                  folder / "model.safetensors")
        (folder / "config.json").write_text(json.dumps({"who": name}))
        return folder

    receiver, donor = checkpoint("game", 1.0), checkpoint("start", 2.0)
    argv = ["transplant_teacher.py", f"--learner={receiver}", f"--teacher={donor}"]
    monkeypatch.setattr(sys, "argv", argv + [f"--output={tmp_path / 'hybrid'}", "--parts=[brain.one_step]"])
    transplant_teacher.main()
    weights = load_file(tmp_path / "hybrid" / "model.safetensors")
    assert {k: float(v[0]) for k, v in weights.items()} == {"teacher.ebm.w": 1.0, "brain.one_step.w": 2.0,
                                                             "muscle.velocity.w": 1.0}
    assert json.loads((tmp_path / "hybrid" / "config.json").read_text()) == {"who": "game"}
    monkeypatch.setattr(sys, "argv", argv + [f"--output={tmp_path / 'none'}", "--parts=[brian]"])
    with pytest.raises(SystemExit, match="name no tensor.*brain.one_step"):
        transplant_teacher.main()
    assert not (tmp_path / "none").exists()
