"""The Learner's objective shared by offline training and the game: hand-built batches, then the two
adapters on the shipped demos, then the same metric names on both sides."""

import copy
import dataclasses
from unittest import mock

import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from conftest import TINY_POLICY
from lerobot_magic.data.in_memory import InMemoryBatches
from lerobot_magic.game.config import GameConfig
from lerobot_magic.game.players import Players, clip_gradients, clip_groups
from lerobot_magic.game.presets import build_configs
from lerobot_magic.scripts.cli import flags_given, parse_config
from lerobot_magic.game.replay import demo_transitions
from lerobot_magic.learner.objective import (LearnerObjective, SegmentBatch, actor_loss, bootstrap_discount,
                                             coupling_beta_at, coupling_weights, critic_loss, learner_loss, segment_outcome,
                                             task_critic_loss)
from lerobot_magic.segments import (canonical_subgoal, subgoal_of, subgoal_with_gradient_in, tangent_covector,
                                    tangent_parts)
from lerobot_magic.teacher.signal import NoTeacher, OracleTeacher, teacher_signal
from lerobot_policy_magic import MagicConfig


@pytest.fixture(scope="module")
def tiny(state_dataset_root):
    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata("local/pickcube_state", root=state_dataset_root)
    cfg = MagicConfig(**TINY_POLICY)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    return policy, pre


def hand_batch(policy, B=4, H=16, **fields):
    """B rows of normalised-looking observations and random segments in the policy's feature layout."""
    obs = {k: torch.randn(B, *policy.config.input_features[k].shape) for k in policy.obs_keys}
    nxt = {k: torch.randn_like(v) for k, v in obs.items()}
    tau = torch.randn(B, H, 10) * 0.1
    values = dict(obs=obs, next_obs=nxt, tau=tau, subgoal=tau[:, -1], reward=torch.zeros(B),
                  num_steps=torch.full((B,), H), terminated=torch.zeros(B, dtype=torch.bool),
                  expert=torch.ones(B, dtype=torch.bool), tau_shifted=tau.roll(1, 1), tau_expert=tau)
    values.update(fields)
    return SegmentBatch(**values)


class Constant(torch.nn.Module):
    """A twin critic whose two heads answer `value` everywhere."""

    def __init__(self, value: float):
        super().__init__()
        self.value = torch.nn.Parameter(torch.tensor(value))

    def forward(self, s, g):
        return self.value.expand(2, s.shape[0])


class AlongX(torch.nn.Module):
    """A twin critic that answers the subgoal's x coordinate: different candidates, different values."""

    def forward(self, s, g):
        return g[:, 0].expand(2, s.shape[0])


# ---------------------------------------------------------------------------- one discount rule
def test_a_reward_ends_the_segment_and_padding_was_never_executed():
    rewards = torch.tensor([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]])
    pad = torch.tensor([[False] * 4, [False] * 4, [False, False, True, True], [False] * 4])
    reward, steps, terminated = segment_outcome(rewards, pad, gamma=0.5)
    assert reward.tolist() == [0.25, 0.0, 0.0, 2.0]  # gamma^k r_k of the first rewarded step only
    assert steps.tolist() == [3, 4, 2, 1] and terminated.tolist() == [True, False, False, True]
    # a reward on a padded step (LeRobot repeats the last frame there) was never collected
    _, steps, terminated = segment_outcome(torch.tensor([[0.0, 0.0, 1.0]]), torch.tensor([[False, False, True]]), 0.5)
    assert steps.tolist() == [2] and not terminated.any()
    discount = bootstrap_discount(torch.tensor([3, 4, 2]), torch.tensor([True, False, False]), gamma=0.5)
    assert discount.tolist() == [0.0, 0.0625, 0.25]  # gamma^(steps executed); a time-out still bootstraps


def test_td_targets_follow_the_rule(tiny):
    policy, _ = tiny
    B = 4
    batch = hand_batch(policy, B, reward=torch.tensor([1.0, 0.0, 0.0, 0.5]), num_steps=torch.tensor([3, 16, 8, 16]),
                       terminated=torch.tensor([True, False, False, False]))
    policy = copy.deepcopy(policy)
    for name, value in (("q_task_target", 2.0), ("q_shaped_target", 2.0), ("q_task", 0.0), ("q_shaped", 0.0)):
        setattr(policy.critic, name, Constant(value))  # constant critics: the targets are r + discount * 2
    s = torch.randn(B, policy.config.feature_dim)
    loss, info = critic_loss(policy, batch, s, s, NoTeacher(), step=0)
    gamma = policy.config.gamma
    expected = torch.tensor([1.0, 2 * gamma**16, 2 * gamma**8, 0.5 + 2 * gamma**16])
    # td_loss sums the twins' mean squared errors; both critics see the same target without a Teacher
    assert info["critic/q_task_loss"] == pytest.approx(2 * expected.pow(2).mean().item(), rel=1e-5)
    assert info["critic/q_shaped_loss"] == pytest.approx(info["critic/q_task_loss"], rel=1e-6)
    assert info["teacher/reward_mean"] == 0.0 and loss.item() == pytest.approx(2 * info["critic/q_task_loss"], rel=1e-5)


