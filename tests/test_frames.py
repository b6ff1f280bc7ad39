"""Sensor-relative and torso frames (models/frames.py): the geometry, and what it buys a model."""

import dataclasses

import pytest
import torch

from livehps.body import BodyModel
from livehps.models import build_model, frames
from livehps.rotations import axis_angle_to_matrix
from livehps.train.loop import model_config


@pytest.fixture(scope="module")
def body() -> BodyModel:
    return BodyModel()


def window(seed: int = 0, batch: int = 2, length: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    points = 0.3 * torch.randn(batch, length, 256, 3, generator=generator)
    loc = torch.tensor([[6.0, 3.0, 1.0], [-2.0, -7.0, 0.9]])[:batch, None] + 0.05 * torch.randn(
        batch, length, 3, generator=generator
    )
    return points, loc


@pytest.mark.parametrize("architecture", ["livehps++", "livehps"])
def test_sensor_frame_model_is_equivariant_to_turning_the_scene_about_the_sensor(body, architecture):
    """Rotating the whole window about the sensor's vertical axis rotates every output with it:
    exact by construction in the sensor frame, not so in the world frame."""
    torch.manual_seed(0)
    name = "small" if architecture == "livehps++" else "livehps-small"
    config = dataclasses.replace(model_config(name, architecture=architecture), frame="sensor", solver_frame="torso")
    model = build_model(architecture, config, body=body).eval()
    world = build_model(architecture, dataclasses.replace(config, frame="world"), body=body).eval()
    world.load_state_dict(model.state_dict())
    points, loc = window()
    turn = frames.yaw_matrix(torch.tensor([0.9, -2.1]))
    with torch.no_grad():
        out = model(points, loc)
        turned = model(frames.rotate_points(points, turn), frames.rotate_points(loc, turn))
        world_out = world(points, loc)
        world_turned = world(frames.rotate_points(points, turn), frames.rotate_points(loc, turn))
    for key in ("joints_tbt", "joints_kpo", "translation_kpo", "smpl_joints", "vertices"):
        if key in out:
            assert torch.allclose(frames.rotate_points(out[key], turn), turned[key], atol=1e-4), key
    root = turn[:, None] @ out["rotmat"][:, :, 0]
    assert torch.allclose(root, turned["rotmat"][:, :, 0], atol=1e-4)
    assert torch.allclose(out["rotmat"][:, :, 1:], turned["rotmat"][:, :, 1:], atol=1e-4)
    # SMPL trans follows the posed pelvis: the body posed from (rotmat, betas, smpl_trans) is the output
    rest_pelvis = body.rest_joints(out["betas"])[:, 0]
    assert torch.allclose(turned["smpl_trans"] + rest_pelvis[:, None], turned["smpl_joints"][:, :, 0], atol=1e-4)
    # posed in the world (LiveHPS++: the rotation on the root and pelvis) as the frame's body turned
    posed = body(out["rotmat"].flatten(0, 1), out["betas"], out["smpl_trans"].flatten(0, 1))
    assert torch.allclose(posed.vertices.view_as(out["vertices"]), out["vertices"], atol=1e-4)
    with torch.no_grad():
        in_frame_points, in_frame_loc, to_world = model.to_model_frame(points, loc)
        in_frame = model.forward_in_frame(in_frame_points, in_frame_loc, None, "smpl")
        turned_after = frames.outputs_to_world(in_frame, to_world)
    for key in frames.POSED_KEYS:
        assert torch.allclose(turned_after[key], out[key], atol=1e-4), key
    drift = (frames.rotate_points(world_out["smpl_joints"], turn) - world_turned["smpl_joints"]).abs().max()
    assert drift > 1e-2  # the world-frame model is not equivariant: the test can tell them apart


def test_torso_frame_recovers_the_root_rotation(body):
    """Kabsch of the rest torso onto a posed one gives the posed root rotation (and a proper one)."""
    rest = body.rest_joints(torch.zeros(1, body.n_betas))[0]
    root = axis_angle_to_matrix(torch.tensor([[0.3, 2.5, -0.4], [1.4, 0.0, 0.2], [0.0, 0.0, 3.1]]))
    posed = (rest - rest[:1]) @ root.transpose(1, 2)  # (3, 24, 3)
    recovered = frames.torso_frame(posed, rest - rest[:1])
    assert torch.allclose(recovered, root, atol=1e-5)
    assert torch.allclose(torch.linalg.det(recovered), torch.ones(3), atol=1e-5)
    mirrored = posed * torch.tensor([-1.0, 1.0, 1.0])  # a reflection is not a rotation: det stays +1
    assert torch.allclose(torch.linalg.det(frames.torso_frame(mirrored, rest - rest[:1])), torch.ones(3), atol=1e-5)


def test_sensor_yaw_puts_the_person_on_the_x_axis():
    _, loc = window()
    yaw = frames.sensor_yaw(loc)
    centred = frames.rotate_points(loc, frames.yaw_matrix(-yaw)).mean(1)
    assert torch.allclose(centred[:, 1], torch.zeros(2), atol=1e-5) and (centred[:, 0] > 0).all()


def refined_body(body: BodyModel, rot6d: torch.Tensor, betas: torch.Tensor, pelvis: torch.Tensor):
    """``refine_window``'s answer posed: rot6d (B, L, 24, 6), betas (B, S), pelvis (B, L, 3) -> the
    body's output for the B x L frames (each window's frames on its betas, the pelvis joint placed)."""
    length = rot6d.shape[1]
    frame_betas = betas.repeat_interleave(length, 0)
    return body(rot6d.reshape(-1, 24, 6), frame_betas, pelvis.reshape(-1, 3) - body.rest_joints(frame_betas)[:, 0])


def test_refinement_pulls_a_perturbed_body_onto_its_joints_and_points(body):
    """Test-time refinement from a perturbed answer: the joint error falls, outlier points (an
    object 1 m away) do not stop it, and the network's answer is the start (0 steps = no change)."""
    from livehps.models.refine import Refinement, refine_window
    from livehps.rotations import matrix_to_rot6d

    generator = torch.Generator().manual_seed(0)
    batch, length = 1, 6
    gt_pose = 0.3 * torch.randn(batch * length, 24, 3, generator=generator)
    gt_betas = torch.zeros(batch, body.n_betas)
    gt_pelvis = torch.tensor([5.0, 1.0, 1.0]).expand(batch * length, 3)
    rest_pelvis = body.rest_joints(gt_betas)[:, 0]
    truth = body(gt_pose, gt_betas.expand(batch * length, -1), gt_pelvis - rest_pelvis)
    points = truth.vertices[:, ::30][:, :200]
    points = torch.cat([points, points[:, :40] + torch.tensor([1.0, 0.0, 0.0])], 1).view(batch, length, -1, 3)
    start = matrix_to_rot6d(axis_angle_to_matrix(gt_pose + 0.15 * torch.randn(gt_pose.shape, generator=generator)))
    start = start.view(batch, length, 24, 6)
    start_pelvis = gt_pelvis.reshape(batch, length, 3) + 0.05
    target = truth.joints.view(batch, length, 24, 3)

    def joint_error(rot6d, betas, pelvis):
        return (refined_body(body, rot6d, betas, pelvis).joints - truth.joints).norm(dim=-1).mean().item()

    before = joint_error(start, gt_betas, start_pelvis)
    unchanged = refine_window(body, start, gt_betas, start_pelvis, target, points, Refinement(iterations=0))
    assert torch.equal(unchanged[0], start)
    # the frames are unrelated random poses here: no smoothness term
    refined = refine_window(body, start, gt_betas, start_pelvis, target, points, Refinement(iterations=30, smooth=0))
    after = joint_error(*refined)
    assert after < 0.5 * before, (before, after)


def test_refinement_keeps_the_rotations_that_the_data_leaves_open(body):
    """From the true answer, with joints 3 cm off as the network's are (unrelated frames: no
    smoothness term): Adam's normalised steps move every rotation by about lr a step, however weakly
    the joints and points hold it (twists above all). The default eps (0.1) turns those steps into
    plain gradient steps, which leave such rotations nearly where they were: the global rotations
    drift ~half as far as with Adam's own 1e-8, the joints no further from the truth. With the
    earlier optimiser settings, the prior 3.0 keeps them nearer than the earlier 0.1."""
    from livehps.models.refine import Refinement, refine_window
    from livehps.rotations import matrix_to_rot6d

    generator = torch.Generator().manual_seed(3)
    batch, length = 1, 8
    gt_pose = 0.25 * torch.randn(batch * length, 24, 3, generator=generator)
    gt_betas = torch.zeros(batch, body.n_betas)
    gt_pelvis = torch.tensor([6.0, -2.0, 1.0]).expand(batch * length, 3)
    truth = body(gt_pose, gt_betas.expand(batch * length, -1), gt_pelvis - body.rest_joints(gt_betas)[:, 0])
    points = truth.vertices[:, ::25].reshape(batch, length, -1, 3)
    target = (truth.joints + 0.03 * torch.randn(truth.joints.shape, generator=generator)).view(batch, length, 24, 3)
    start = matrix_to_rot6d(axis_angle_to_matrix(gt_pose)).view(batch, length, 24, 6)
    pelvis = gt_pelvis.reshape(batch, length, 3)
    gt_global = body(gt_pose, gt_betas.expand(batch * length, -1)).joint_rotations

    def drift(**fields):
        config = Refinement(smooth=0.0, **fields)
        posed = refined_body(body, *refine_window(body, start, gt_betas, pelvis, target, points, config))
        relative = gt_global.transpose(-1, -2) @ posed.joint_rotations
        cos = ((relative.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
        return torch.rad2deg(torch.acos(cos)).mean().item(), (posed.joints - truth.joints).norm(dim=-1).mean().item()

    assert Refinement().prior == 3.0 and Refinement().eps == 0.1
    angle, joint_error = drift()
    adam_angle, adam_joint_error = drift(eps=1e-8)
    assert angle < 0.7 * adam_angle, (angle, adam_angle)
    assert joint_error < adam_joint_error + 1e-4, (joint_error, adam_joint_error)
    earlier = {"eps": 1e-8, "lr": 0.01, "match_every": 4}
    earlier_angle, earlier_joint_error = drift(**earlier)
    weak_prior_angle, weak_prior_joint_error = drift(**earlier, prior=0.1)
    assert earlier_angle < 0.8 * weak_prior_angle, (earlier_angle, weak_prior_angle)
    assert earlier_joint_error < weak_prior_joint_error + 1e-4, (earlier_joint_error, weak_prior_joint_error)


def test_refinement_is_continuous_in_its_points(body):
    """Points rounded by 5 um (a text export, float32 against float64) change the refined joints by
    under 0.1 mm with the defaults (the points matched once, at the start); searching the matches
    again every 4th step, as before 2026-12-25, changes them by centimetres from the same start."""
    from livehps.models.refine import Refinement, refine_window
    from livehps.rotations import matrix_to_rot6d

    generator = torch.Generator().manual_seed(5)
    length = 24
    keys = 0.3 * torch.randn(2, 24, 3, generator=generator)  # a smooth motion between two poses
    gt_pose = torch.lerp(keys[0], keys[1], torch.linspace(0, 1, length)[:, None, None])
    betas = torch.zeros(1, body.n_betas)
    gt_pelvis = torch.stack([torch.linspace(8.0, 9.0, length), torch.full((length,), 3.0),
                             torch.full((length,), 1.0)], 1)  # fmt: skip
    truth = body(gt_pose, betas.expand(length, -1), gt_pelvis - body.rest_joints(betas)[:, 0])
    hits = torch.randint(0, body.n_vertices, (length, 24), generator=generator)  # 24 points a frame
    points = torch.gather(truth.vertices, 1, hits[..., None].expand(-1, -1, 3))
    points = points + 0.01 * torch.randn(points.shape, generator=generator)
    points = torch.cat([points, points[:, :6] + torch.tensor([0.6, 0.0, 0.0])], 1)[None]  # and an object
    rounded = (torch.round(points.double() / 5e-6) * 5e-6).float()
    noisy_pose = gt_pose + 0.1 * torch.randn(gt_pose.shape, generator=generator)
    start = matrix_to_rot6d(axis_angle_to_matrix(noisy_pose))[None]
    target = (truth.joints + 0.03 * torch.randn(truth.joints.shape, generator=generator))[None]
    pelvis = (gt_pelvis + 0.03)[None]

    def joints(config, frame_points):
        return refined_body(body, *refine_window(body, start, betas, pelvis, target, frame_points, config)).joints

    start_error = (joints(Refinement(iterations=0), points) - truth.joints).norm(dim=-1).mean()
    refined = joints(Refinement(), points)
    assert (refined - truth.joints).norm(dim=-1).mean() < 0.7 * start_error
    assert (refined - joints(Refinement(), rounded)).norm(dim=-1).max() < 1e-4
    rematched = Refinement(match_every=4)
    assert (joints(rematched, points) - joints(rematched, rounded)).norm(dim=-1).max() > 1e-3


def test_nearest_vertex_term_has_the_dense_minimum_value_and_gradient():
    from livehps.models.refine import nearest_squared

    generator = torch.Generator().manual_seed(4)
    points = torch.randn(3, 50, 3, generator=generator, dtype=torch.float64)
    vertices = torch.randn(3, 80, 3, generator=generator, dtype=torch.float64)
    dense_vertices = vertices.clone().requires_grad_(True)
    dense = torch.cdist(points, dense_vertices).amin(-1).square()
    (dense / (dense + 0.01)).sum().backward()
    sparse_vertices = vertices.clone().requires_grad_(True)
    sparse = nearest_squared(points, sparse_vertices)
    (sparse / (sparse + 0.01)).sum().backward()
    torch.testing.assert_close(sparse, dense)
    torch.testing.assert_close(sparse_vertices.grad, dense_vertices.grad)
    assert dense_vertices.grad.abs().sum() > 0 and (dense_vertices.grad.abs().sum(-1) == 0).any()  # only nearest ones


def test_nearest_vertices_are_exact_in_float32_far_from_the_sensor():
    """A body 20 m away in float32: cdist's |x|^2 + |y|^2 - 2xy form loses millimetres there; the
    search about each frame's own origin finds the same vertices as float64 does."""
    from livehps.models.refine import nearest_vertices

    generator = torch.Generator().manual_seed(6)
    far = torch.tensor([17.0, -11.0, 0.9], dtype=torch.float64)
    vertices = far + 0.3 * torch.randn(4, 860, 3, generator=generator, dtype=torch.float64)
    points = vertices[:, :200] + 0.01 * torch.randn(4, 200, 3, generator=generator, dtype=torch.float64)
    exact = torch.cdist(points, vertices).argmin(-1)
    assert torch.equal(nearest_vertices(points.float(), vertices.float()), exact)


def test_each_observed_point_counts_once_however_the_frame_was_tiled():
    from livehps.models.refine import distinct_points

    generator = torch.Generator().manual_seed(5)
    cloud = torch.randn(2, 40, 3, generator=generator)
    tiled = torch.stack([cloud[0, torch.arange(256) % 40], cloud[1, torch.randperm(256, generator=generator) % 40]])
    mask = distinct_points(tiled)
    assert mask.sum(1).tolist() == [40, 40]
    for frame in range(2):  # one of each distinct point, all of them
        assert torch.equal(torch.unique(tiled[frame][mask[frame]], dim=0), torch.unique(cloud[frame], dim=0))
