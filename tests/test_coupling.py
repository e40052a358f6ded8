import pytest
import torch

from lerobot_magic.coupling import CouplingInputs, coupling_beta


def _beta(kind, step=10, **fields):
    return coupling_beta(kind, CouplingInputs(**fields), step=step, warmup_steps=5, beta_0=0.3,
                         threshold=0.5, step_size=0.1, temperature=0.1, beta_fixed=0.7)


def test_agreement_is_clipped_cosine_of_critic_gradient_and_teacher_direction():
    grad_q = torch.tensor([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 2.0]])
    v_t = torch.tensor([[3.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]])
    beta = _beta("agreement", grad_q_task=grad_q, teacher_direction=v_t)
    torch.testing.assert_close(beta, torch.tensor([1.0, 0.0, 0.0, 2 ** -0.5]))


def test_agreement_margin_removes_the_noise_floor_of_unrelated_directions():
    """Eq. 2 gives directions with no relation beta = E[max(0, cos)] = 0.156 in the 7-D tangent; with
    the margin of one random cosine's spread (1/sqrt(7)) it is 0.052, while full agreement stays 1."""
    torch.manual_seed(0)
    a, b = torch.randn(20000, 7), torch.randn(20000, 7)
    assert _beta("agreement", grad_q_task=a, teacher_direction=b).mean().item() == pytest.approx(0.156, abs=0.005)
    margin = 7 ** -0.5
    floor = coupling_beta("agreement", CouplingInputs(grad_q_task=a, teacher_direction=b), step=10, warmup_steps=0,
                          beta_0=0.5, margin=margin)
    assert floor.mean().item() == pytest.approx(0.052, abs=0.005)  # a third of the floor
    same = coupling_beta("agreement", CouplingInputs(grad_q_task=a[:3], teacher_direction=2 * a[:3]), step=10,
                         warmup_steps=0, beta_0=0.5, margin=margin)
    torch.testing.assert_close(same, torch.ones(3))


def test_warmup_returns_beta_0_and_none_is_zero():
    grad_q = torch.tensor([[1.0, 0.0]])
    assert _beta("agreement", step=0, grad_q_task=grad_q, teacher_direction=-grad_q).item() == pytest.approx(0.3)
    assert _beta("none", step=0, grad_q_task=grad_q).item() == 0.0


def test_threshold_fixed_and_advantage():
    r = torch.tensor([0.2, 0.6])
    torch.testing.assert_close(_beta("threshold", teacher_reward=r), torch.tensor([0.0, 1.0]))
    torch.testing.assert_close(_beta("fixed", teacher_reward=r), torch.tensor([0.7, 0.7]))
    # Q(s, g) = g_0: a direction along +g_0 is advantageous, along -g_0 is not
    q = lambda g: g[:, 0]
    g = torch.zeros(2, 2)
    v = torch.tensor([[1.0, 0.0], [-1.0, 0.0]])
    beta = _beta("advantage", q_task=q, subgoal=g, teacher_direction=v)
    torch.testing.assert_close(beta, torch.sigmoid(torch.tensor([1.0, -1.0])))


def test_missing_inputs_and_unknown_coupling_are_named():
    with pytest.raises(ValueError, match="needs grad_q_task"):
        _beta("agreement", teacher_reward=torch.zeros(2))
    with pytest.raises(ValueError, match="unknown coupling 'magic'"):
        _beta("magic", teacher_reward=torch.zeros(2))


def test_probability_greater_is_the_beta_posteriors_comparison():
    from lerobot_magic.coupling import probability_greater

    assert probability_greater(5, 10, 5, 10) == pytest.approx(0.5, abs=1e-4)  # equal evidence
    assert probability_greater(0, 0, 0, 0) == pytest.approx(0.5, abs=1e-4)  # two uniform priors
    # P(a > b) + P(b > a) = 1, and more successes on a side make it likelier
    assert probability_greater(9, 12, 4, 12) + probability_greater(4, 12, 9, 12) == pytest.approx(1.0, abs=1e-4)
    assert probability_greater(9, 12, 4, 12) > 0.95 > 0.05 > probability_greater(2, 12, 8, 12)
    # against sampling the two posteriors
    torch.manual_seed(0)
    a = torch.distributions.Beta(torch.tensor(1.0 + 7), torch.tensor(1.0 + 13)).sample((200_000,))
    b = torch.distributions.Beta(torch.tensor(1.0 + 4), torch.tensor(1.0 + 16)).sample((200_000,))
    assert probability_greater(7, 20, 4, 20) == pytest.approx((a > b).double().mean().item(), abs=0.005)
    with pytest.raises(ValueError, match="arm b: successes must lie in"):
        probability_greater(1, 2, 3, 2)


def test_outcome_coupling_reads_the_trial_and_falls_back_to_beta_0():
    from lerobot_magic.coupling import OutcomeTrial

    trial = OutcomeTrial()
    assert trial.beta() is None  # no episode in either arm yet
    r = torch.zeros(3)
    torch.testing.assert_close(_beta("outcome", teacher_reward=r, outcome_beta=trial.beta()), torch.full((3,), 0.3))
    for steered, success in [(False, False), (True, True), (False, False), (True, True), (False, True), (True, True)]:
        trial.record(steered, success)
    assert trial.episodes == [3, 3] and trial.successes == [1, 3]
    beta = trial.beta()
    assert 0.85 < beta < 1.0
    torch.testing.assert_close(_beta("outcome", teacher_reward=r, outcome_beta=beta), torch.full((3,), beta))
    assert _beta("outcome", step=0, teacher_reward=r, outcome_beta=beta)[0].item() == pytest.approx(0.3)  # warm-up
    copy = OutcomeTrial()
    copy.load_state_dict(trial.state_dict())
    assert copy.beta() == beta


def test_thompson_allocation_steers_with_the_posterior_probability():
    import numpy as np

    from lerobot_magic.coupling import OutcomeTrial, probability_greater

    trial = OutcomeTrial(successes=[9, 3], episodes=[20, 18])  # [plain, steered]: the Teacher's arm behind
    rng = np.random.default_rng(0)
    steered = np.mean([trial.draw_steered(rng) for _ in range(20_000)])
    assert steered == pytest.approx(probability_greater(3, 18, 9, 20), abs=0.01) and steered < 0.1
    fresh = OutcomeTrial()  # no evidence: a fair coin
    assert np.mean([fresh.draw_steered(rng) for _ in range(20_000)]) == pytest.approx(0.5, abs=0.01)


def test_sceptical_outcome_coupling_is_zero_until_the_steered_arm_leads():
    from lerobot_magic.coupling import outcome

    r = torch.zeros(2)
    sceptical = lambda p: outcome(CouplingInputs(teacher_reward=r, outcome_beta=p), beta_0=0.0, sceptical=True)[0].item()
    assert sceptical(None) == 0.0  # no episode measured: beta_0
    assert sceptical(0.5) == 0.0 and sceptical(0.2) == 0.0  # arms even, or the Teacher's arm behind
    assert sceptical(0.75) == pytest.approx(0.5) and sceptical(1.0) == 1.0  # 2 P - 1 once it leads
    plain = outcome(CouplingInputs(teacher_reward=r, outcome_beta=0.75), beta_0=0.0)[0].item()
    assert plain == pytest.approx(0.75)  # the default reads P itself