def test_extra_task_critic_updates_fit_q_task_alone(tiny, state_dataset_root):
    """`--task_critic_updates`: Q_task's TD loss under the same rule as the joint update's, and a step that
    moves only Q_task (its target following by Polyak), with its own optimiser state."""
    policy, pre = tiny
    B = 4
    batch = hand_batch(policy, B, reward=torch.tensor([1.0, 0.0, 0.0, 0.5]), num_steps=torch.tensor([3, 16, 8, 16]),
                       terminated=torch.tensor([True, False, False, False]))
    constant = copy.deepcopy(policy)
    constant.critic.q_task_target, constant.critic.q_task = Constant(2.0), Constant(0.0)
    loss, info = task_critic_loss(constant, batch)
    gamma = policy.config.gamma
    expected = torch.tensor([1.0, 2 * gamma**16, 2 * gamma**8, 0.5 + 2 * gamma**16])
    assert info["critic/q_task_extra_loss"] == pytest.approx(2 * expected.pow(2).mean().item(), rel=1e-5)
    _, joint = critic_loss(constant, batch, torch.randn(B, policy.config.feature_dim),
                           torch.randn(B, policy.config.feature_dim), NoTeacher(), step=0)
    assert joint["critic/q_task_loss"] == pytest.approx(info["critic/q_task_extra_loss"], rel=1e-6)  # one rule

    game, config, _ = build_configs(GameConfig(preset="A1", dataset_root=state_dataset_root, num_demos=2),
                                    policy.config)
    player_policy = copy.deepcopy(policy)
    player_policy.use_config(config)
    players = Players(player_policy, pre, game)
    rows = demo_transitions(state_dataset_root, "local/pickcube_state", config.horizon, config.time_shift,
                            config.gamma, config.position_scale, player_policy.obs_keys, num_demos=2,
                            decision_steps=config.n_action_steps)
    before = {k: v.clone() for k, v in player_policy.state_dict().items()}
    batch_rows = {k: v[:16] for k, v in rows.items()}
    first = players.task_critic_update(batch_rows)["critic/q_task_extra_loss"]
    for _ in range(30):
        last = players.task_critic_update(batch_rows)["critic/q_task_extra_loss"]
    after = player_policy.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved and all(k.startswith(("critic.q_task.", "critic.q_task_target.")) for k in moved), sorted(moved)
    assert any(k.startswith("critic.q_task_target.") for k in moved) and last < first
    assert players.task_critic_updates == 31 and players.updates == 0  # the joint clock did not move
    state = players.state_dict()
    fresh = Players(copy.deepcopy(player_policy), pre, game)
    fresh.load_state_dict(state)  # resume restores the extra optimiser and its counter
    assert fresh.task_critic_updates == 31 and fresh.task_critic_opt.state_dict()["state"]


def test_exploration_noise_moves_only_the_acting_subgoals_translation(tiny, state_dataset_root):
    """`--explore_noise=sigma`: at one state, the acting subgoal's translation spreads by sigma metres around the
    noiseless decision's (the same Brain draw), its rotation and gripper stay; the executed segment follows it."""
    policy, pre = tiny
    rows = demo_transitions(state_dataset_root, "local/pickcube_state", policy.config.horizon, policy.config.time_shift,
                            policy.config.gamma, policy.config.position_scale, policy.obs_keys, num_demos=1,
                            decision_steps=policy.config.n_action_steps)
    n = 2000
    obs = {k[len("obs/"):]: v[:1].repeat_interleave(n, 0) for k, v in rows.items() if k.startswith("obs/")}
    decisions = {}
    for sigma in (0.0, 0.02):
        torch.manual_seed(0)
        decisions[sigma] = Players(policy, pre, GameConfig(explore_noise=sigma)).decide(obs)
    quiet, noisy = decisions[0.0].subgoal, decisions[0.02].subgoal
    assert torch.equal(quiet[:, 3:], noisy[:, 3:])
    offset_m = (noisy[:, :3] - quiet[:, :3]) * policy.config.position_scale
    assert offset_m.std(0).numpy() == pytest.approx([0.02] * 3, rel=0.08)
    assert offset_m.mean(0).abs().max() < 0.002
    # The Muscle plans to the noisy subgoal: its segments' end points move with it.
    moved = (subgoal_of(decisions[0.02].tau)[:, :3] - subgoal_of(decisions[0.0].tau)[:, :3]) * policy.config.position_scale
    assert torch.corrcoef(torch.stack([moved[:, 0], offset_m[:, 0]]))[0, 1] > 0.5


