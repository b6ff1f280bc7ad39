import pickle
import sys
import types

import numpy as np
import pytest
import torch

from livehps.body import JOINT_NAMES, BodyModel, BodyModelFileError, load_body_model_data
from livehps.body.io import DEFAULT_MODEL_PATH


def test_default_model_sizes(body):
    assert body.n_joints == 24 and body.n_betas == 10
    assert 6500 <= body.n_vertices <= 7200
    assert body.faces.max() < body.n_vertices
    assert torch.allclose(body.weights.sum(1), torch.ones(body.n_vertices, dtype=torch.float64), atol=1e-5)


def test_zero_pose_gives_template(body):
    out = body(torch.zeros(1, 24, 3, dtype=torch.float64))
    assert torch.allclose(out.vertices[0], body.v_template, atol=1e-10)
    assert torch.allclose(out.joints[0], body.J_regressor @ body.v_template, atol=1e-10)


def test_regressor_on_template_gives_rest_joints(body):
    data = np.load(DEFAULT_MODEL_PATH)
    regressed = data["J_regressor"].astype(np.float64) @ data["v_template"].astype(np.float64)
    assert np.abs(regressed - data["joints_template"]).max() < 2e-3  # metres
    # T-pose in SMPL's frame: arms along +-X at shoulder height, head above pelvis, feet below
    joints = regressed
    left_wrist, right_wrist = joints[JOINT_NAMES.index("left_wrist")], joints[JOINT_NAMES.index("right_wrist")]
    assert left_wrist[0] > 0.5 and right_wrist[0] < -0.5
    assert abs(left_wrist[1] - joints[JOINT_NAMES.index("left_shoulder")][1]) < 0.03
    assert joints[JOINT_NAMES.index("head")][1] > joints[0][1] + 0.4
    assert joints[JOINT_NAMES.index("left_ankle")][1] < joints[0][1] - 0.7


def test_rotated_joint_moves_only_its_skinned_region(body):
    pose = torch.zeros(1, 24, 3, dtype=torch.float64)
    elbow = JOINT_NAMES.index("left_elbow")
    pose[0, elbow] = torch.tensor([0.0, -1.2, 0.0], dtype=torch.float64)
    out = body(pose)
    moved = (out.vertices[0] - body.v_template).norm(dim=-1) > 1e-6  # float32 weights sum to 1 +- 1e-7
    descendants = {elbow, JOINT_NAMES.index("left_wrist"), JOINT_NAMES.index("left_hand")}
    influenced = body.weights[:, sorted(descendants)].sum(1) > 0
    assert moved.any()
    assert torch.equal(moved, influenced)
    # joints up the chain stay; the wrist swings about the elbow at constant distance
    assert torch.allclose(out.joints[0, :elbow], body.J_template[:elbow], atol=1e-12)
    wrist = JOINT_NAMES.index("left_wrist")
    rest_len = (body.J_template[wrist] - body.J_template[elbow]).norm()
    assert torch.allclose((out.joints[0, wrist] - out.joints[0, elbow]).norm(), rest_len)
    assert (out.joints[0, wrist] - body.J_template[wrist]).norm() > 0.1


def test_gradients_flow_to_pose_and_betas(body):
    pose = (0.2 * torch.randn(2, 24, 3, dtype=torch.float64)).requires_grad_()
    betas = torch.zeros(2, 10, dtype=torch.float64, requires_grad=True)
    out = body(pose, betas, torch.zeros(2, 3, dtype=torch.float64))
    (out.vertices.square().sum() + out.joints.square().sum()).backward()
    assert pose.grad.abs().sum() > 0 and betas.grad.abs().sum() > 0
    assert torch.isfinite(pose.grad).all()


