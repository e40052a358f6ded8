import pytest
import torch

from lerobot_magic.teacher.ebm import EnergyHead, infonce_loss
from lerobot_magic.teacher.negatives import naive_negatives, reverse, structured_negatives
from lerobot_magic.teacher.reward_field import Teacher, TeacherWeights
from lerobot_magic import se3


def _segments(B=8, H=16):
    """Smooth expert-like segments: a straight motion from the TCP with a slow rotation."""
    torch.manual_seed(0)
    direction = torch.nn.functional.normalize(torch.randn(B, 3), dim=-1)
    t = torch.linspace(0, 1, H)
    pos = direction[:, None] * t[None, :, None] * 1.5
    R = se3.axis_angle_to_matrix(torch.randn(B, 1, 3) * 0.3 * t[None, :, None])
    grip = torch.ones(B, H, 1)
    return torch.cat([pos, se3.matrix_to_rotation_6d(R), grip], -1)


def test_infonce_on_hand_built_energies():
    pos = torch.tensor([0.0, 0.0])
    neg = torch.tensor([[10.0, 10.0], [0.0, 0.0]])
    loss, info = infonce_loss(pos, neg)
    # row 0: positive dominates (loss ~ 2 e^-10); row 1: uniform over 3 classes (loss log 3)
    assert abs(loss.item() - (torch.log(torch.tensor(3.0)).item() + 2 * torch.exp(torch.tensor(-10.0)).item()) / 2) < 1e-4
    assert info["infonce_accuracy"] == 0.5  # a tie (row 1) is not a correct ranking
    with pytest.raises(ValueError, match="energy_neg must be"):
        infonce_loss(pos, torch.zeros(3, 2))
    # a dropped negative leaves the softmax: row 1 is then uniform over 2 classes
    loss, _ = infonce_loss(pos, neg, valid=torch.tensor([[True, True], [True, False]]))
    assert abs(loss.item() - (torch.log(torch.tensor(2.0)).item() + 2 * torch.exp(torch.tensor(-10.0)).item()) / 2) < 1e-4


def test_a_time_shifted_copy_of_the_positive_is_no_negative(monkeypatch):
    """At an episode's end the expert holds still, so its segment H/2 steps later is the same segment:
    that row's time-shifted negative is dropped, every other negative kept."""
    from lerobot_magic.teacher import reward_field

    seen = {}

    def spy(energy_pos, energy_neg, temperature, valid=None):
        seen["valid"] = valid
        return infonce_loss(energy_pos, energy_neg, temperature, valid)

    monkeypatch.setattr(reward_field, "infonce_loss", spy)
    tau = _segments()
    shifted = tau.roll(1, 1)
    shifted[:2] = tau[:2]  # two rows hold still
    teacher = Teacher(8, 16, 32, 16, 0.1, TeacherWeights(lambda_fm=0.0))
    loss, _ = teacher.loss_from_features(torch.randn(8, 16), tau, shifted)
    assert torch.isfinite(loss)
    assert seen["valid"][:, 0].tolist() == [False, False] + [True] * 6 and seen["valid"][:, 1:].all()


def test_structured_negatives_are_each_kind():
    tau = _segments()
    shifted = tau.roll(4, dims=1)
    negs = structured_negatives(tau, shifted, position_scale=0.1, generator=torch.Generator().manual_seed(0))
    assert negs.shape == (8, 4, 16, 10)
    torch.testing.assert_close(negs[:, 0], shifted)
    # SE(3)-perturbed: starts near the expert, ends 3-8 cm (0.3-0.8 units) away
    start_gap = (negs[:, 1, 0, :3] - tau[:, 0, :3]).norm(dim=-1)
    end_gap = (negs[:, 1, -1, :3] - tau[:, -1, :3]).norm(dim=-1)
    assert (start_gap < end_gap).all() and (end_gap >= 0.3 - 1e-5).all() and (end_gap <= 0.8 + 1e-5).all()
    R = se3.rotation_6d_to_matrix(negs[:, 1, ..., 3:9])
    torch.testing.assert_close(R.transpose(-1, -2) @ R, torch.eye(3).expand_as(R), atol=1e-5, rtol=0)
    # other-episode: every row got some other row's segment
    assert all(any(torch.equal(negs[i, 2], tau[j]) for j in range(8) if j != i) for i in range(8))
    # reversed: starts where the expert starts, heads the other way
    rev = reverse(tau)
    torch.testing.assert_close(rev[:, 0, :3], tau[:, 0, :3])
    assert ((rev[:, -1, :3] - rev[:, 0, :3]) * (tau[:, -1, :3] - tau[:, 0, :3])).sum(-1).lt(0).all()
    assert naive_negatives(tau).shape == (8, 4, 16, 10)


def test_energy_head_is_spectrally_normalised():
    head = EnergyHead(state_dim=4, segment_dim=20, hidden_dim=16)
    linears = [m for m in head.net if isinstance(m, torch.nn.Linear)]
    assert linears and all(hasattr(m, "parametrizations") for m in linears)
    head.train()
    for _ in range(30):  # power iteration converges
        head(torch.randn(4, 4), torch.randn(4, 2, 10))
    for m in linears:
        assert torch.linalg.matrix_norm(m.weight, ord=2) < 1.05


def test_teacher_learns_to_rank_experts_above_structured_negatives():
    torch.manual_seed(0)
    B, H = 32, 8
    teacher = Teacher(obs_dim=6, horizon=H, hidden_dim=64, state_dim=32, position_scale=0.1,
                      weights=TeacherWeights(reward_clip=5.0))
    opt = torch.optim.Adam(teacher.parameters(), lr=1e-3)
    obs = torch.randn(B, 6)
    tau = _segments(B, H)
    tau_shifted = torch.cat([tau[:, H // 2 :], tau[:, -1:].expand(B, H // 2, 10)], 1)
    first = None
    for step in range(250):
        loss, info = teacher.loss(obs, tau, tau_shifted)
        first = first or info
        opt.zero_grad(); loss.backward(); opt.step()
    assert info["infonce_accuracy"] > 0.7 > first["infonce_accuracy"]
    assert info["ebm_margin"] > 1.0 > first["ebm_margin"]
    assert all(info[f"ebm_margin_{k}"] > 0 for k in ("time_shifted", "se3_perturbed", "other_episode", "reversed"))
    r = teacher.reward(obs, tau)
    assert r.abs().max() <= 5.0 and teacher.direction(obs, tau).shape == tau.shape


def test_reward_is_clipped_and_ebm_only_direction_is_energy_descent():
    teacher = Teacher(obs_dim=3, horizon=4, hidden_dim=16, state_dim=8, position_scale=0.1,
                      weights=TeacherWeights(lambda_ebm=1e4, lambda_fm=0.0, reward_clip=0.5))
    teacher.eval()  # spectral norm's power iteration would otherwise change the weights between calls
    obs, tau = torch.randn(5, 3), torch.randn(5, 4, 10)
    assert teacher.reward(obs, tau).abs().max() <= 0.5
    d = teacher.direction(obs, tau)
    s = teacher.encoder(obs)
    e0 = teacher.ebm(s, tau)
    e1 = teacher.ebm(s, tau + 1e-3 * d)
    assert (e1 < e0).all()