def test_only_expert_rows_teach_the_flow_brain_and_the_muscle(tiny):
    policy, _ = tiny
    batch = hand_batch(policy, expert=torch.zeros(4, dtype=torch.bool))
    policy.zero_grad(set_to_none=True)
    loss, info = learner_loss(policy, batch, LearnerObjective(actor="bc"), NoTeacher(), step=0)
    assert info["brain/loss"] == 0.0 and info["muscle/loss"] == 0.0 and info["brain/distill_loss"] > 0
    loss.backward()
    cloned = [*policy.brain.velocity.parameters(), *policy.muscle.parameters()]
    assert all(p.grad is None or not p.grad.any() for p in cloned)
    # the one-step policy is distilled from the flow at every state, expert or not (FQL)
    assert all(p.grad is not None and p.grad.any() for p in policy.brain.one_step.parameters())
    assert any(p.grad is not None and p.grad.any() for p in policy.critic.q_task.parameters())
    policy.zero_grad(set_to_none=True)
    _, info = learner_loss(policy, hand_batch(policy), LearnerObjective(actor="isfm"), NoTeacher(), step=0)
    assert info["brain/isfm_loss"] > 0 and 0.0 < info["brain/weights_ess"] <= 1.0 and info["brain/q_spread"] >= 0.0
    with pytest.raises(ValueError, match="actor must be one of"):
        LearnerObjective(actor="greedy")


def test_fql_actor_climbs_q_shaped_without_raising_the_critic(tiny):
    """The -Q term moves the one-step policy along grad_g Q_shaped, never the critic's weights; with the
    distillation off, a few steps raise Q_shaped(s, mu(s, z)) for fixed z."""
    policy, _ = tiny
    policy = copy.deepcopy(policy)
    batch = hand_batch(policy, B=32)
    s = policy.encode(batch.obs).detach()
    critic_before = {k: v.clone() for k, v in policy.critic.state_dict().items()}
    objective = LearnerObjective(actor="fql", distill_weight=0.0)
    z = torch.randn(32, 10)
    q_of = lambda: policy.critic.q_shaped(s, policy.brain.act(s, z)).mean().item()  # noqa: E731
    q_start = q_of()
    opt = torch.optim.Adam(policy.brain.one_step.parameters(), lr=1e-3)
    for _ in range(20):
        opt.zero_grad()
        loss, info = actor_loss(policy, batch, s, objective)
        loss.backward()
        assert all(p.grad is None or not p.grad.any() for p in policy.critic.parameters())
        assert all(p.requires_grad for p in policy.critic.q_shaped.parameters())  # unfrozen afterwards
        opt.step()
    assert q_of() > q_start and "brain/q_loss" in info
    _, info = actor_loss(policy, batch, s, dataclasses.replace(objective, q_warmup=5), step=4)
    assert "brain/q_loss" not in info  # during the warm-up the critic is not used yet
    for k, v in policy.critic.state_dict().items():
        assert torch.equal(v, critic_before[k]), k
    # The pessimistic reading climbs the lower of the twin heads: never above their mean.
    torch.manual_seed(0)
    _, mean_info = actor_loss(policy, batch, s, objective)
    torch.manual_seed(0)
    _, min_info = actor_loss(policy, batch, s, dataclasses.replace(objective, actor_q="min"))
    assert min_info["brain/q_mean"] < mean_info["brain/q_mean"]
    with pytest.raises(ValueError, match="actor_q"):
        LearnerObjective(actor="fql", actor_q="max")


