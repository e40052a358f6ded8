import pytest
import torch

from lerobot_magic import flow_matching as fm


def test_path_endpoints_and_target_velocity():
    x_1 = torch.randn(8, 5)
    x_0 = torch.randn(8, 5)
    p0 = fm.sample_path(x_1, t=torch.zeros(8), x_0=x_0)
    p1 = fm.sample_path(x_1, t=torch.ones(8), x_0=x_0)
    torch.testing.assert_close(p0.x_t, x_0)  # t = 0 is noise
    torch.testing.assert_close(p1.x_t, x_1)  # t = 1 is data
    torch.testing.assert_close(p0.dx_t, x_1 - x_0)


def test_known_velocity_field_integrates_to_known_point():
    target = torch.tensor([[1.0, -2.0, 0.5]])
    x_0 = torch.tensor([[0.0, 0.0, 0.0]])
    # The straight-path field towards a fixed target from x_0: v = target - x_0 (constant).
    x_1 = fm.integrate(lambda x, t: (target - x_0).expand_as(x), x_0, num_steps=7)
    torch.testing.assert_close(x_1, target)
    # v = x gives x(1) = e * x(0); midpoint is second order: 200 steps are accurate to ~1e-5.
    x_e = fm.integrate(lambda x, t: x, torch.ones(1, 1, dtype=torch.float64), 200, method="midpoint")
    assert abs(x_e.item() - torch.e) < 1e-4
    # v = 2t integrates to t^2 on [0, 1]: time is passed correctly.
    x_t = fm.integrate(lambda x, t: 2 * t[:, None].expand_as(x), torch.zeros(1, 1, dtype=torch.float64), 100, method="midpoint")
    assert abs(x_t.item() - 1.0) < 1e-10


def test_differentiable_mode_keeps_the_graph():
    c = torch.tensor([[0.3, -0.7]], requires_grad=True)
    x = fm.integrate(lambda x, t: c.expand_as(x) * 2, torch.zeros(1, 2), 4, differentiable=True)
    x.sum().backward()
    torch.testing.assert_close(c.grad, torch.full((1, 2), 2.0))
    c2 = torch.tensor([[0.3]], requires_grad=True)
    assert not fm.integrate(lambda x, t: c2.expand_as(x), torch.zeros(1, 1), 4).requires_grad


def test_flow_matching_learns_a_conditional_point_mass():
    torch.manual_seed(0)
    model = fm.MLPVelocity(x_dim=2, cond_dim=1, hidden_dim=64)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    cond = torch.tensor([[-1.0], [1.0]])
    data = torch.tensor([[1.0, 1.0], [-2.0, 0.5]])
    for _ in range(600):
        idx = torch.randint(0, 2, (128,))
        path = fm.sample_path(data[idx])
        loss = fm.flow_matching_loss(model(path.x_t, path.t, cond[idx]), path)
        opt.zero_grad(); loss.backward(); opt.step()
    with torch.no_grad():
        samples = fm.integrate(lambda x, t: model(x, t, cond[[1]].expand(64, 1)), torch.randn(64, 2), 20)
    assert (samples.mean(0) - data[1]).norm() < 0.15


def test_bad_arguments_say_what_arrived():
    with pytest.raises(ValueError, match=r"t must have shape \[batch\]"):
        fm.sample_path(torch.zeros(4, 2), t=torch.zeros(3))
    with pytest.raises(ValueError, match="num_steps"):
        fm.integrate(lambda x, t: x, torch.zeros(1, 1), 0)


def test_data_prediction_is_the_same_flow():
    """A data-predicting model that outputs the true x_1 yields the straight-path velocity, its
    data-space loss is zero, and Euler integration lands exactly on x_1."""
    x_1 = torch.randn(4, 3, dtype=torch.float64)

    class Oracle(fm.MLPVelocity):
        def forward(self, x_t, t, cond):
            return (x_1 - x_t) / (1 - t[:, None]).clamp_min(1e-3)

    oracle = Oracle(3, 0, 8, prediction="data")
    path = fm.sample_path(x_1, t=torch.full((4,), 0.3, dtype=torch.float64))
    torch.testing.assert_close(oracle(path.x_t, path.t, None), path.dx_t)
    assert fm.flow_matching_loss(oracle(path.x_t, path.t, None), path, data_space=True).item() < 1e-20
    out = fm.integrate(lambda x, t: oracle(x, t, None), torch.randn(4, 3, dtype=torch.float64), 5)
    torch.testing.assert_close(out, x_1)
    with pytest.raises(ValueError, match="prediction must be"):
        fm.MLPVelocity(3, 0, 8, prediction="epsilon")
