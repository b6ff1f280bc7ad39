"""The embedded model against anny itself (needs the dev-only `build-body` extra)."""

from dataclasses import replace

import numpy as np
import pytest
import torch

pytest.importorskip("anny")
pytestmark = pytest.mark.anny

from livehps.body import BodyModel, load_body_model_data  # noqa: E402
from livehps.body import build_open_model as builder  # noqa: E402

ONE_TO_ONE = [j for j in range(24) if j not in (22, 23)]  # the hand joints merge anny's fingers


@pytest.fixture(scope="module")
def anny_model():
    return builder.load_anny()


@pytest.fixture(scope="module")
def shapes(anny_model):
    """4 adult phenotypes not among the build's, and their T-posed meshes on our vertices."""
    phenotypes = builder.sample_phenotypes(anny_model, 4, seed=1234)
    tposed, _ = builder.tposed_smpl_frame(anny_model, phenotypes)
    vertex_ids = np.load(load_body_model_data().path)["anny_vertex_ids"]
    return phenotypes, torch.as_tensor(tposed[:, vertex_ids]), vertex_ids


def anny_posed_like(anny_model, phenotypes, ours, vertex_ids) -> torch.Tensor:
    """anny posed with our global joint rotations on top of the T-pose bake, in our frame."""
    conversion = torch.as_tensor(builder.ANNY_TO_SMPL)
    labels = list(anny_model.bone_labels)
    bone_joint = [builder.BONE_TO_JOINT.get(b, 22 if b.endswith("_l") else 23) for b in labels]
    with torch.no_grad():
        bake = builder.bake_rotations(anny_model, anny_model(phenotype_kwargs=phenotypes))
        world = conversion.T @ ours.joint_rotations[:, bone_joint] @ conversion @ bake
        posed = builder.pose_world(anny_model, phenotypes, world)
    vertices = posed["vertices"][:, vertex_ids] @ conversion.T
    pelvis = posed["heads"][:, labels.index("pelvis")] @ conversion.T
    return vertices - pelvis[:, None] + ours.joints[:, :1]


def random_pose(batch: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(0)
    pose = torch.zeros(batch, 24, 3, dtype=torch.float64)
    pose[:, ONE_TO_ONE] = 0.5 * torch.randn(batch, len(ONE_TO_ONE), 3, generator=generator, dtype=torch.float64)
    return pose


def test_lbs_matches_anny_on_exact_shapes(anny_model, shapes):
    """Skinning weights + skeleton + regressor of the default model reproduce anny's posing."""
    phenotypes, tposed, vertex_ids = shapes
    data = load_body_model_data()
    errors = []
    for i in range(len(phenotypes)):
        body = BodyModel(replace(data, v_template=tposed[i].numpy()), dtype=torch.float64)
        ours = body(random_pose(1))
        theirs = anny_posed_like(anny_model, phenotypes[i : i + 1], ours, vertex_ids)
        errors.append((theirs - ours.vertices).norm(dim=-1) * 1000)
    error_mm = torch.cat(errors)
    print(f"exact shapes: mean {error_mm.mean():.2f} mm, p99 {error_mm.quantile(0.99):.2f} mm")
    assert error_mm.mean() < 1.0


def test_default_model_matches_anny_through_betas(anny_model, body, shapes):
    """Same, with the shape reached through the 10 betas (adds the PCA residual, ~0.7 mm)."""
    phenotypes, tposed, vertex_ids = shapes
    basis = body.shapedirs.reshape(-1, body.n_betas)
    betas = torch.linalg.lstsq(basis, (tposed - body.v_template).reshape(len(tposed), -1).T).solution.T
    ours = body(random_pose(len(tposed)), betas)
    error_mm = (anny_posed_like(anny_model, phenotypes, ours, vertex_ids) - ours.vertices).norm(dim=-1) * 1000
    print(f"through betas: mean {error_mm.mean():.2f} mm, p99 {error_mm.quantile(0.99):.2f} mm")
    assert error_mm.mean() < 2.5