def test_without_a_teacher_the_actor_climbs_q_task_not_an_inherited_q_shaped(tiny, state_dataset_root):
    """A game without shaping (A1) starts from an offline Q_shaped that learned beta_0 R_T; its actor must climb
    Q_task, which equals Q_shaped by definition there, while Teacher-guided presets climb Q_shaped; the isfm
    actor weighs its candidates by the same choice."""
    policy, pre = tiny
    policy = copy.deepcopy(policy)
    policy.critic.q_task, policy.critic.q_shaped = Constant(0.3), Constant(2.0)  # an inflated shaped critic
    batch = hand_batch(policy, B=8)
    s = policy.encode(batch.obs).detach()
    shaped = LearnerObjective(actor="fql")
    _, info = actor_loss(policy, batch, s, shaped)
    assert info["brain/q_mean"] == pytest.approx(2.0)
    _, info = actor_loss(policy, batch, s, dataclasses.replace(shaped, actor_critic="task"))
    assert info["brain/q_mean"] == pytest.approx(0.3)
    # isfm weighs its candidates by the same critic: a flat Q_task spreads nothing, Q_shaped (along x) does
    policy.critic.q_shaped = AlongX()
    isfm = LearnerObjective(actor="isfm")
    _, info = actor_loss(policy, batch, s, isfm)
    assert info["brain/q_spread"] > 0.01
    _, info = actor_loss(policy, batch, s, dataclasses.replace(isfm, actor_critic="task"))
    assert info["brain/q_spread"] == 0.0 and info["brain/weights_ess"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="actor_critic"):
        LearnerObjective(actor="fql", actor_critic="target")
    base = dict(dataset_root=state_dataset_root, num_demos=2)
    for preset, expected in (("A1", "task"), ("A0", "shaped"), ("A0_dir_beta1", "shaped")):
        game, config, _ = build_configs(GameConfig(preset=preset, **base), policy.config)
        player_policy = copy.deepcopy(policy)
        player_policy.use_config(config)
        assert Players(player_policy, pre, game).objective.actor_critic == expected, preset
    game, config, _ = build_configs(GameConfig(preset="A0", actor_critic="task", **base), policy.config)
    player_policy = copy.deepcopy(policy)
    player_policy.use_config(config)
    assert Players(player_policy, pre, game).objective.actor_critic == "task"  # chosen: a Teacher-guided game on Q_task
    with pytest.raises(ValueError, match="actor_critic"):
        GameConfig(preset="A0", actor_critic="teacher", **base).validate()


def test_the_teachers_direction_moves_the_one_step_policy_towards_the_expert_as_far_as_beta_trusts_it(tiny):
    """With teacher_direction_weight > 0 the one-step policy's subgoal moves along the Teacher's direction
    pulled back through the Muscle (here the oracle's: towards the expert's segment), scaled by beta_t at
    (s, mu): with beta = 1 it comes closer to the expert's subgoal; with beta = 0 the term is zero, and
    without a Teacher signal it is not computed. A flat critic leaves only this term to move mu."""
    policy, _ = tiny
    policy = copy.deepcopy(policy)
    for name in ("q_task", "q_shaped"):
        setattr(policy.critic, name, Constant(1.0))
    B = 32
    target = torch.zeros(B, 16, 10)
    target[..., 0] = torch.linspace(0.0, 1.0, 16)  # the expert moves +1 unit along x, holding the identity rotation
    target[..., 3], target[..., 7], target[..., 9] = 1.0, 1.0, 1.0
    batch = hand_batch(policy, B=B, tau_expert=target)
    s = policy.encode(batch.obs).detach()
    objective = LearnerObjective(actor="fql", distill_weight=0.0, teacher_direction_weight=1.0)
    signal = OracleTeacher(reward_clip=5.0)
    z = torch.randn(B, 10)
    gap = lambda: (policy.brain.act(s, z)[:, :3] - target[:, -1, :3]).norm(dim=-1).mean().item()  # noqa: E731

    def train(coupling: str, steps: int = 30) -> float:
        policy.use_config(dataclasses.replace(policy.config, coupling=coupling, beta_fixed=1.0, warmup_steps=0))
        opt = torch.optim.Adam(policy.brain.one_step.parameters(), lr=1e-3)
        for _ in range(steps):
            opt.zero_grad()
            loss, info = actor_loss(policy, batch, s, objective, step=10, signal=signal)
            loss.backward()
            opt.step()
        return info

    start = gap()
    info = train("none")
    assert info["brain/direction_beta_mean"] == 0.0 and gap() == pytest.approx(start, abs=1e-6)
    info = train("fixed")
    assert info["brain/direction_beta_mean"] == 1.0 and gap() < start - 0.05
    _, info = actor_loss(policy, batch, s, objective, step=10)  # no signal: no Teacher term
    assert "brain/direction_beta_mean" not in info
    with pytest.raises(ValueError, match="teacher_direction_weight"):
        LearnerObjective(actor="fql", teacher_direction_weight=-1.0)


