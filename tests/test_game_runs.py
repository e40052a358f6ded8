"""The game in real ManiSkill (PickCube-v1, CPU): every preset, beta_t in rerun, NaN stops, the segment env."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from game_helpers import tiny_game
from lerobot_magic.game.checkpoint import PRETRAINED, last_checkpoint, load_game_state
from lerobot_magic.game.loop import Game
from lerobot_magic.game.players import NonFiniteError
from lerobot_magic.game.replay import discounted_sum
from lerobot_magic.game.segment_env import SegmentEnv


def load_policy(checkpoint: Path):
    import lerobot_policy_magic  # noqa: F401
    from lerobot_policy_magic import MagicPolicy

    return MagicPolicy.from_pretrained(checkpoint / PRETRAINED)


def metric_rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("preset", ["A0", "A1", "A2", "A3", "A4", "A5", "A6", "A7", "A9", "A10", "A0_dir", "A4_dir_beta1",
                                    "A0_dir_outcome", "A0_dir_outcome_sceptical"])
def test_every_preset_plays_and_logs(tmp_path, preset):
    game = Game(tiny_game(tmp_path, preset=preset))
    demo_rows = len(game.expert_buffer)
    summary = game.run()
    rows = metric_rows(tmp_path)
    assert summary["env_steps"] == 240 and summary["learner_updates"] > 0 and len(rows) >= 2
    assert summary["episodes"] >= 2  # 48-step episodes: the game resets in between
    betas = [r["coupling/beta_mean"] for r in rows]
    assert all(0.0 <= b <= 1.0 for b in betas)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert set(saved) >= {"success_before", "success_after", "beta", "env_steps_per_s", "critic_auc"}
    assert saved["critic_auc"] is None or 0.0 <= saved["critic_auc"] <= 1.0
    # the game's own rate excludes its evaluations; play_s is rounded to 0.01 s and the rate to 0.1
    play_s = saved["play_s"]
    assert 0 < play_s < saved["wall_s"]
    assert 240 / (play_s + 0.005) - 0.05 <= saved["env_steps_per_s"] <= 240 / (play_s - 0.005) + 0.05
    assert (tmp_path / "game_curves.png").stat().st_size > 10_000
    policy = load_policy(last_checkpoint(tmp_path))  # the final checkpoint is a LeRobot policy
    last = rows[-1]
    after_warmup = [r for r in rows if r["update"] > 4]
    online_interventions = int(game.online.storage["intervention"][: len(game.online)].sum())
    added = len(game.expert_buffer) - demo_rows
    if preset in ("A0", "A2", "A3", "A5", "A6", "A7"):
        assert policy.config.coupling == {"A5": "threshold", "A6": "advantage"}.get(preset, "agreement")
    if preset in ("A0", "A2", "A5", "A6", "A7"):
        assert "teacher/ebm_margin_learner" not in last  # the Learner's segments are no negatives by default
    if preset not in ("A9", "A10"):  # FQL: the one-step policy acts and climbs Q_shaped
        assert policy.config.brain_actor == "one_step" and "brain/q_loss" in last and "brain/distill_loss" in last
    else:
        assert policy.config.brain_actor == "flow" and "brain/q_loss" not in last
    if preset == "A0":
        assert betas[0] == 0.5 and any(b != 0.5 for b in betas[1:])  # warm-up beta_0, then the coupling
        ratios = [r["learner/lr"] / r["teacher/lr"] for r in rows]
        assert all(a > b for a, b in zip(ratios, ratios[1:]))  # alpha^L_n / alpha^T_n falls as the game goes
    if preset in ("A1", "A9", "A10"):
        assert all(b == 0.0 for b in betas) and last["teacher/reward_mean"] == 0.0
        assert not any(k.startswith("teacher/infonce") for k in last)  # no Teacher updates
    if preset == "A2":
        assert "teacher/fm_loss" not in last and "teacher/infonce_loss" in last
    if preset == "A3":
        assert "teacher/infonce_loss" not in last and "teacher/fm_loss" in last
    if preset == "A4":
        assert all(r["teacher/reward_mean"] <= 0 for r in rows)  # -distance to the expert's segment
        tau, tau_expert = game.online.storage["tau"][: len(game.online)], game.online.storage["tau_expert"][: len(game.online)]
        assert not torch.allclose(tau, tau_expert)  # the expert's lookahead, not the Learner's own segment
    if preset in ("A0_dir", "A4_dir_beta1"):  # the Teacher's direction steers the one-step policy, gated by beta
        steered = [r for r in after_warmup if "brain/direction_beta_mean" in r]
        assert steered and all(r["brain/direction_norm"] > 0 for r in steered)
        assert all(0.0 <= r["brain/direction_beta_mean"] <= 1.0 for r in steered)
    if preset == "A4_dir_beta1":
        assert policy.config.coupling == "fixed" and all(r["brain/direction_beta_mean"] == 1.0 for r in steered)
        assert all(r["coupling/beta_mean"] == 1.0 for r in after_warmup)
    if preset.startswith("A0_dir_outcome"):  # beta is the A/B's posterior probability, the same for every row
        from lerobot_magic.coupling import probability_greater

        trial = summary["outcome_trial"]
        assert policy.config.coupling == "outcome" and sum(trial["episodes"]) == summary["episodes"]
        assert min(trial["episodes"]) >= 1  # episodes alternate between the arms
        (plain_s, steered_s), (plain_n, steered_n) = trial["successes"], trial["episodes"]
        assert trial["beta"] == probability_greater(steered_s, steered_n, plain_s, plain_n)
        measured = [r for r in after_warmup if r["coupling/outcome_beta"] is not None]
        sceptical = preset.endswith("sceptical")  # then beta = max(0, 2 P - 1): zero until the steered arm leads
        applied = (lambda p: max(0.0, 2 * p - 1)) if sceptical else (lambda p: p)
        assert measured and all(r["coupling/beta_mean"] == pytest.approx(applied(r["coupling/outcome_beta"]))
                                for r in measured)
        assert all(r["coupling/beta_std"] < 1e-6 for r in measured)  # one beta for every row (float32 std of a constant)
    if preset == "A5":
        assert all(abs(b * 16 - round(b * 16)) < 1e-6 for b in (r["coupling/beta_mean"] for r in after_warmup))
    if preset == "A6":
        assert all(0.0 < r["coupling/beta_mean"] < 1.0 for r in after_warmup)
    if preset == "A7":
        assert "teacher/ebm_margin_shuffle0" in last and "teacher/ebm_margin_reversed" not in last
    if preset == "A9":
        assert summary["queries"]["labels"] == 6 == added  # every visited state labelled until the budget
        assert online_interventions == 0  # the Learner kept executing
    if preset == "A10":
        takeovers = summary["queries"]["takeovers"]
        assert 0 < takeovers <= 6 and online_interventions == takeovers == added
        assert summary["queries"]["novel"] + summary["queries"]["risky"] == takeovers
    if preset not in ("A9", "A10"):
        assert added == 0 and summary["queries"]["used"] == 0


def test_outcome_coupling_steers_every_other_episode_along_the_teachers_direction(tmp_path):
    from lerobot_magic.envs.maniskill import OBS_TCP_POSE
    from lerobot_magic.game.loop import to_tensor_obs
    from lerobot_magic.learner.objective import teacher_pullback

    game = Game(tiny_game(tmp_path, preset="A0_dir_outcome", outcome_step=0.03))
    players, policy = game.players, game.policy
    try:
        game.env.reset()
        batch = players.policy_obs(to_tensor_obs({k: game.env.obs[k] for k in game.obs_keys}), "")
        with torch.no_grad():
            s = policy.encode(batch)
            g = policy.choose_subgoal(s)
        torch.manual_seed(0)
        moved = players.steer_subgoal(batch, s, g)
        torch.manual_seed(0)  # the same Muscle noise: the same pulled-back direction
        v_t, _ = teacher_pullback(policy, s, g, batch[OBS_TCP_POSE], policy.teacher_obs_of(batch), players.signal, None)
    finally:
        game.env.close()
    step = (moved - g)[:, :3] * policy.config.position_scale  # metres
    torch.testing.assert_close(step.norm(dim=-1), torch.full((len(g),), 0.03))
    torch.testing.assert_close(torch.nn.functional.cosine_similarity(step, v_t[:, :3]), torch.ones(len(g)))
    assert torch.equal(moved[:, 3:], g[:, 3:])  # rotation and gripper as the Learner chose them
    # The A/B's bookkeeping, two sub-envs: they start on alternate arms, and each finished episode is evidence.
    assert players.steered_episodes(2).tolist() == [False, True]
    players.follow_trial(success=np.array([True, False]), done=np.array([False, False]))
    assert players.trial.episodes == [0, 0] and policy.outcome_beta is None
    players.follow_trial(success=np.array([False, False]), done=np.array([True, True]))  # sub-env 0 had succeeded
    assert players.trial.episodes == [1, 1] and players.trial.successes == [1, 0]
    assert players.steered_episodes(2).tolist() == [True, False] and policy.outcome_beta < 0.5
    # Thompson allocation: each finished episode's next arm is drawn from the evidence, steered with P(p_s > p_p).
    players.cfg.outcome_allocation = "thompson"
    players.trial.load_state_dict({"successes": [120, 2], "episodes": [200, 40]})  # the Teacher's arm far behind
    arms = []
    for _ in range(10):
        players.follow_trial(success=np.array([False, False]), done=np.array([True, True]))
        arms += players.steered_episodes(2).tolist()
    assert players.trial.episodes == [201 + arms[:-2].count(False), 41 + arms[:-2].count(True)]
    assert sum(arms) <= 1  # P(p_steered > p_plain) stays below 1e-6 on this evidence: the plain arm, nearly always
    saved = players.state_dict()["trial"]
    players.load_state_dict({**players.state_dict(), "trial": saved})
    assert players.steered_episodes(2).tolist() == saved["episode_steered"]  # resumed on the arms it was given
    with pytest.raises(ValueError, match="outcome_step"):
        tiny_game(tmp_path, preset="A0_dir_outcome", outcome_step=0.0).validate()
    with pytest.raises(ValueError, match="outcome_allocation"):
        tiny_game(tmp_path, preset="A0_dir_outcome", outcome_allocation="coin").validate()


def hold_segment(obs: dict) -> np.ndarray:
    """(N, 16, 7) pd_ee_pose targets that keep the TCP where it is, gripper open: a Learner that does nothing."""
    from lerobot_magic import se3

    tcp = torch.from_numpy(obs["observation.tcp_pose"]).double()
    euler = se3.matrix_to_euler_xyz(se3.quaternion_to_matrix(tcp[:, 3:]))
    action = torch.cat([tcp[:, :3], euler, torch.ones(len(tcp), 1, dtype=tcp.dtype)], -1).float().numpy()
    return np.repeat(action[:, None], 16, 1)


def rerun_scalars(rrd: Path, entity: str) -> dict[int, float]:
    """env_step -> value of a scalar entity, read back with the rerun CLI."""
    text = subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "print", "-vvv", str(rrd)],
                          capture_output=True, text=True, check=True).stdout
    values = {}
    for chunk in text.split("Chunk(")[1:]:
        if f"- {entity} -" not in chunk.splitlines()[0]:
            continue
        for step, value in re.findall(r"┆ (\d+)\s+┆ [^┆]+┆ \[([-+0-9.e]+)\]", chunk):
            values[int(step)] = float(value)
    return values


def test_frame_rows_and_extra_task_critic_updates_play(tmp_path):
    """`--online_rows=frames --task_critic_updates=3`: the online buffer holds one row per executed step of the
    finished episodes (none of them expert rows), and each decision after learning starts adds 3 Q_task-only
    updates beside the joint ones."""
    game = Game(tiny_game(tmp_path, preset="A1", online_rows="frames", task_critic_updates=3))
    summary = game.run()
    online = game.online.ordered()
    finished = summary["episodes"] * 48  # 48-step episodes; the one still running at the end is not stored
    assert len(online["reward"]) == finished > 0 and not online["expert"].any()
    assert online["num_steps"].max() == game.policy.config.n_action_steps
    assert summary["task_critic_updates"] == 3 * summary["learner_updates"] // game.cfg.updates_per_segment > 0

def test_a_frozen_teacher_is_not_stepped(tmp_path):
    """`--teacher_lr=0` (a transplanted Teacher held fixed): no Teacher step runs and no Teacher parameter moves,
    while the Learner and the coupling play on; at its default step size the Teacher takes `teacher_steps` steps per
    Learner update, counted in the summary."""
    frozen = Game(tiny_game(tmp_path / "frozen", preset="A0", teacher_lr=0.0))
    before = {k: v.clone() for k, v in frozen.policy.teacher.named_parameters()}
    summary = frozen.run()
    assert summary["learner_updates"] > 0 and summary["teacher_updates"] == 0
    assert all(torch.equal(before[k], v) for k, v in frozen.policy.teacher.named_parameters())
    assert any(r.get("coupling/beta_mean", 0) > 0 for r in metric_rows(tmp_path / "frozen"))
    playing = Game(tiny_game(tmp_path / "playing", preset="A0"))
    summary = playing.run()
    assert summary["teacher_updates"] == summary["learner_updates"] * playing.cfg.teacher_steps > 0



def test_per_module_clip_plays_and_logs_each_modules_norm(tmp_path):
    """`--grad_clip=per_module`: the game runs, and each logged update names the five modules' norms, whose
    root sum of squares is the Learner's total norm."""
    Game(tiny_game(tmp_path, preset="A0", grad_clip="per_module")).run()
    rows = [r for r in metric_rows(tmp_path) if "learner/grad_norm" in r]
    assert rows
    for r in rows:
        parts = [r[f"learner/grad_norm/{m}"] for m in ("eye", "brain", "muscle", "q_task", "q_shaped")]
        assert r["learner/grad_norm"] == pytest.approx(float(np.linalg.norm(parts)), rel=1e-3)