def test_pose_layouts_and_translation_agree(body):
    from livehps.rotations import axis_angle_to_matrix, matrix_to_rot6d

    rotvecs = 0.3 * torch.randn(3, 24, 3, dtype=torch.float64)
    transl = torch.randn(3, 3, dtype=torch.float64)
    reference = body(rotvecs, transl=transl)
    matrices = axis_angle_to_matrix(rotvecs)
    for pose in (rotvecs.reshape(3, 72), matrix_to_rot6d(matrices), matrices):
        out = body(pose, transl=transl)
        assert torch.allclose(out.vertices, reference.vertices, atol=1e-9)
    untranslated = body(rotvecs)
    assert torch.allclose(reference.joints - untranslated.joints, transl[:, None].expand(3, 24, 3), atol=1e-12)


def test_betas_change_shape_and_height(body):
    tall = body.shaped_vertices(torch.tensor([[2.0] + [0] * 9], dtype=torch.float64))
    short = body.shaped_vertices(torch.tensor([[-2.0] + [0] * 9], dtype=torch.float64))
    height = lambda v: float(v[0, :, 1].max() - v[0, :, 1].min())  # noqa: E731
    assert height(tall) > height(short) + 0.05  # the first component is stature


def test_float32_matches_float64(body):
    body32 = BodyModel()
    pose = 0.4 * torch.randn(4, 24, 3, dtype=torch.float64)
    out32 = body32(pose.float(), torch.ones(4, 10) * 0.5)
    out64 = body(pose, torch.ones(4, 10, dtype=torch.float64) * 0.5)
    assert out32.vertices.dtype == torch.float32
    assert (out32.vertices.double() - out64.vertices).abs().max() < 1e-5


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(pose=torch.zeros(2, 23, 3)), r"expected \(B, 24, 3\)"),
        (dict(pose=torch.zeros(2, 24, 3), betas=torch.zeros(3, 10)), r"expected \(2, <= 10\)"),
        (dict(pose=torch.zeros(2, 24, 3), betas=torch.zeros(2, 11)), r"expected \(2, <= 10\)"),
        (dict(pose=torch.zeros(2, 24, 3), transl=torch.zeros(2, 2)), r"expected \(2, 3\)"),
    ],
)
def test_wrong_shapes_name_expected_shape(kwargs, message):
    with pytest.raises(ValueError, match=message):
        BodyModel()(**kwargs)


def _smpl_like_dict(data) -> dict:
    return {
        "v_template": data.v_template, "shapedirs": data.shapedirs, "J_regressor": data.J_regressor,
        "weights": data.weights, "kintree_table": np.stack([data.parents, np.arange(24)]), "f": data.faces,
    }  # fmt: skip


def test_pkl_with_chumpy_objects_loads_like_npz(tmp_path):
    import scipy.sparse

    data = load_body_model_data()
    # a stand-in chumpy module, present only while writing: loading must not need it
    module = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x

        def __getstate__(self):
            return {"x": self.x, "_cache": {}}

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    module.Ch = Ch
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = types.ModuleType("chumpy"), module
    try:
        raw = _smpl_like_dict(data)
        raw["shapedirs"] = Ch(data.shapedirs)
        raw["v_template"] = Ch(data.v_template)
        raw["J_regressor"] = scipy.sparse.csc_matrix(data.J_regressor)
        raw["bs_style"] = "lbs"
        path = tmp_path / "SMPL_TEST.pkl"
        path.write_bytes(pickle.dumps(raw, protocol=2))
    finally:
        del sys.modules["chumpy"], sys.modules["chumpy.ch"]
    loaded = load_body_model_data(path)
    for key in ("v_template", "shapedirs", "J_regressor", "weights", "faces", "parents"):
        assert np.array_equal(getattr(loaded, key), getattr(data, key)), key
    out_npz = BodyModel(data)(torch.ones(1, 24, 3) * 0.1)
    out_pkl = BodyModel(loaded)(torch.ones(1, 24, 3) * 0.1)
    assert torch.equal(out_npz.vertices, out_pkl.vertices)


def test_pkl_with_foreign_class_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            import os

            return (os.system, ("echo pwned",))

    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"v_template": Evil()}))
    with pytest.raises(BodyModelFileError, match="refusing to unpickle"):
        load_body_model_data(path)