def test_subgoals_are_scored_as_executed_and_compared_in_the_tangent_chart():
    g = torch.tensor([[0.1, -0.2, 0.3, 2.0, 0.1, 0.0, 0.3, 0.5, 0.1, 0.7]], requires_grad=True)
    c = canonical_subgoal(g)
    assert c[0, 9] == 1.0 and torch.allclose(c[0, 3:6].norm(), torch.tensor(1.0))
    assert torch.allclose(canonical_subgoal(c), c)  # idempotent: demo subgoals are already canonical
    (c[0, 9] * 3).backward()
    assert g.grad[0, 9] == 3.0  # the gripper's sign passes the gradient straight through
    # a covector along the directions Gram-Schmidt ignores (scaling the first column) is zero in the chart
    g0 = canonical_subgoal(g.detach())
    null = torch.zeros(1, 10)
    null[0, 3:6] = g0[0, 3:6]
    assert tangent_covector(g0, null).abs().max() < 1e-5
    # translation and gripper covectors pass unchanged
    move = torch.zeros(1, 10)
    move[0, [0, 9]] = torch.tensor([2.0, -1.0])
    assert torch.allclose(tangent_covector(g0, move), torch.tensor([[2.0, 0, 0, 0, 0, 0, -1.0]]), atol=1e-6)


class Linear(torch.nn.Module):
    """A twin critic linear in the subgoal: Q = <w, g>, so grad_g Q = w everywhere."""

    def __init__(self, w):
        super().__init__()
        self.w = w

    def forward(self, s, g):
        return (g @ self.w).expand(2, s.shape[0])


def test_the_critics_gradient_is_read_only_in_the_chosen_parts(tiny, state_dataset_root):
    """critic_gradient_parts="translation_gripper": the agreement coupling's cosine and the fql actor's -Q step
    read grad_g Q_task in translation and gripper only; rotation follows the flow. A Teacher that agrees with the
    critic in translation and opposes it in rotation is then trusted (beta 1) where the whole chart rejects it."""
    policy, pre = tiny
    policy = copy.deepcopy(policy)
    g = torch.tensor([[0.1, 0.2, -0.1, 1.0, 0, 0, 0, 1.0, 0, 1.0]], requires_grad=True)
    kept = subgoal_with_gradient_in(g, "translation_gripper")
    assert torch.equal(kept, g)
    kept.sum().backward()
    assert g.grad[0, 3:9].abs().max() == 0 and (g.grad[0, [0, 1, 2, 9]] == 1).all()
    assert tangent_parts(torch.arange(1.0, 8.0), "translation_gripper").tolist() == [1, 2, 3, 0, 0, 0, 7]
    # the coupling: translation agrees (+x), rotation (the second column's z, a turn about x) opposes, 3x stronger
    w_critic = torch.tensor([1.0, 0, 0, 0, 0, 0, 0, 0, 3.0, 0])
    v_teacher = torch.tensor([[1.0, 0, 0, 0, 0, 0, 0, 0, -3.0, 0]])
    policy.critic.q_task = Linear(w_critic)
    s = torch.zeros(1, policy.config.feature_dim)
    betas = {}
    for parts in ("all", "translation_gripper"):
        policy.use_config(dataclasses.replace(policy.config, critic_gradient_parts=parts, warmup_steps=0))
        betas[parts] = coupling_beta_at(policy, s, g.detach(), v_teacher, torch.zeros(1), step=10).item()
    assert betas == {"all": 0.0, "translation_gripper": pytest.approx(1.0)}
    # the actor: a critic that reads only the rotation moves the one-step policy in "all", not otherwise
    policy.critic.q_task = policy.critic.q_shaped = Linear(torch.tensor([0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0]))
    batch = hand_batch(policy, B=8)
    s = policy.encode(batch.obs).detach()
    objective = LearnerObjective(actor="fql", distill_weight=0.0)
    grads = {}
    for parts in ("all", "translation_gripper"):
        policy.use_config(dataclasses.replace(policy.config, critic_gradient_parts=parts))
        policy.brain.one_step.zero_grad()
        actor_loss(policy, batch, s, objective)[0].backward()
        grads[parts] = sum(p.grad.abs().sum().item() for p in policy.brain.one_step.parameters() if p.grad is not None)
    assert grads["all"] > 1e-3 and grads["translation_gripper"] == 0.0
    # the game sets it, and the margin becomes the new part's own random-cosine spread 1/sqrt(4)
    base = dict(dataset_root=state_dataset_root, num_demos=2)
    default = MagicConfig(**TINY_POLICY)
    assert default.agreement_margin == pytest.approx(7 ** -0.5)
    _, built, _ = build_configs(GameConfig(preset="A0", critic_gradient_parts="translation_gripper", **base), default)
    assert built.critic_gradient_parts == "translation_gripper" and built.agreement_margin == pytest.approx(0.5)
    assert build_configs(GameConfig(preset="A0", **base), default)[1].critic_gradient_parts == "all"
    with pytest.raises(ValueError, match="critic_gradient_parts"):
        GameConfig(preset="A0", critic_gradient_parts="rotation", **base).validate()
    with pytest.raises(ValueError, match="critic_gradient_parts"):
        MagicConfig(**TINY_POLICY, critic_gradient_parts="gripper")