def test_beta_reaches_rerun_on_the_env_step_timeline(tmp_path):
    summary = Game(tiny_game(tmp_path, preset="A0", rerun="save", warmup_steps=2)).run()
    rrd = Path(summary["rerun"])
    assert rrd == tmp_path / "game.rrd" and rrd.stat().st_size > 0
    beta = rerun_scalars(rrd, "/coupling/beta")
    assert sorted(beta) == list(range(240))  # one value per env step
    assert all(0.0 <= b <= 1.0 for b in beta.values())
    assert beta[0] == 0.5  # warm-up
    assert len({round(b, 6) for b in beta.values()}) > 2  # then per-state values
    success = rerun_scalars(rrd, "/env/success")
    assert sorted(success) == list(range(240))
    for entity in ("/teacher/R_T", "/critic/Q_task", "/critic/Q_shaped"):
        assert len(rerun_scalars(rrd, entity)) == 240, entity


def test_non_finite_reward_stops_the_run_and_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    calls = {"n": 0}
    original = SegmentEnv.run_segment

    def corrupted(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 5:
            result.rewards[0, 3] = np.nan
        return result

    monkeypatch.setattr(SegmentEnv, "run_segment", corrupted)
    with pytest.raises(NonFiniteError, match="non-finite reward .* at env step 32"):  # the env in this process
        Game(tiny_game(tmp_path, save_freq=16, env={"overlap_sim": False})).run()
    checkpoint = last_checkpoint(tmp_path)
    assert checkpoint.name == "000000032"  # 8-step decisions: saved after the 4th; the 5th brought the NaN
    assert load_game_state(checkpoint)["state"]["env_step"] == 32
    load_policy(checkpoint)
    assert not list((tmp_path / "checkpoints").glob(".tmp-*"))


def test_expert_lookahead_is_undone_and_takeover_is_the_expert():
    env = SegmentEnv("PickCube-v1", horizon=16, seed=5, with_expert=True)
    try:
        obs = env.reset()
        before = {k: v.copy() for k, v in obs.items()}
        lookahead = env.expert_lookahead()
        assert lookahead.num_steps[0] == 16 and lookahead.took_over[0]
        restored = env.adapter(env.unwrapped.get_obs())
        for key in before:
            np.testing.assert_allclose(restored[key], before[key], atol=1e-6, err_msg=key)
        assert int(env.unwrapped.elapsed_steps[0]) == 0
        hold = hold_segment(obs)
        taken = env.run_segment(hold, takeover=np.array([True]))
        assert taken.took_over[0]
        moved = np.linalg.norm(taken.actions[0, -1, :3] - obs["observation.tcp_pose"][0, :3])
        assert moved > 0.02  # the expert moved towards the cube instead
        short = env.run_segment(hold, max_steps=5)
        assert short.num_steps[0] == 5 and not short.done[0]
        assert env.episode_steps[0] == 21
    finally:
        env.close()


def test_dense_rewards_follow_maniskills_reward_of_the_state_reached():
    """The dense R_env modes, online, from the same seed and the expert's same first segment. phi = ManiSkill's
    normalized dense reward read from the scene. dense_potential: per step success + gamma phi(s') - phi(s), so
    over a segment sum_k gamma^k r_k = successes + gamma^n phi(s_n) - phi(s_0) (the demo rows' rule); the expert
    reaches towards the cube, a positive return. normalized_dense: (1 - gamma) phi(s') per step, the same phi."""
    gamma = 0.99  # the critics' (at 0.9, gamma^16 phi(s_16) would not cover phi(s_0) this early)
    results, phis = {}, {}
    for mode in ("dense_potential", "normalized_dense"):
        env = SegmentEnv("PickCube-v1", horizon=16, seed=5, with_expert=True, reward_mode=mode, gamma=gamma)
        try:
            env.reset()
            phi = lambda: float(env._potentials(None, env.unwrapped.get_info())[0])  # noqa: E731
            phi_0 = phi()
            assert phi_0 == pytest.approx(float(env.potential[0])) and 0.0 < phi_0 < 1.0
            results[mode] = env.run_segment(env.expert_lookahead().actions, takeover=np.array([True]))
            phis[mode] = (phi_0, phi())
            assert phi() == pytest.approx(float(env.potential[0]))
        finally:
            env.close()
    shaped, absorbing = results["dense_potential"], results["normalized_dense"]
    (phi_0, phi_n), n = phis["dense_potential"], int(shaped.num_steps[0])
    assert n == 16 and not shaped.success[0].any() and phis["normalized_dense"] == pytest.approx((phi_0, phi_n))
    segment_return = float(discounted_sum(torch.from_numpy(shaped.rewards), torch.tensor([n]), gamma)[0])
    assert segment_return == pytest.approx(gamma**n * phi_n - phi_0, abs=1e-5) and phi_n > phi_0 and segment_return > 0
    next_phi = absorbing.rewards[0] / (1 - gamma)  # phi(s_1) ... phi(s_16)
    assert next_phi[-1] == pytest.approx(phi_n, abs=1e-5)
    np.testing.assert_allclose(shaped.rewards[0], gamma * next_phi - np.concatenate([[phi_0], next_phi[:-1]]), atol=1e-5)


def test_successful_episodes_join_the_demos_frame_by_frame():
    """`--successes_join_demos=frames`: a successful episode becomes D_E rows exactly as a recorded demo
    does (every executed step a start, built by the demos' own frame_transitions); a failed one does not.
    With `--online_rows=frames` every finished episode, success or failure, becomes the same step rows in
    the online buffer, as the Learner's play (not expert)."""
    from types import SimpleNamespace

    from lerobot_magic.game.replay import SegmentReplay, frame_transitions, to_tensor_obs
    from lerobot_policy_magic import MagicConfig

    keys = ["observation.state", "observation.tcp_pose", "observation.environment_state"]
    c = MagicConfig(device="cpu")
    game = SimpleNamespace(cfg=SimpleNamespace(successes_join_demos="frames", online_rows="frames"),
                           policy=SimpleNamespace(config=c), obs_keys=keys, expert_buffer=SegmentReplay(1000),
                           online=SegmentReplay(1000), state={}, episode_rows=[])
    game._frame_rows = lambda pieces: Game._frame_rows(game, pieces)
    env = SegmentEnv("PickCube-v1", horizon=16, seed=5, with_expert=True, max_episode_steps=50)
    try:
        start = {k: v.copy() for k, v in env.reset().items()}
        results, previous_next = [], None
        while not (results and results[-1].done[0]):  # the expert drives: the episode succeeds
            before = {k: v.copy() for k, v in env.obs.items()}
            result = env.run_segment(hold_segment(env.obs), takeover=np.array([True]), max_steps=c.n_action_steps)
            for k in keys:  # each step records the observation it acted on
                np.testing.assert_array_equal(result.step_obs[k][:, 0], before[k])
                if previous_next is not None:
                    np.testing.assert_array_equal(before[k], previous_next[k])
            previous_next = {k: v.copy() for k, v in result.next_obs.items()}
            results.append(result)
            Game._follow_episodes(game, {}, result)
        assert results[-1].terminated[0] and results[-1].success[0].any()
        length = int(sum(r.num_steps[0] for r in results))
        joined = game.expert_buffer.ordered()
        assert len(joined["reward"]) == length == game.state["success_rows_joined"]
        np.testing.assert_array_equal(joined["obs/observation.state"][0].numpy(), start["observation.state"][0])
        steps = lambda field: np.concatenate([getattr(r, field)[0, : r.num_steps[0]] for r in results])  # noqa: E731
        obs = to_tensor_obs({k: np.concatenate([r.step_obs[k][0, : r.num_steps[0]] for r in results]) for k in keys})
        expected = frame_transitions(obs, torch.from_numpy(steps("actions")), torch.from_numpy(steps("success")),
                                     torch.zeros(length, dtype=torch.long), c.horizon, c.time_shift, c.gamma,
                                     c.position_scale, c.n_action_steps)
        for key, value in expected.items():
            torch.testing.assert_close(joined[key], value, msg=key)
        assert joined["expert"].all() and not joined["intervention"].any()  # a Teacher positive, not a query
        online = game.online.ordered()
        for key, value in expected.items():
            if key != "expert":
                torch.testing.assert_close(online[key], value, msg=key)
        assert not online["expert"].any()  # the same rows, as the Learner's play
        assert joined["terminated"][-1] and joined["reward"][-1] == 1.0 and joined["num_steps"][-1] == 1
        assert not joined["terminated"][:-8].any()  # only the last decision's rows reach the success

        env.reset()  # a Learner that holds still times out: nothing joins
        while True:
            result = env.run_segment(hold_segment(env.obs), max_steps=c.n_action_steps)
            Game._follow_episodes(game, {}, result)
            if result.done[0]:
                break
        assert result.truncated[0] and len(game.expert_buffer) == length and game.episode_rows == [[]]
        failed = {k: v[length:] for k, v in game.online.ordered().items()}  # ... but it is online play
        assert len(failed["reward"]) == 50 and not failed["expert"].any() and not failed["terminated"].any()
        assert failed["truncated"][-c.n_action_steps:].all() and not failed["truncated"][:-c.n_action_steps].any()
        assert (failed["reward"] == 0).all()
    finally:
        env.close()


def test_cpu_envs_across_worker_processes(tmp_path):
    from lerobot_magic.game.vector_env import ProcessSegmentEnv

    env = ProcessSegmentEnv(2, seed=20, task="PickCube-v1", horizon=16, with_expert=True)
    try:
        obs = env.reset()
        assert obs["observation.state"].shape == (2, 18)
        assert not np.allclose(obs["observation.environment_state"][0], obs["observation.environment_state"][1])
        env.expert_lookahead()
        np.testing.assert_array_equal(env.obs["observation.state"], obs["observation.state"])  # undone
        hold = hold_segment(obs)
        result = env.run_segment(hold, takeover=np.array([True, False]))
        assert result.took_over.tolist() == [True, False] and result.num_steps.tolist() == [16, 16]
        assert np.linalg.norm(result.actions[0, -1, :3] - hold[0, -1, :3]) > 0.02  # the expert moved
        np.testing.assert_allclose(result.actions[1], hold[1], atol=1e-6)  # the Learner's targets ran
        assert env.next_seeds == [22, 23]  # worker i draws seed + i, seed + i + 2, ...
        before = env.obs["observation.state"].copy()
        env.start_segment(hold_segment(env.obs), max_steps=4)  # returns at once; the workers step
        np.testing.assert_array_equal(env.obs["observation.state"], before)  # obs is the pre-segment one until collected
        with pytest.raises(RuntimeError, match="'expert_lookahead' while 'run_segment' is still running"):
            env.expert_lookahead()
        result = env.finish_segment()
        assert result.num_steps.tolist() == [4, 4]
        np.testing.assert_array_equal(env.obs["observation.state"], result.next_obs["observation.state"])
        with pytest.raises(RuntimeError, match="finish_segment\\(\\) without a start_segment"):
            env.finish_segment()
    finally:
        env.close()
    summary = Game(tiny_game(tmp_path, preset="A10", env_steps=96, learning_starts=32,
                             env={"num_workers": 2})).run()
    assert summary["env_steps"] == 96 and summary["segments"] >= 6 and summary["segments"] % 2 == 0  # 2 per decision


def test_the_sim_steps_in_its_worker_while_the_learner_updates(tmp_path, monkeypatch):
    """The default game (overlap_sim): every update runs while a segment is in flight in the worker, and
    every segment still reaches the online buffer."""
    from lerobot_magic.game.vector_env import ProcessSegmentEnv

    in_flight = []
    original = Game.update

    def update(self):
        in_flight.append(getattr(self.env, "_pending", None))  # a SegmentEnv has none
        return original(self)

    monkeypatch.setattr(Game, "update", update)
    game = Game(tiny_game(tmp_path / "overlapped", preset="A0"))
    assert isinstance(game.env, ProcessSegmentEnv) and game.overlaps
    assert torch.get_num_threads() <= max(1, (os.cpu_count() or 2) - 1)  # a core left to the sim's worker
    summary = game.run()
    assert summary["env_steps"] == 240 and summary["learner_updates"] == len(in_flight) > 0
    assert set(in_flight) == {"run_segment"}
    assert len(game.online) == summary["segments"] == 30  # 8-step decisions, none lost to the overlap
    # the first updates wait one segment longer than in turn-taking: learning_starts is read before the segment
    assert summary["learner_updates"] == 2 * (30 - 32 // 8)

    in_flight.clear()
    turns = Game(tiny_game(tmp_path / "turns", preset="A0", env={"overlap_sim": False}))
    assert isinstance(turns.env, SegmentEnv) and not turns.overlaps
    summary = turns.run()
    assert summary["learner_updates"] == 2 * (30 - 32 // 8 + 1) and set(in_flight) == {None}


def test_metrics_reach_weights_and_biases_offline(tmp_path, monkeypatch):
    """LeRobot's --wandb config drives the game's logger; offline mode writes the run next to the outputs."""
    from lerobot.configs.default import WandBConfig

    monkeypatch.setenv("WANDB_SILENT", "true")
    Game(tiny_game(tmp_path, env_steps=64, wandb=WandBConfig(enable=True, mode="offline", project="magic-test"))).run()
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert len(runs) == 1 and list(runs[0].glob("*.wandb"))


def test_evaluations_share_their_noise_and_leave_training_rng_alone(tmp_path):
    game = Game(tiny_game(tmp_path, eval_episodes=2))
    try:
        torch.manual_seed(5)
        first = game.evaluate()
        after_eval = torch.rand(3)
        torch.manual_seed(5)
        assert torch.equal(after_eval, torch.rand(3))  # evaluation forked the RNG
        assert game.evaluate() == {**first}  # the same seeds and the same sampler noise: the same outcome
    finally:
        game.env.close()
