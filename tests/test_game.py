"""The game's parts on their own: schedules, presets, replay, segment env, gates, Teacher negatives, Hub card."""

import dataclasses

import numpy as np
import pytest
import torch

from lerobot_magic.game.config import GameConfig
from lerobot_magic.game.interventions import QueryCounter, QueryGate
from lerobot_magic.game.presets import PRESETS, get_preset
from lerobot_magic.game.replay import SegmentReplay, demo_transitions, discounted_sum, frame_transitions
from lerobot_magic.game.schedules import RobbinsMonro, check_two_timescales, step_size_ratio

OBS_KEYS = ["observation.state", "observation.tcp_pose", "observation.environment_state"]


# ---------------------------------------------------------------------------- schedules (Proposition 1)
def test_default_schedules_make_the_teacher_the_fast_player():
    cfg = GameConfig()
    learner, teacher = RobbinsMonro(cfg.learner_kappa, cfg.schedule_n0), RobbinsMonro(cfg.teacher_kappa, cfg.schedule_n0)
    check_two_timescales(learner, teacher)
    ratios = [step_size_ratio(learner, teacher, cfg.learner_lr, cfg.teacher_lr, n) for n in (0, 10**4, 10**6, 10**9)]
    assert ratios[0] == pytest.approx(cfg.learner_lr / cfg.teacher_lr)
    assert all(a > b for a, b in zip(ratios, ratios[1:]))  # strictly decreasing ...
    assert ratios[-1] < 0.05 * ratios[0]  # ... towards 0, as a power law of exponent kappa_T - kappa_L
    slope = np.log(ratios[-1] / ratios[-2]) / np.log((1 + 10**9 / cfg.schedule_n0) / (1 + 10**6 / cfg.schedule_n0))
    assert slope == pytest.approx(cfg.teacher_kappa - cfg.learner_kappa, abs=1e-3)
    # Robbins-Monro: the mass of alpha_n over each block [N, 2N) grows with N (sum diverges), while
    # that of alpha_n^2 shrinks (sum converges). Blocks are integrated numerically: f is smooth.
    def block(f, N):
        n = np.linspace(N, 2 * N, 10_001)
        return np.trapezoid(f(n), n)

    for schedule in (learner, teacher):
        f = lambda n, s=schedule: (1.0 + n / s.n_0) ** -s.kappa  # noqa: E731
        masses = [block(f, N) for N in (10**6, 10**8, 10**10)]
        squares = [block(lambda n: f(n) ** 2, N) for N in (10**6, 10**8, 10**10)]
        assert masses[0] < masses[1] < masses[2]
        assert squares[0] > squares[1] > squares[2]


def test_schedules_refuse_what_breaks_proposition_1():
    with pytest.raises(ValueError, match="kappa"):
        RobbinsMonro(0.5)
    with pytest.raises(ValueError, match="learner_kappa > teacher_kappa"):
        check_two_timescales(RobbinsMonro(0.6), RobbinsMonro(0.9))


def test_scheduler_follows_the_factor():
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    schedule = RobbinsMonro(0.9, n_0=10)
    sched = schedule.scheduler(opt)
    for _ in range(30):
        opt.step()
        sched.step()
    assert opt.param_groups[0]["lr"] == pytest.approx(schedule.factor(30))