def test_missing_key_is_named(tmp_path):
    raw = _smpl_like_dict(load_body_model_data())
    del raw["weights"]
    np.savez(tmp_path / "broken.npz", **raw)
    with pytest.raises(BodyModelFileError, match=r"broken\.npz.*'weights'"):
        load_body_model_data(tmp_path / "broken.npz")


def test_misshaped_key_is_named(tmp_path):
    raw = _smpl_like_dict(load_body_model_data())
    raw["shapedirs"] = raw["shapedirs"][:100]
    np.savez(tmp_path / "bad.npz", **raw)
    with pytest.raises(BodyModelFileError, match=r"'shapedirs' has shape \(100, 3, 10\)"):
        load_body_model_data(tmp_path / "bad.npz")


def test_posedirs_are_applied_when_present(tmp_path):
    data = load_body_model_data()
    raw = _smpl_like_dict(data)
    posedirs = np.zeros((data.n_vertices, 3, 207))
    posedirs[:, 1, 4] = 0.1  # feature 4 = R_left_hip[1, 1] - 1: lifts every vertex when the hip bends
    raw["posedirs"] = posedirs
    np.savez(tmp_path / "with_posedirs.npz", **raw)
    body = BodyModel.from_file(tmp_path / "with_posedirs.npz", dtype=torch.float64)
    pose = torch.zeros(1, 24, 3, dtype=torch.float64)
    assert torch.allclose(body(pose).vertices[0], body.v_template)  # zero pose: no corrective
    pose[0, 1] = torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64)
    plain = BodyModel(data, dtype=torch.float64)(pose).vertices
    assert (body(pose).vertices - plain).abs().max() > 1e-4


def test_env_var_selects_body_model(tmp_path, monkeypatch):
    raw = _smpl_like_dict(load_body_model_data())
    raw["v_template"] = raw["v_template"] + 1.0
    np.savez(tmp_path / "shifted.npz", **raw)
    monkeypatch.setenv("LIVEHPS_BODY_MODEL", str(tmp_path / "shifted.npz"))
    assert np.allclose(load_body_model_data().v_template, load_body_model_data(DEFAULT_MODEL_PATH).v_template + 1.0)


def test_vertex_subset_equals_the_full_forward(body):
    pose = 0.3 * torch.randn(3, 24, 3, dtype=torch.float64)
    betas = torch.randn(3, 10, dtype=torch.float64)
    ids = torch.arange(0, body.n_vertices, 7)
    full = body(pose, betas, torch.ones(3, 3, dtype=torch.float64))
    subset = body(pose, betas, torch.ones(3, 3, dtype=torch.float64), vertex_ids=ids)
    assert torch.allclose(subset.vertices, full.vertices[:, ids], atol=1e-12)
    assert torch.equal(subset.joints, full.joints)


def test_skinning_is_each_vertexs_weighted_sum_of_joint_transforms(body):
    """Linear blend skinning written out vertex by vertex: sum_j w_vj (R_j (v - J_j) + J'_j), with R_j
    and J'_j the global rotations and posed joints (the batched GEMM and its layout in ``forward``)."""
    assert body.posedirs is None  # the embedded model: no pose blend shapes to add to the rest vertices
    generator = torch.Generator().manual_seed(3)
    pose = 0.4 * torch.randn(4, 24, 3, generator=generator, dtype=torch.float64)
    betas = torch.randn(4, 10, generator=generator, dtype=torch.float64)
    ids = torch.arange(0, body.n_vertices, 5)
    out = body(pose, betas, vertex_ids=ids)
    rest_vertices = body.shaped_vertices(betas, ids)
    for frame in range(4):
        relative = rest_vertices[frame][:, None] - out.rest_joints[frame][None]  # (V, J, 3)
        moved = torch.einsum("jab,vjb->vja", out.joint_rotations[frame], relative) + out.joints[frame][None]
        expected = (body.weights[ids][..., None] * moved).sum(1)
        torch.testing.assert_close(out.vertices[frame], expected, atol=1e-10, rtol=0)


