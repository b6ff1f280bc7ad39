import math

import pytest
import torch

from livehps import rotations as rot


def random_rotvecs(n: int) -> torch.Tensor:
    torch.manual_seed(0)
    axis = torch.nn.functional.normalize(torch.randn(n, 3, dtype=torch.float64), dim=-1)
    return axis * torch.rand(n, 1, dtype=torch.float64) * 3.0


def test_axis_angle_round_trip():
    rotvecs = random_rotvecs(100)
    back = rot.matrix_to_axis_angle(rot.axis_angle_to_matrix(rotvecs))
    assert torch.allclose(back, rotvecs, atol=1e-9)


def test_known_rotation_about_z():
    matrix = rot.axis_angle_to_matrix(torch.tensor([0.0, 0.0, math.pi / 2], dtype=torch.float64))
    assert torch.allclose(matrix @ torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64),
                          torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64), atol=1e-12)  # fmt: skip


def test_6d_layout_and_round_trip():
    matrices = rot.axis_angle_to_matrix(random_rotvecs(50))
    rot6d = rot.matrix_to_rot6d(matrices)
    assert rot6d.shape == (50, 6)
    # first two columns, row-major
    assert torch.equal(rot6d[:, 0], matrices[:, 0, 0]) and torch.equal(rot6d[:, 1], matrices[:, 0, 1])
    assert torch.allclose(rot.rot6d_to_matrix(rot6d), matrices, atol=1e-9)
    # Gram-Schmidt makes any (non-degenerate) 6D a rotation
    noisy = rot.rot6d_to_matrix(rot6d + 0.1 * torch.randn_like(rot6d))
    assert torch.allclose(
        noisy @ noisy.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(50, 3, 3), atol=1e-9
    )
    assert torch.allclose(torch.det(noisy), torch.ones(50, dtype=torch.float64))


def test_quaternion_wxyz():
    quat = torch.tensor([math.cos(0.5), 0.0, math.sin(0.5), 0.0], dtype=torch.float64)  # 1 rad about y
    expected = rot.axis_angle_to_matrix(torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    assert torch.allclose(rot.quaternion_to_matrix(quat), expected, atol=1e-12)
    matrices = rot.axis_angle_to_matrix(random_rotvecs(20))
    assert torch.allclose(rot.quaternion_to_matrix(rot.matrix_to_quaternion(matrices)), matrices, atol=1e-9)
    assert (rot.matrix_to_quaternion(matrices)[:, 0] >= 0).all()


def test_geodesic_angle():
    a = rot.axis_angle_to_matrix(torch.tensor([[0.0, 0.0, 0.3]], dtype=torch.float64))
    b = rot.axis_angle_to_matrix(torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64))
    assert torch.allclose(rot.geodesic_angle(a, b), torch.tensor([0.7], dtype=torch.float64))


def test_to_matrix_layouts_agree_and_bad_shape_names_expected():
    rotvecs = random_rotvecs(24 * 2).reshape(2, 24, 3)
    matrices = rot.axis_angle_to_matrix(rotvecs)
    for layout in (rotvecs, rotvecs.reshape(2, 72), rot.matrix_to_rot6d(matrices), matrices):
        assert torch.allclose(rot.to_matrix(layout, 24), matrices, atol=1e-9)
    with pytest.raises(ValueError, match=r"\(B, 24, 3\)"):
        rot.to_matrix(torch.zeros(2, 23, 3), 24)