# ---------------------------------------------------------------------------- presets are data
def test_presets_name_only_real_fields():
    import lerobot_policy_magic  # noqa: F401
    from lerobot_policy_magic import MagicConfig

    policy_fields = {f.name for f in dataclasses.fields(MagicConfig)}
    game_fields = {f.name for f in dataclasses.fields(GameConfig)}
    assert list(PRESETS) == ["A0", "A1", "A2", "A3", "A4", "A5", "A6", "A7", "A9", "A10",
                             "A0_beta1", "A0_dir", "A0_dir_beta1", "A6_dir", "A4_dir_beta1", "A0_dir_outcome",
                             "A0_dir_outcome_sceptical"]
    for name, preset in PRESETS.items():
        assert set(preset.policy) <= policy_fields, name
        assert set(preset.game) <= game_fields, name
    assert PRESETS["A4"].game["teacher"] == "oracle" and PRESETS["A9"].game["queries"] == "dagger"
    # the direction presets differ from A0 / A4 in the actor's Teacher term (at the pull it was measured at) and, for
    # beta1, the coupling only
    for name, base in (("A0_dir", "A0"), ("A0_dir_beta1", "A0"), ("A6_dir", "A6"), ("A4_dir_beta1", "A4")):
        assert PRESETS[name].game == {**PRESETS[base].game, "teacher_direction_weight": 1.0, "distill_weight": 10.0}, name
    assert PRESETS["A0_dir_outcome"].game == PRESETS["A0_dir"].game
    assert PRESETS["A0_dir_outcome"].policy == {**PRESETS["A0"].policy, "coupling": "outcome"}
    assert PRESETS["A0_dir_outcome_sceptical"].game == PRESETS["A0_dir"].game
    assert PRESETS["A0_dir_outcome_sceptical"].policy == {**PRESETS["A0_dir_outcome"].policy, "outcome_sceptical": True,
                                                          "beta_0": 0.0}
    assert PRESETS["A0_dir"].policy == PRESETS["A0"].policy and PRESETS["A6_dir"].policy == PRESETS["A6"].policy
    # a fixed shaped reward: A0 with the coupling replaced by beta = 1, nothing else
    assert PRESETS["A0_beta1"].game == PRESETS["A0"].game
    assert PRESETS["A0_beta1"].policy == {**PRESETS["A0"].policy, "coupling": "fixed", "beta_fixed": 1.0}
    assert PRESETS["A4_dir_beta1"].policy == {**PRESETS["A4"].policy, "coupling": "fixed", "beta_fixed": 1.0}
    with pytest.raises(ValueError, match="unknown preset 'A8'"):
        get_preset("A8")


def test_no_preset_names_in_the_loop_code():
    from pathlib import Path

    import lerobot_magic.game as game

    for path in Path(game.__file__).parent.glob("*.py"):
        if path.name in ("presets.py", "config.py", "hub.py"):
            continue
        text = path.read_text()
        assert not any(f'"{name}"' in text for name in PRESETS), f"{path.name} branches on a preset name"


# ---------------------------------------------------------------------------- replay
def test_ring_buffer_keeps_the_newest_and_round_trips():
    buf = SegmentReplay(5)
    buf.add({"x": torch.arange(3.0)[:, None], "flag": torch.tensor([True, False, True])})
    buf.add({"x": torch.arange(3.0, 7.0)[:, None], "flag": torch.tensor([False, False, True, True])})
    assert len(buf) == 5
    assert sorted(buf.storage["x"].squeeze(-1).tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]
    clone = SegmentReplay(1)
    clone.load_state_dict(buf.state_dict())
    assert torch.equal(clone.storage["x"], buf.storage["x"]) and clone.cursor == buf.cursor
    assert sorted(buf.storage["x"][buf.where("flag")].squeeze(-1).tolist()) == [2.0, 5.0, 6.0]
    with pytest.raises(KeyError, match="differ"):
        buf.add({"x": torch.zeros(1, 1)})


def test_demo_transitions_end_episodes_as_the_data_says(state_dataset_root):
    rows = demo_transitions(state_dataset_root, "local/pickcube_state", horizon=16, time_shift=8, gamma=0.9,
                            position_scale=0.1, obs_keys=OBS_KEYS)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    table = LeRobotDataset("local/pickcube_state", root=state_dataset_root).hf_dataset.with_format("torch")[:]
    success = table["next.success"].reshape(-1).bool()
    first = int(torch.nonzero(success & (table["episode_index"] == 0))[0])  # episode 0's first success frame
    assert first > 20 and bool(success[first + 1])  # the demo goes on holding the success
    # A segment before the success stays open; one that reaches it ends there, like the online episode.
    assert rows["num_steps"][0] == 16 and not rows["terminated"][0] and rows["reward"][0] == 0
    assert torch.equal(rows["next_obs/observation.state"][0], table["observation.state"][16])
    k = first - 3
    assert rows["num_steps"][k] == 4 and rows["terminated"][k] and not rows["truncated"][k]
    assert rows["reward"][k] == pytest.approx(0.9**3)
    assert torch.equal(rows["next_obs/observation.state"][k], table["observation.state"][first + 1])
    assert rows["num_steps"][first + 1] == 1 and rows["reward"][first + 1] == 1.0  # a successful state ends at once
    assert not rows["truncated"].any()  # every shipped demo succeeds
    # The time-shifted segment is this one 8 steps later; demos are their own expert reference.
    assert torch.allclose(rows["tau_shifted"][0, :8, 3:], rows["tau"][0, 8:, 3:], atol=1e-6)
    assert torch.equal(rows["tau_expert"], rows["tau"]) and bool(rows["expert"].all()) and not rows["intervention"].any()
    assert torch.allclose(rows["subgoal"], rows["tau"][:, -1])


