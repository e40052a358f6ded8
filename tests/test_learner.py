import pytest
import torch

from lerobot_magic.learner.brain import Brain, importance_weights
from lerobot_magic.learner.critics import DualCritic, segment_return
from lerobot_magic.learner.eye import Eye
from lerobot_magic.learner.muscle import Muscle
from lerobot_magic.learner.vc1 import VC1, load_vc1_weights
from lerobot_magic.segments import canonical_euler, actions_to_segment, segment_to_actions

TINY_VIT = dict(img_size=32, patch_size=16, embed_dim=32, depth=2, num_heads=2)


def test_muscle_vjp_matches_finite_differences():
    torch.manual_seed(0)
    muscle = Muscle(state_dim=6, horizon=4, hidden_dim=32, num_flow_steps=5).double()
    s = torch.randn(3, 6, dtype=torch.float64)
    g = torch.randn(3, 10, dtype=torch.float64)
    noise = torch.randn(3, 40, dtype=torch.float64)
    v_tau = torch.randn(3, 4, 10, dtype=torch.float64)
    tcp = torch.cat([torch.rand(3, 3), torch.nn.functional.normalize(torch.randn(3, 4), dim=-1)], -1).double()
    v_g, tau = muscle.pullback(s, g, tcp, lambda tau: v_tau, noise=noise)
    assert v_g.shape == (3, 10) and tau.shape == (3, 4, 10)
    # J^T v by central differences of <v, tau(g)> along each subgoal coordinate
    eps = 1e-6
    fd = torch.zeros_like(g)
    for i in range(10):
        e = torch.zeros_like(g); e[:, i] = eps
        f_plus = (muscle.sample(s, g + e, tcp, noise) * v_tau).sum((1, 2))
        f_minus = (muscle.sample(s, g - e, tcp, noise) * v_tau).sum((1, 2))
        fd[:, i] = (f_plus - f_minus) / (2 * eps)
    torch.testing.assert_close(v_g, fd, atol=1e-6, rtol=1e-5)


def test_interpolation_prior_goes_from_the_tcp_to_the_subgoal():
    from lerobot_magic import se3
    from lerobot_magic.segments import interpolation_prior

    torch.manual_seed(0)
    tcp = torch.cat([torch.rand(5, 3), torch.nn.functional.normalize(torch.randn(5, 4), dim=-1)], -1).double()
    R_goal = se3.axis_angle_to_matrix(torch.randn(5, 3, dtype=torch.float64))
    g = torch.cat([torch.randn(5, 3, dtype=torch.float64), se3.matrix_to_rotation_6d(R_goal), -torch.ones(5, 1, dtype=torch.float64)], -1)
    prior = interpolation_prior(tcp, g, horizon=8)
    torch.testing.assert_close(prior[:, -1], g)  # reaches the subgoal at the last step
    torch.testing.assert_close(prior[:, 3, :3], g[:, :3] * 4 / 8)  # straight, evenly spaced
    R_now = se3.quaternion_to_matrix(tcp[:, 3:])
    angles = se3.rotation_geodesic_distance(R_now[:, None], se3.rotation_6d_to_matrix(prior[..., 3:9]))
    total = se3.rotation_geodesic_distance(R_now, R_goal)
    torch.testing.assert_close(angles, total[:, None] * torch.arange(1, 9, dtype=torch.float64) / 8)  # geodesic


def test_segment_encoding_round_trips_actions():
    torch.manual_seed(0)
    actions = torch.cat([torch.rand(4, 16, 3), (torch.rand(4, 16, 3) - 0.5) * 2, torch.rand(4, 16, 1) * 2 - 1], -1).double()
    tcp = torch.cat([torch.rand(4, 3), torch.nn.functional.normalize(torch.randn(4, 4), dim=-1)], -1).double()
    tau = actions_to_segment(actions, tcp, position_scale=0.1)
    assert tau.shape == (4, 16, 10)
    # the exact inverse, up to the recorded roll's branch [0, 2 pi) (segments.canonical_euler)
    torch.testing.assert_close(segment_to_actions(tau, tcp, 0.1), canonical_euler(actions))
    # relative positions: an action at the current TCP encodes to the origin
    at_tcp = actions.clone(); at_tcp[:, :, :3] = tcp[:, None, :3]
    assert actions_to_segment(at_tcp, tcp, 0.1)[..., :3].abs().max() < 1e-12


def test_brain_importance_weights_and_sampling():
    q = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 2.0, 3.0]])
    w = importance_weights(q, alpha=1.0)
    torch.testing.assert_close(w[0], torch.ones(4))  # uniform Q: plain behaviour cloning
    assert torch.all(w[1].diff() > 0) and abs(w[1].sum().item() - 4) < 1e-6
    with pytest.raises(ValueError, match="alpha must be > 0"):
        importance_weights(q, 0.0)
    brain = Brain(state_dim=8, hidden_dim=32)
    assert brain.sample(torch.randn(5, 8)).shape == (5, 10)


def test_dual_critic_targets_and_gradient():
    critic = DualCritic(state_dim=4, hidden_dim=16)
    s, g = torch.randn(6, 4), torch.randn(6, 10)
    assert critic.q_task(s, g).shape == (2, 6)
    assert critic.task_value_gradient(s, g).shape == (6, 10)
    r = segment_return(torch.ones(2, 3), gamma=0.5, is_pad=torch.tensor([[False, False, False], [False, True, True]]))
    torch.testing.assert_close(r, torch.tensor([1.75, 1.0]))
    before = [p.clone() for p in critic.q_task_target.parameters()]
    with torch.no_grad():
        for p in critic.q_task.parameters():
            p.add_(1.0)
    critic.update_targets(0.5)
    assert all(not torch.equal(a, b) for a, b in zip(before, critic.q_task_target.parameters()))


@pytest.mark.parametrize("backbone", ["state", "cnn", "vc1"])
def test_eye_backbones(backbone):
    images = {"observation.images.base_camera": torch.rand(2, 3, 32, 32), "observation.images.wrist": torch.rand(2, 3, 32, 32)}
    keys = [] if backbone == "state" else sorted(images)
    eye = Eye(backbone, proprio_dim=27, env_state_dim=10 if backbone == "state" else 0, image_keys=keys,
              feature_dim=16, hidden_dim=32, vc1_kwargs=TINY_VIT)
    s = eye(torch.randn(2, 27), torch.randn(2, 10) if backbone == "state" else None, images)
    assert s.shape == (2, 16) and torch.isfinite(s).all()
    if backbone == "vc1":  # frozen: no gradients into the ViT
        assert not any(p.requires_grad for p in eye.visual.parameters())


def test_vc1_loads_a_locally_saved_checkpoint(tmp_path):
    torch.manual_seed(0)
    source = VC1(**TINY_VIT)
    # The layout VC-1 checkpoints ship in: {"model": state_dict} plus MAE decoder keys we must ignore.
    state = {f"module.{k}": v for k, v in source.state_dict().items()}
    state["decoder_embed.weight"] = torch.zeros(1)
    path = tmp_path / "vc1_tiny.pth"
    torch.save({"model": state}, path)
    target = VC1(**TINY_VIT)
    load_vc1_weights(target, str(path))
    x = torch.rand(2, 3, 40, 40)
    torch.testing.assert_close(target(x), source(x))
    torch.save({"model": {"cls_token": state["module.cls_token"]}}, tmp_path / "broken.pth")
    with pytest.raises(KeyError, match="lacks encoder keys"):
        load_vc1_weights(VC1(**TINY_VIT), str(tmp_path / "broken.pth"))