def test_the_td_forward_of_q_task_gives_the_coupling_its_gradient(tiny):
    """critic_loss differentiates its own Q_task(s, g) forward for the coupling's grad_g Q_task: the same
    beta_t per row as a separate gradient pass, and no separate pass."""
    policy, _ = tiny
    batch = hand_batch(policy, B=32)
    step = policy.config.warmup_steps  # past the warm-up: the coupling reads both directions
    signal = teacher_signal("learned", policy)
    with torch.no_grad():
        s, s_next = policy.encode(batch.obs), policy.encode(batch.next_obs)
        teacher_obs = policy.teacher_obs_of(batch.obs)
        r_teacher = signal.reward(teacher_obs, batch.tau, batch.tau_expert)
    g = batch.subgoal.clone().requires_grad_(True)
    torch.manual_seed(1)  # the pullback's Muscle noise, the same for both
    shared, _ = coupling_weights(policy, s, batch, teacher_obs, r_teacher, signal, step,
                                 task_value=(policy.critic.q_task(s, g), g))
    torch.manual_seed(1)
    alone, _ = coupling_weights(policy, s, batch, teacher_obs, r_teacher, signal, step)
    assert 0 < (alone > 0).sum() < len(batch)  # rows the coupling trusts and rows it does not: a real comparison
    assert torch.allclose(shared, alone, atol=1e-6)
    with mock.patch.object(policy.critic, "task_value_gradient", side_effect=AssertionError("a second Q_task pass")):
        loss, info = critic_loss(policy, batch, s, s_next, signal, step)
    assert torch.isfinite(loss) and 0 <= info["coupling/beta_mean"] <= 1


def test_teacher_signals():
    tau, other = torch.randn(3, 16, 10), torch.randn(3, 16, 10)
    oracle = OracleTeacher(reward_clip=5.0)
    assert oracle.reward(None, tau, tau).abs().max() == 0 and oracle.reward(None, other, tau).lt(0).all()
    assert torch.equal(oracle.direction(None, other, tau), tau - other)
    with pytest.raises(ValueError, match="tau_expert"):
        oracle.reward(None, tau, None)
    assert NoTeacher().reward(None, tau).abs().sum() == 0 and NoTeacher().direction(None, tau).abs().sum() == 0
    with pytest.raises(ValueError, match="unknown Teacher signal 'scripted'"):
        teacher_signal("scripted", None)


# ---------------------------------------------------------------------------- offline and online agree
def lerobot_delta_indices(policy) -> dict[str, list[int]]:
    """What lerobot-train loads per sample for this policy (resolve_delta_timestamps, in frames)."""
    c = policy.config
    return {**{k: c.observation_delta_indices for k in policy.obs_keys}, "action": c.action_delta_indices,
            "next.reward": c.reward_delta_indices}


def test_lerobot_batches_and_replay_rows_are_the_same_transitions(tiny, state_dataset_root):
    policy, _ = tiny
    c = policy.config
    dataset = LeRobotDataset("local/pickcube_state", root=state_dataset_root)
    delta = lerobot_delta_indices(policy)
    frames = torch.arange(len(dataset))
    offline = SegmentBatch.from_lerobot(InMemoryBatches(dataset, delta).batch(frames), policy.obs_keys, c.horizon,
                                        c.time_shift, c.gamma, c.position_scale, c.n_action_steps)
    rows = demo_transitions(state_dataset_root, "local/pickcube_state", c.horizon, c.time_shift, c.gamma,
                            c.position_scale, policy.obs_keys, decision_steps=c.n_action_steps)
    online = SegmentBatch.from_replay(rows, lambda r, prefix: {k[len(prefix):]: v for k, v in r.items()
                                                               if k.startswith(prefix)})
    assert offline.terminated.any() and (~offline.terminated).any()
    assert offline.num_steps.max() == c.n_action_steps < c.horizon == offline.tau.shape[1]  # plan H, run n
    for name in ("reward", "num_steps", "terminated", "expert"):
        assert torch.equal(getattr(offline, name), getattr(online, name)), name
    for name in ("tau", "tau_shifted", "subgoal"):
        torch.testing.assert_close(getattr(offline, name), getattr(online, name), msg=name)
    open_rows = ~offline.terminated  # a terminated row never bootstraps, so its next state is not read
    for key in policy.obs_keys:
        assert torch.equal(offline.next_obs[key][open_rows], online.next_obs[key][open_rows]), key