def test_skinning_backward_equals_autograd_over_the_formula(body):
    """``_BlendSkinning``'s written-out backward gives autograd's gradients of the vertex-by-vertex
    formula sum_j w_vj (R_j x_v + t_j), for the joint transforms and the rest vertices (random
    weights: every joint blended into every vertex), and the body's pose and shape gradients with
    it on are those with it off."""
    from livehps.body import model

    generator = torch.Generator().manual_seed(5)
    weights = torch.rand(9, 4, generator=generator, dtype=torch.float64)
    transforms = torch.randn(3, 4, 3, 4, generator=generator, dtype=torch.float64, requires_grad=True)
    rest = torch.randn(3, 9, 3, generator=generator, dtype=torch.float64, requires_grad=True)
    upstream = torch.randn(3, 9, 3, generator=generator, dtype=torch.float64)
    skinned = model.blend_skinning(weights, transforms, rest)
    formula = torch.einsum("vj,bjac,bvc->bva", weights, transforms[..., :3], rest) + torch.einsum(
        "vj,bja->bva", weights, transforms[..., 3]
    )
    torch.testing.assert_close(skinned, formula, atol=1e-12, rtol=0)
    ours = torch.autograd.grad((skinned * upstream).sum(), [transforms, rest])
    theirs = torch.autograd.grad((formula * upstream).sum(), [transforms, rest])
    for grad, expected in zip(ours, theirs, strict=True):
        torch.testing.assert_close(grad, expected, atol=1e-12, rtol=0)
    pose = (0.3 * torch.randn(4, 24, 3, generator=generator, dtype=torch.float64)).requires_grad_()
    betas = torch.randn(4, 10, generator=generator, dtype=torch.float64, requires_grad=True)
    grads = {}
    for written_out in (True, False):
        model.SKINNING_BACKWARD = written_out
        try:
            out = body(pose, betas, vertex_ids=torch.arange(0, body.n_vertices, 3))
            grads[written_out] = torch.autograd.grad(out.vertices.sin().sum(), [pose, betas])
        finally:
            model.SKINNING_BACKWARD = True
    for grad, expected in zip(grads[True], grads[False], strict=True):
        torch.testing.assert_close(grad, expected, atol=1e-10, rtol=1e-10)


def test_a_shapes_frames_skinned_by_one_gemm_equal_the_per_frame_skinning(body):
    """Windows' betas (G, S) for G x L frames: ``shared_shape_skinning`` (each shape's frames in one
    GEMM) gives the vertices, joints and the pose, shape and translation gradients of the per-frame
    path with the betas repeated; a (1, S) shape and no translation too."""
    from livehps.body import model

    generator = torch.Generator().manual_seed(11)
    groups, length = 3, 4
    pose = (0.4 * torch.randn(groups * length, 24, 3, generator=generator, dtype=torch.float64)).requires_grad_()
    betas = torch.randn(groups, 10, generator=generator, dtype=torch.float64, requires_grad=True)
    transl = torch.randn(groups * length, 3, generator=generator, dtype=torch.float64, requires_grad=True)
    ids = torch.arange(0, body.n_vertices, 6)
    upstream = torch.randn(groups * length, len(ids), 3, generator=generator, dtype=torch.float64)
    results = {}
    for shared in (True, False):
        model.SHARED_SHAPE_SKINNING = shared
        try:
            frame_betas = betas if shared else betas.repeat_interleave(length, 0)
            out = body(pose, frame_betas, transl, vertex_ids=ids)
            loss = (out.vertices * upstream).sum() + out.joints.square().sum()
            results[shared] = (out.vertices, out.joints, *torch.autograd.grad(loss, [pose, betas, transl]))
            single = body(pose, betas[:1] if shared else betas[:1].expand(groups * length, -1))
            results[shared] += (single.vertices,)
        finally:
            model.SHARED_SHAPE_SKINNING = True
    for ours, theirs in zip(results[True], results[False], strict=True):
        torch.testing.assert_close(ours, theirs, atol=1e-12, rtol=0)
    assert results[True][3].abs().max() > 1e-3  # the shape gradient reaches the betas through the GEMM
    with pytest.raises(ValueError, match="G dividing 12"):
        body(pose, betas[:, :5].repeat(5, 1)[:5])