def test_dense_demo_rows_shape_the_success_with_the_recorded_potential():
    """The demo rows' R_env under the dense modes, by hand on one 6-frame episode (success from frame 4 on):
    segments end where the sparse rule ends them; dense_potential telescopes to the successes + gamma^n phi(s_n)
    - phi(s_0), phi(s_t) = frame t-1's next.dense_reward (frame 0: its own); normalized_dense pays
    (1 - gamma) phi(s') per step and 1 for the success, which it holds from then on."""
    n, gamma = 6, 0.5
    tcp = torch.zeros(n, 7)
    tcp[:, 3] = 1.0
    actions = torch.zeros(n, 7)
    actions[:, 3] = torch.pi
    success = torch.tensor([False, False, False, False, True, True])
    dense = torch.tensor([0.1, 0.2, 0.3, 0.4, 1.0, 1.0])
    rows = {mode: frame_transitions({"observation.tcp_pose": tcp}, actions, success, torch.zeros(n, dtype=torch.long),
                                    4, 2, gamma, 0.1, reward_mode=mode, dense_reward=dense)
            for mode in ("sparse", "dense_potential", "normalized_dense")}
    for mode in ("dense_potential", "normalized_dense"):
        assert torch.equal(rows[mode]["num_steps"], rows["sparse"]["num_steps"])
        assert torch.equal(rows[mode]["terminated"], rows["sparse"]["terminated"])
    shaped = rows["dense_potential"]["reward"]
    assert shaped[0] == pytest.approx(gamma**4 * 0.4 - 0.1)  # open: phi(s_4) is frame 3's reward
    assert rows["sparse"]["num_steps"][2] == 3 and rows["sparse"]["terminated"][2]
    assert shaped[2] == pytest.approx(gamma**2 + gamma**3 * 1.0 - 0.2)  # ends on frame 4's success
    absorbing = rows["normalized_dense"]["reward"]
    assert absorbing[0] == pytest.approx((1 - gamma) * (0.1 + 0.5 * 0.2 + 0.25 * 0.3 + 0.125 * 0.4))
    assert absorbing[2] == pytest.approx((1 - gamma) * (0.3 + gamma * 0.4) + gamma**2)
    with pytest.raises(ValueError, match="dense_reward"):
        frame_transitions({"observation.tcp_pose": tcp}, actions, success, torch.zeros(n, dtype=torch.long),
                          4, 2, gamma, 0.1, reward_mode="dense_potential")