def test_offline_and_online_log_the_same_names(tiny, state_dataset_root):
    policy, pre = tiny
    c = policy.config
    dataset = LeRobotDataset("local/pickcube_state", root=state_dataset_root)
    delta = lerobot_delta_indices(policy)
    batches = InMemoryBatches(dataset, delta, preprocessor=pre)
    _, offline = policy.forward(batches.sample(8, torch.Generator().manual_seed(0)))
    rows = demo_transitions(state_dataset_root, "local/pickcube_state", c.horizon, c.time_shift, c.gamma,
                            c.position_scale, policy.obs_keys)
    players = Players(policy, pre, GameConfig(actor="bc", learner_negatives=False))
    sample = {k: v[:8] for k, v in rows.items()}
    online = players.learner_update(sample) | players.teacher_update(sample)
    assert set(offline) == set(online) - {"learner/grad_norm", "learner/lr", "teacher/lr"}


def test_per_module_clip_keeps_a_critics_large_gradient_off_the_acting_modules(tiny):
    policy, _ = tiny
    groups = clip_groups(policy, "per_module")
    assert set(groups) == {"eye", "brain", "muscle", "q_task", "q_shaped"}
    ids = [id(p) for params in groups.values() for p in params]
    assert len(set(ids)) == len(ids) and set(ids) == {id(p) for p in policy.learner_parameters()}

    def brain_norm_after_clip(grad_clip: str) -> tuple[float, dict]:
        for p in policy.learner_parameters():
            p.grad = torch.zeros_like(p)
        for module, norm in ((policy.brain, 0.5), (policy.critic.q_shaped, 100.0)):  # a TD error on R_T dominates
            params = list(module.parameters())
            for p in params:
                p.grad = torch.full_like(p, norm / sum(q.numel() for q in params) ** 0.5)
        norms = clip_gradients(clip_groups(policy, grad_clip), max_norm=10.0)
        after = float(torch.stack([p.grad.norm() for p in policy.brain.parameters()]).norm())
        for p in policy.parameters():
            p.grad = None
        return after, norms

    joint, joint_norms = brain_norm_after_clip("joint")
    per_module, per_module_norms = brain_norm_after_clip("per_module")
    assert joint == pytest.approx(0.5 * 10.0 / (0.5**2 + 100.0**2) ** 0.5, rel=1e-4)  # scaled 20x down by Q_shaped
    assert per_module == pytest.approx(0.5, rel=1e-4)  # its own norm is under the bound: untouched
    assert joint_norms["learner/grad_norm"] == pytest.approx(per_module_norms["learner/grad_norm"], rel=1e-5)
    assert "learner/grad_norm/brain" not in joint_norms
    assert per_module_norms["learner/grad_norm/q_shaped"] == pytest.approx(100.0, rel=1e-4)


# ---------------------------------------------------------------------------- presets build configs
def test_presets_build_new_configs_and_keep_the_architecture(tiny):
    policy, _ = tiny
    game, config = GameConfig(preset="A1", warmup_steps=7), policy.config
    built_game, built, description = build_configs(game, config)
    assert (built.coupling, built_game.teacher, built.warmup_steps) == ("none", "none", 7) and "no Teacher" in description
    assert (config.coupling, game.teacher) == ("agreement", "learned")  # the inputs are left as they were
    assert built.brain_actor == "one_step" and config.brain_actor == "flow"  # fql improves (so acts with) mu
    assert build_configs(GameConfig(preset="A9"), config)[1].brain_actor == "flow"
    _, a3, _ = build_configs(GameConfig(preset="A3"), config)
    policy.use_config(a3)
    assert policy.teacher.weights.lambda_ebm == 0.0 and policy.config is a3
    policy.use_config(config)
    with pytest.raises(ValueError, match="architecture.*hidden_dim"):
        policy.use_config(dataclasses.replace(config, hidden_dim=64))
    with pytest.raises(ValueError, match="unknown preset"):
        build_configs(GameConfig(preset="A8"), config)


def test_the_games_coupling_differentiates_one_muscle_pass_unless_told(tiny):
    """The game's coupling VJP runs through one Muscle pass by default, whatever the checkpoint used offline;
    --coupling_flow_steps=null differentiates the Muscle's whole unroll (the game's default before), n: n steps."""
    policy, _ = tiny
    unrolled = dataclasses.replace(policy.config, coupling_flow_steps=None)
    assert build_configs(GameConfig(preset="A0"), unrolled)[1].coupling_flow_steps == 1
    assert build_configs(GameConfig(preset="A0", coupling_flow_steps=None), policy.config)[1].coupling_flow_steps is None
    assert build_configs(GameConfig(preset="A0", coupling_flow_steps=2), unrolled)[1].coupling_flow_steps == 2
    with pytest.raises(ValueError, match="coupling_flow_steps must be >= 1"):
        build_configs(GameConfig(preset="A0", coupling_flow_steps=0), unrolled)


