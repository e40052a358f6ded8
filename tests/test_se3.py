import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from lerobot_magic import se3

N = 256


@pytest.fixture
def rotations():
    return Rotation.random(N, random_state=0)


def test_quaternion_matches_scipy_and_round_trips(rotations):
    q_xyzw = rotations.as_quat()
    q_wxyz = torch.tensor(np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], 1))
    R = se3.quaternion_to_matrix(q_wxyz)
    np.testing.assert_allclose(R.numpy(), rotations.as_matrix(), atol=1e-10)
    q_back = se3.matrix_to_quaternion(R)
    assert (q_back[:, 0] >= 0).all()
    # same rotation up to the q / -q ambiguity
    np.testing.assert_allclose(np.abs((q_back * q_wxyz).sum(-1)), 1.0, atol=1e-9)


def test_rotation_6d_round_trip_and_orthonormal(rotations):
    R = torch.tensor(rotations.as_matrix())
    np.testing.assert_allclose(se3.rotation_6d_to_matrix(se3.matrix_to_rotation_6d(R)).numpy(), R.numpy(), atol=1e-10)
    # any non-degenerate 6-D vector maps to a proper rotation
    Rn = se3.rotation_6d_to_matrix(torch.randn(N, 6, dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64).expand(N, 3, 3)
    np.testing.assert_allclose((Rn.transpose(1, 2) @ Rn).numpy(), eye.numpy(), atol=1e-10)
    np.testing.assert_allclose(torch.linalg.det(Rn).numpy(), 1.0, atol=1e-10)


def test_axis_angle_matches_scipy(rotations):
    rv = torch.tensor(rotations.as_rotvec())
    np.testing.assert_allclose(se3.axis_angle_to_matrix(rv).numpy(), rotations.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(se3.matrix_to_axis_angle(se3.axis_angle_to_matrix(rv)).numpy(), rv.numpy(), atol=1e-8)
    tiny = torch.tensor([[1e-9, -2e-9, 0.0]], dtype=torch.float64)
    np.testing.assert_allclose(se3.matrix_to_axis_angle(se3.axis_angle_to_matrix(tiny)).numpy(), tiny.numpy(), atol=1e-12)


def test_euler_xyz_is_intrinsic_like_maniskill(rotations):
    angles = rotations.as_euler("XYZ")  # scipy: upper case = intrinsic
    R = se3.euler_xyz_to_matrix(torch.tensor(angles))
    np.testing.assert_allclose(R.numpy(), rotations.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(se3.matrix_to_euler_xyz(R).numpy(), angles, atol=1e-8)


def test_euler_xyz_agrees_with_maniskill_controller_decoding():
    from mani_skill.utils.geometry.rotation_conversions import euler_angles_to_matrix

    angles = torch.rand(32, 3, dtype=torch.float64) * 2 - 1
    np.testing.assert_allclose(se3.euler_xyz_to_matrix(angles).numpy(), euler_angles_to_matrix(angles, "XYZ").numpy(), atol=1e-12)


def test_se3_exp_log_round_trip_and_interpolation():
    g = torch.Generator().manual_seed(0)
    xi = torch.randn(N, 6, generator=g, dtype=torch.float64)
    # angles in [0, 3) < pi, where log is the inverse of exp
    xi[:, 3:] = torch.nn.functional.normalize(xi[:, 3:], dim=-1) * 3 * torch.rand(N, 1, generator=g, dtype=torch.float64)
    T = se3.se3_exp(xi)
    np.testing.assert_allclose(se3.se3_log(T).numpy(), xi.numpy(), atol=1e-8)
    np.testing.assert_allclose((se3.pose_inverse(T) @ T).numpy(), torch.eye(4, dtype=torch.float64).expand(N, 4, 4).numpy(), atol=1e-10)
    T0, T1 = T[: N // 2], T[N // 2 :]
    np.testing.assert_allclose(se3.se3_interpolate(T0, T1, 0.0).numpy(), T0.numpy(), atol=1e-9)
    np.testing.assert_allclose(se3.se3_interpolate(T0, T1, 1.0).numpy(), T1.numpy(), atol=1e-8)
    mid = se3.se3_interpolate(T0, T1, 0.5)
    # the midpoint is half-way in the geodesic sense: same twist to both ends
    np.testing.assert_allclose(se3.se3_log(se3.pose_inverse(T0) @ mid).numpy(), se3.se3_log(se3.pose_inverse(mid) @ T1).numpy(), atol=1e-7)


def test_pos_quat_pose_round_trip():
    q = torch.nn.functional.normalize(torch.randn(16, 4, dtype=torch.float64), dim=-1)
    q = torch.where(q[:, :1] < 0, -q, q)
    pq = torch.cat([torch.randn(16, 3, dtype=torch.float64), q], -1)
    np.testing.assert_allclose(se3.pose_to_pos_quat(se3.pose_from_pos_quat(pq)).numpy(), pq.numpy(), atol=1e-10)


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match="d6 must have trailing shape"):
        se3.rotation_6d_to_matrix(torch.zeros(3, 5))


def test_gradients_are_finite_at_the_identity_and_half_turns():
    """The coupling differentiates through these conversions (Muscle prior), often at R = I."""
    for R in (torch.eye(3, dtype=torch.float64), torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))):
        R = R.clone().requires_grad_(True)
        (se3.matrix_to_axis_angle(R).sum() + se3.matrix_to_quaternion(R).sum()).backward()
        assert torch.isfinite(R.grad).all()