def test_dense_rewards_need_the_recorded_column(tmp_path):
    """A dataset recorded without ManiSkill's dense reward (a LeRobot dataset from elsewhere) is refused by name."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    vector = lambda n: {"dtype": "float32", "shape": (n,), "names": None}  # noqa: E731
    features = {"observation.state": vector(3), "observation.tcp_pose": vector(7), "action": vector(7),
                "next.success": {"dtype": "bool", "shape": (1,), "names": None}}
    dataset = LeRobotDataset.create("local/sparse_only", fps=20, features=features, root=tmp_path / "d", use_videos=False)
    for t in range(3):
        dataset.add_frame({"observation.state": np.zeros(3, np.float32), "action": np.zeros(7, np.float32),
                           "observation.tcp_pose": np.array([0, 0, 0, 1, 0, 0, 0], np.float32),
                           "next.success": np.array([t == 2]), "task": "pick"})
    dataset.save_episode()
    dataset.finalize()
    keys = ["observation.state", "observation.tcp_pose"]
    assert len(demo_transitions(tmp_path / "d", "local/sparse_only", 4, 2, 0.99, 0.1, keys)["reward"]) == 3
    with pytest.raises(KeyError, match="next.dense_reward.*magic-collect"):
        demo_transitions(tmp_path / "d", "local/sparse_only", 4, 2, 0.99, 0.1, keys, reward_mode="dense_potential")


def test_discounted_sum_stops_at_the_episode_end():
    rewards = torch.ones(2, 4)
    assert discounted_sum(rewards, torch.tensor([4, 2]), 0.5).tolist() == [1.875, 1.5]


def test_demo_transitions_name_a_missing_key(state_dataset_root):
    with pytest.raises(KeyError, match="observation.images.base_camera"):
        demo_transitions(state_dataset_root, "local/pickcube_state", 16, 8, 0.99, 0.1,
                         OBS_KEYS + ["observation.images.base_camera"])


# ---------------------------------------------------------------------------- expert queries
def test_budget_grants_queries_in_order_then_stops():
    counter = QueryCounter(budget=3)
    gate = QueryGate("random", counter, np.random.default_rng(0), probability=1.0)
    assert gate.takeover(2).tolist() == [True, True]
    assert gate.takeover(2).tolist() == [True, False]
    assert gate.takeover(2).tolist() == [False, False]
    assert counter.used == counter.takeovers == 3


def test_thrifty_takes_over_novel_or_risky_states():
    counter = QueryCounter(budget=-1)
    gate = QueryGate("thrifty", counter, np.random.default_rng(0), novelty_threshold=0.5, risk_threshold=0.5)
    granted = gate.takeover(4, novelty=torch.tensor([0.9, 0.1, 0.1, 0.9]), success=torch.tensor([0.9, 0.2, 0.9, 0.1]))
    assert granted.tolist() == [True, True, False, True]
    assert (counter.novel, counter.risky) == (2, 1)
    assert QueryGate("dagger", QueryCounter(2), np.random.default_rng(0)).label(3).tolist() == [True, True, False]


# ---------------------------------------------------------------------------- the Teacher's side of the game
def test_learner_segments_join_the_negatives():
    from lerobot_magic.teacher.reward_field import Teacher, TeacherWeights

    torch.manual_seed(0)
    teacher = Teacher(8, 4, 32, 16, 0.1, TeacherWeights())
    s, tau = torch.randn(6, 16), torch.randn(6, 4, 10)
    _, info = teacher.loss_from_features(s, tau, tau.roll(1, 1), extra_negatives=torch.randn(6, 1, 4, 10))
    assert "teacher/ebm_margin_learner".split("/")[1] in info
    with pytest.raises(ValueError, match="not both 0"):
        Teacher(8, 4, 32, 16, 0.1, TeacherWeights(lambda_ebm=0.0, lambda_fm=0.0))
    fm_only = Teacher(8, 4, 32, 16, 0.1, TeacherWeights(lambda_ebm=0.0))
    _, info = fm_only.loss_from_features(s, tau, tau.roll(1, 1))
    assert "fm_loss" in info and "infonce_loss" not in info  # an unused head is not trained


def test_oracle_reward_is_best_at_the_expert_segment():
    from lerobot_magic.teacher.oracle import oracle_direction, oracle_reward

    expert = torch.randn(3, 16, 10)
    assert torch.allclose(oracle_reward(expert, expert, 5.0), torch.zeros(3))
    other = expert + 0.3
    assert bool((oracle_reward(other, expert, 5.0) < 0).all())
    assert torch.allclose(other + oracle_direction(other, expert), expert)
    assert float(oracle_reward(expert + 100, expert, 5.0).min()) == -5.0


# ---------------------------------------------------------------------------- config errors
@pytest.mark.parametrize("field, value, message", [
    ("teacher", "human", "--teacher"), ("demo_fraction", 1.5, "--demo_fraction"), ("alpha", 0.0, "--alpha"),
    ("rerun", "web", "--rerun"), ("online_rows", "steps", "--online_rows"), ("grad_clip", "layer", "--grad_clip"),
    ("teacher", "oracle", "--online_rows=frames"), ("explore_noise", -0.01, "--explore_noise"),
])
def test_config_errors_name_the_flag(field, value, message):
    frames = {"online_rows": "frames"} if message == "--online_rows=frames" else {}
    cfg = dataclasses.replace(GameConfig(), **{field: value, **frames})
    with pytest.raises(ValueError, match=message):
        cfg.validate()


@pytest.mark.parametrize("reward, join, message", [
    ("dense", "off", "--env.reward must be one of"), ("dense_potential", "frames", "--successes_join_demos=frames")])
def test_reward_mode_errors_name_the_flag(reward, join, message):
    from lerobot_magic.game.config import GameEnvConfig

    cfg = dataclasses.replace(GameConfig(), env=GameEnvConfig(reward=reward), successes_join_demos=join)
    with pytest.raises(ValueError, match=message):
        cfg.validate()


def test_model_card_states_how_the_policy_was_made(tmp_path, monkeypatch):
    from huggingface_hub import HfApi, RepoCard

    from lerobot_magic.game import hub

    summary = {"preset": "A0", "description": "full MAGIC", "task": "PickCube-v1", "env_steps": 1234,
               "learner_updates": 150, "eval_episodes": 10,
               "success_before": {"success_once": 0.1, "success_at_end": 0.0},
               "success_after": {"success_once": 0.3, "success_at_end": 0.2},
               "beta": {"mean": 0.42, "std": 0.1, "last": 0.5}, "queries": {"used": 0}}
    calls = []
    monkeypatch.setattr(RepoCard, "validate", lambda self, repo_type=None: calls.append("validate"))
    monkeypatch.setattr(HfApi, "create_repo", lambda self, repo_id, **kw: calls.append(("create", repo_id)))
    monkeypatch.setattr(HfApi, "upload_folder", lambda self, repo_id, folder_path, **kw: calls.append(("upload", repo_id, folder_path)) or "url")
    (tmp_path / "model.safetensors").write_bytes(b"")
    hub.push_policy(tmp_path, "me/magic-pickcube", summary)
    card = (tmp_path / "README.md").read_text()
    for text in ("A0", "PickCube-v1", "1234", "30% / 20%", "10% / 0%", "0.420", "library_name: lerobot"):
        assert text in card, text
    assert calls == ["validate", ("create", "me/magic-pickcube"), ("upload", "me/magic-pickcube", str(tmp_path))]


def test_episode_outcomes_follow_rows_in_play_order_and_the_ring_keeps_it():
    from lerobot_magic.game.replay import episode_outcomes

    terminated = torch.tensor([False, False, True, False, False, False, False])
    truncated = torch.tensor([False, False, False, False, True, False, False])
    reward = torch.tensor([0.0, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0])
    succeeded, finished = episode_outcomes(terminated, truncated, reward)
    assert succeeded.tolist() == [True] * 3 + [False] * 4  # a success, then a time-out
    assert finished.tolist() == [True] * 5 + [False] * 2  # the last episode has not ended yet
    ring = SegmentReplay(3)
    ring.add({"i": torch.arange(5)})
    assert ring.ordered()["i"].tolist() == [2, 3, 4]


def test_successful_episodes_join_the_demos_and_failed_ones_do_not():
    from types import SimpleNamespace

    from lerobot_magic.game.loop import Game
    from lerobot_magic.game.segment_env import SegmentResult

    def rows(value):  # two sub-envs' rows of one decision
        return {"reward": torch.tensor([value, value]), "expert": torch.zeros(2, dtype=torch.bool),
                "obs": torch.full((2, 3), value)}

    def result(done, terminated, success):
        n = np.zeros(2)
        return SegmentResult(actions=np.zeros((2, 8, 7)), rewards=np.zeros((2, 8)), success=np.array(success)[:, None].repeat(8, 1),
                             num_steps=n, terminated=np.array(terminated), truncated=np.array(done) & ~np.array(terminated),
                             next_obs={}, took_over=np.zeros(2, dtype=bool))

    game = SimpleNamespace(episode_rows=[], expert_buffer=SegmentReplay(16), state={},
                           cfg=SimpleNamespace(successes_join_demos="decisions", online_rows="decisions"))
    game.expert_buffer.add({k: v[:1] for k, v in rows(-1.0).items()})  # one recorded demo row
    Game._follow_episodes(game, rows(0.0), result([False, False], [False, False], [False, False]))
    Game._follow_episodes(game, rows(1.0), result([True, True], [True, False], [True, False]))  # env 0 succeeds, env 1 times out
    joined = game.expert_buffer.ordered()
    assert joined["obs"][:, 0].tolist() == [-1.0, 0.0, 1.0]  # the demo, then env 0's two decisions in order
    assert joined["expert"][1:].all() and game.state["success_rows_joined"] == 2
    assert game.episode_rows == [[], []]  # both episodes ended: nothing pending