def test_a_flag_the_user_gives_wins_over_the_presets_value(tiny):
    policy, _ = tiny
    game, _, description = build_configs(GameConfig(preset="A0_dir", teacher_direction_weight=4.0), policy.config)
    assert game.teacher_direction_weight == 4.0 and "given: teacher_direction_weight=4.0" in description
    assert build_configs(GameConfig(preset="A0_dir"), policy.config)[0].teacher_direction_weight == 1.0
    resumed = build_configs(GameConfig(preset="A1", teacher="none"), policy.config)[2]  # a saved config: the preset's own
    assert "given" not in resumed
    game, _, _ = build_configs(GameConfig(preset="A0", actor="bc"), policy.config)  # the preset's other values stay
    assert (game.actor, game.teacher, game.queries) == ("bc", "learned", "none")


def test_a_flag_typed_equal_to_its_default_still_wins_over_the_preset(tiny):
    """The direction presets pull at 10; `--distill_weight=300` (the game's default) typed beside one wins, which
    only the command line can tell (cli.flags_given); a config built in code falls back to "differs from the default"."""
    policy, _ = tiny
    argv = ["--preset=A0_dir", "--distill_weight=300", "--policy.path=ck", "--env.task", "PickCube-v1"]
    assert flags_given(argv) == {"preset", "distill_weight", "policy.path", "env.task"}
    assert flags_given(["--config_path=run.json", "--seed=1"]) is None  # the file's fields: chosen or not, unknown
    cfg = parse_config(GameConfig, "magic-finetune", argv)
    game, _, description = build_configs(cfg, policy.config, flags_given(argv))
    assert game.distill_weight == 300 and game.teacher_direction_weight == 1.0 and "given: distill_weight=300" in description
    assert build_configs(cfg, policy.config)[0].distill_weight == 10  # no flags known: 300 is the default, so absent
    assert build_configs(GameConfig(preset="A0_dir"), policy.config, frozenset())[0].distill_weight == 10
    assert build_configs(GameConfig(preset="A0"), policy.config, frozenset())[0].distill_weight == 300


def test_best_of_n_acting_picks_the_highest_q_shaped(tiny):
    policy, _ = tiny
    policy = copy.deepcopy(policy)
    torch.manual_seed(1)  # the states and target do not depend on which tests ran before
    target = canonical_subgoal(torch.randn(1, 10))

    class Closeness(torch.nn.Module):  # Q_shaped = -|g - target|^2 on both heads
        def forward(self, s, g):
            return -(canonical_subgoal(g) - target).pow(2).sum(-1).expand(2, -1)

    policy.critic.q_shaped = Closeness()
    s = torch.randn(64, policy.config.feature_dim)
    torch.manual_seed(0)
    one = policy.choose_subgoal(s)
    policy.use_config(dataclasses.replace(policy.config, subgoal_candidates=16))
    torch.manual_seed(0)
    best = policy.choose_subgoal(s)
    assert best.shape == one.shape == (64, 10)
    assert torch.allclose(best, canonical_subgoal(best), atol=1e-6)  # candidates are canonical too (to round-off)
    distance = lambda g: (g - target).pow(2).sum(-1)  # noqa: E731
    assert distance(best).mean() < distance(one).mean()


def test_a_time_out_ends_the_value_unless_told_to_bootstrap():
    rows = {"obs/x": torch.zeros(3, 1), "next_obs/x": torch.zeros(3, 1), "tau": torch.zeros(3, 16, 10),
            "subgoal": torch.zeros(3, 10), "reward": torch.tensor([1.0, 0.0, 0.0]), "num_steps": torch.tensor([3, 8, 5]),
            "terminated": torch.tensor([True, False, False]), "truncated": torch.tensor([False, False, True]),
            "expert": torch.zeros(3, dtype=torch.bool)}
    identity = lambda r, prefix: {k[len(prefix):]: v for k, v in r.items() if k.startswith(prefix)}  # noqa: E731
    finite = SegmentBatch.from_replay(rows, identity, timeout_bootstraps=False)
    assert finite.terminated.tolist() == [True, False, True]  # success within the step budget
    assert SegmentBatch.from_replay(rows, identity).terminated.tolist() == [True, False, False]
    assert bootstrap_discount(finite.num_steps, finite.terminated, 0.5).tolist() == [0.0, 0.5**8, 0.0]
