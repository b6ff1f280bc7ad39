"""Build the embedded open body model (SMPL format) from the ``anny`` package.

Dev-only tool: ``anny`` is needed here and nowhere at run time.

    python -m livehps.body.build_open_model --out src/livehps/body/data/open_body_smpl.npz

Steps (each a function below):
1. sample adult Anny phenotypes (seeded);
2. pose every sample from Anny's A-pose rest into SMPL's T-pose (arms horizontal), so that zero
   pose means what it means in SMPL ("T-pose bake");
3. merge the 53 bones of Anny's ``game_engine`` rig into SMPL's 24 joints (fingers -> hand);
4. rotate into SMPL's canonical frame (Y up, face +Z) and put the pelvis at SMPL's mean pelvis;
5. decimate the mean mesh to ~6.9k vertices, snapping kept vertices to original ones so that
   skinning weights and shape offsets carry over unchanged;
6. 10-component shape PCA (betas ~ N(0, 1)), and a signed joint regressor from vertices.
Same arguments, same arrays.
"""

from __future__ import annotations

import argparse
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from livehps.body.skeleton import JOINT_NAMES, PARENTS

# anny game_engine bone -> SMPL joint index; finger bones (not listed) merge into the hand joint.
BONE_TO_JOINT: dict[str, int] = {
    "Root": 0, "pelvis": 0, "thigh_l": 1, "thigh_r": 2, "spine_01": 3, "calf_l": 4, "calf_r": 5,
    "spine_02": 6, "foot_l": 7, "foot_r": 8, "spine_03": 9, "ball_l": 10, "ball_r": 11,
    "neck_01": 12, "clavicle_l": 13, "clavicle_r": 14, "head": 15, "upperarm_l": 16,
    "upperarm_r": 17, "lowerarm_l": 18, "lowerarm_r": 19, "hand_l": 20, "hand_r": 21,
}  # fmt: skip
# bone whose head is the SMPL joint's position (the hand joint sits at the middle knuckle).
JOINT_BONE: dict[int, str] = {j: b for b, j in BONE_TO_JOINT.items() if b != "Root"} | {
    22: "middle_01_l",
    23: "middle_01_r",
}
# bones straightened to point along +-X (anny frame) in the T-pose, parents first.
BAKED_BONES = ("upperarm_l", "lowerarm_l", "hand_l", "upperarm_r", "lowerarm_r", "hand_r")
# SMPL canonical frame from anny's (Z up, face -Y): x' = x, y' = z, z' = -y.
ANNY_TO_SMPL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# SMPL's mean-shape pelvis joint position (a published fact of the SMPL template), metres.
SMPL_PELVIS = np.array([0.0, -0.2233, 0.0282])
ADULT_AGE_YEARS = (18.0, 65.0)  # morphological age range of the adult shape space
LICENCE = (
    "Derived from anny 0.6.2 (NAVER Corp.): code Apache-2.0, MakeHuman-derived assets and "
    "skinning weights CC0 1.0. This derived file: CC0 1.0."
)


def load_anny():
    """The Anny full-body model with the game_engine rig, world-orientation posing, float64."""
    import anny

    warnings.filterwarnings("ignore", category=DeprecationWarning)
    return anny.Anny(rig="game_engine", topology="anny", pose_parameterization="world-orient", skinning_method="lbs")


def sample_phenotypes(model, n: int, seed: int) -> torch.Tensor:
    """(n, P) adult phenotypes in the model's label order.

    anny's own distribution, calibrated on WHO height/weight-for-age data, with a uniform
    morphological age in ADULT_AGE_YEARS and a uniform gender mix.
    """
    from anny.shape_distribution import SimpleShapeDistribution

    torch.manual_seed(seed)  # the distribution samples from torch's global generator
    age = torch.distributions.Uniform(torch.tensor(ADULT_AGE_YEARS[0], dtype=model.dtype),
                                      torch.tensor(ADULT_AGE_YEARS[1], dtype=model.dtype))  # fmt: skip
    _, phenotypes = SimpleShapeDistribution(model, morphological_age_distribution=age).sample(n)
    return torch.stack([phenotypes[label] for label in model.phenotype_labels], dim=1)


def _minimal_rotation(source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(B, 3) unit vectors -> (B, 3, 3) smallest rotation taking source onto target."""
    import roma

    axis = torch.linalg.cross(source, target)
    sin = axis.norm(dim=-1, keepdim=True)
    cos = (source * target).sum(-1, keepdim=True)
    angle = torch.atan2(sin, cos)
    return roma.rotvec_to_rotmat(axis / sin.clamp_min(1e-12) * angle)


def bake_rotations(model, rest: dict[str, torch.Tensor]) -> torch.Tensor:
    """World rotation deltas (B, bones, 3, 3) taking anny's A-pose rest to SMPL's T-pose."""
    heads, tails = rest["rest_bone_heads"], rest["rest_bone_tails"]
    labels = list(model.bone_labels)
    parents = [int(p) for p in model.bone_parents]
    batch = heads.shape[0]
    eye = torch.eye(3, dtype=heads.dtype).expand(batch, 3, 3)
    rotations: list[torch.Tensor] = []
    for bone, label in enumerate(labels):
        parent_rotation = rotations[parents[bone]] if parents[bone] >= 0 else eye
        if label in BAKED_BONES:
            direction = (parent_rotation @ (tails[:, bone] - heads[:, bone]).unsqueeze(-1)).squeeze(-1)
            direction = direction / direction.norm(dim=-1, keepdim=True)
            target = torch.zeros_like(direction)
            target[:, 0] = 1.0 if label.endswith("_l") else -1.0
            rotations.append(_minimal_rotation(direction, target) @ parent_rotation)
        else:
            rotations.append(parent_rotation)
    return torch.stack(rotations, dim=1)


def pose_world(model, phenotypes: torch.Tensor, world_rotations: torch.Tensor) -> dict[str, torch.Tensor]:
    """Pose anny with per-bone world rotation deltas (B, bones, 3, 3) about each bone's head.

    Returns vertices (B, V, 3) and posed bone heads (B, bones, 3) in anny's frame.
    """
    rest = model(phenotype_kwargs=phenotypes)
    rest_poses = rest["rest_bone_poses"]
    batch, n_bones = world_rotations.shape[:2]
    delta = torch.eye(4, dtype=rest_poses.dtype).repeat(batch, n_bones, 1, 1)
    delta[..., :3, :3] = world_rotations @ rest_poses[..., :3, :3]
    delta[:, 0, :3, 3] = rest_poses[:, 0, :3, 3]
    posed = model(pose_parameters=delta, phenotype_kwargs=phenotypes)
    return {"vertices": posed["vertices"], "heads": posed["bone_poses"][..., :3, 3]}


def merged_weights(model) -> np.ndarray:
    """Skinning weights (V, 24): anny bone weights summed per SMPL joint."""
    labels = list(model.bone_labels)
    bone_joint = np.array([BONE_TO_JOINT.get(b, 22 if b.endswith("_l") else 23) for b in labels])
    weights = model.vertex_bone_weights.double().numpy()
    indices = model.vertex_bone_indices.long().numpy()
    merged = np.zeros((weights.shape[0], len(JOINT_NAMES)))
    np.add.at(merged, (np.arange(weights.shape[0])[:, None].repeat(weights.shape[1], 1), bone_joint[indices]), weights)
    return merged / merged.sum(1, keepdims=True)


def tposed_smpl_frame(model, phenotypes: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """T-posed vertices (B, V, 3) and SMPL joints (B, 24, 3), SMPL frame, pelvis at SMPL_PELVIS."""
    with torch.no_grad():
        rest = model(phenotype_kwargs=phenotypes)
        posed = pose_world(model, phenotypes, bake_rotations(model, rest))
    labels = list(model.bone_labels)
    joint_bones = [labels.index(JOINT_BONE[j]) for j in range(len(JOINT_NAMES))]
    vertices = posed["vertices"].numpy() @ ANNY_TO_SMPL.T
    joints = posed["heads"][:, joint_bones].numpy() @ ANNY_TO_SMPL.T
    shift = SMPL_PELVIS - joints[:, :1]
    return vertices + shift, joints + shift


def decimate(vertices: np.ndarray, faces: np.ndarray, target_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Kept original vertex ids (V',) and faces (F', 3) over them, ~target_vertices."""
    import pyfqmr
    from scipy.spatial import cKDTree

    simplifier = pyfqmr.Simplify()
    simplifier.setMesh(vertices, faces)
    simplifier.simplify_mesh(target_count=2 * target_vertices, aggressiveness=7, preserve_border=True, verbose=False)
    new_vertices, new_faces, _ = simplifier.getMesh()
    _, nearest = cKDTree(vertices).query(new_vertices)
    kept, remap = np.unique(nearest, return_inverse=True)
    faces_kept = remap[new_faces]
    valid = (
        (faces_kept[:, 0] != faces_kept[:, 1])
        & (faces_kept[:, 1] != faces_kept[:, 2])
        & (faces_kept[:, 0] != faces_kept[:, 2])
    )
    faces_kept = faces_kept[valid]
    _, first = np.unique(np.sort(faces_kept, axis=1), axis=0, return_index=True)
    return kept, faces_kept[np.sort(first)]


def shape_pca(vertices: np.ndarray, n_components: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, V, 3) -> mean (V, 3), shapedirs (V, 3, S) scaled to unit-variance betas, variance ratio (S,)."""
    n, n_vertices, _ = vertices.shape
    flat = vertices.reshape(n, -1)
    mean = flat.mean(0)
    _, singular, components = np.linalg.svd(flat - mean, full_matrices=False)
    components = components[:n_components]
    # deterministic signs: the first component makes the body taller, the others have a positive max entry
    signs = np.sign(components[np.arange(n_components), np.abs(components).argmax(1)])
    mean_height = mean.reshape(n_vertices, 3)[:, 1]
    top, bottom = mean_height.argmax(), mean_height.argmin()
    first = components[0].reshape(n_vertices, 3)[:, 1]
    signs[0] = 1.0 if first[top] - first[bottom] >= 0 else -1.0
    components = components * signs[:, None]
    std = singular[:n_components] / np.sqrt(n - 1)
    shapedirs = (components * std[:, None]).reshape(n_components, n_vertices, 3).transpose(1, 2, 0)
    ratio = singular[:n_components] ** 2 / (singular**2).sum()
    return mean.reshape(n_vertices, 3), shapedirs, ratio


def joint_regressor(
    vertices: np.ndarray, joints: np.ndarray, weights: np.ndarray, support: int = 200, ridge: float = 1e-8
) -> np.ndarray:
    """Signed regressor (24, V), rows summing to 1, fit over shapes: joints ~ regressor @ vertices.

    Each joint uses the ``support`` vertices nearest to it (mean shape) among those skinned to the
    joint or its parent; a sum-to-one constraint keeps it translation-equivariant.
    """
    n_joints = joints.shape[1]
    mean_vertices = vertices.mean(0)
    regressor = np.zeros((n_joints, vertices.shape[1]))
    for joint in range(n_joints):
        related = [joint] + ([PARENTS[joint]] if PARENTS[joint] >= 0 else [])
        candidates = np.flatnonzero(weights[:, related].sum(1) > 0.3)
        distance = np.linalg.norm(mean_vertices[candidates] - joints[:, joint].mean(0), axis=1)
        ids = candidates[np.argsort(distance)[:support]]
        design = vertices[:, ids]  # (N, s, 3)
        gram = np.einsum("nic,njc->ij", design, design)
        rhs = np.einsum("nic,nc->i", design, joints[:, joint])
        gram += ridge * np.trace(gram) / len(ids) * np.eye(len(ids))
        kkt = np.block([[gram, np.ones((len(ids), 1))], [np.ones((1, len(ids))), np.zeros((1, 1))]])
        solution = np.linalg.solve(kkt, np.concatenate([rhs, [1.0]]))
        regressor[joint, ids] = solution[:-1]
    return regressor


@dataclass
class BuildReport:
    n_vertices: int
    n_faces: int
    explained_variance: float
    heldout_shape_error_mm: float
    heldout_joint_error_mm: float


def build(out: Path, n_shapes: int = 2000, n_heldout: int = 200, seed: int = 0, n_betas: int = 10,
          target_vertices: int = 7060, batch: int = 100) -> BuildReport:  # fmt: skip
    """Write the SMPL-format ``.npz`` to ``out``; returns the build's quality figures."""
    torch.manual_seed(seed)
    model = load_anny()
    phenotypes = sample_phenotypes(model, n_shapes + n_heldout, seed)
    chunks = [tposed_smpl_frame(model, phenotypes[i : i + batch]) for i in range(0, len(phenotypes), batch)]
    vertices = np.concatenate([c[0] for c in chunks])
    joints = np.concatenate([c[1] for c in chunks])
    faces_full = model.get_triangular_faces().numpy().astype(np.int64)
    kept, faces = decimate(vertices[:n_shapes].mean(0), faces_full, target_vertices)
    vertices = vertices[:, kept]
    weights = merged_weights(model)[kept]
    train, heldout = slice(0, n_shapes), slice(n_shapes, None)
    template, shapedirs, ratio = shape_pca(vertices[train], n_betas)
    regressor = joint_regressor(vertices[train], joints[train], weights)
    # held-out quality: PCA reconstruction and joint regression
    basis = shapedirs.reshape(-1, n_betas)
    betas = np.linalg.lstsq(basis, (vertices[heldout] - template).reshape(n_heldout, -1).T, rcond=None)[0].T
    reconstructed = template + (betas @ basis.T).reshape(n_heldout, -1, 3)
    shape_error = np.linalg.norm(reconstructed - vertices[heldout], axis=-1).mean() * 1000
    joint_error = np.linalg.norm(np.einsum("jv,nvc->njc", regressor, vertices[heldout]) - joints[heldout], axis=-1)
    kintree = np.stack([np.array(PARENTS), np.arange(len(PARENTS))]).astype(np.int64)
    kintree[0, 0] = 4294967295  # SMPL's value for "no parent"
    out.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(
        v_template=template.astype(np.float32),
        shapedirs=shapedirs.astype(np.float32),
        J_regressor=regressor.astype(np.float32),
        weights=weights.astype(np.float32),
        kintree_table=kintree,
        f=faces.astype(np.int32),
        joints_template=joints[train].mean(0).astype(np.float32),
        anny_vertex_ids=kept.astype(np.int32),
        explained_variance=ratio.astype(np.float32),
        joint_names=np.array(JOINT_NAMES),
        source=np.array(f"anny 0.6.2 game_engine rig, {n_shapes} adult shapes, seed {seed}, T-pose baked"),
        licence=np.array(LICENCE),
        builder=np.array("livehps.body.build_open_model v1"),
    )
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(out)
    return BuildReport(len(kept), len(faces), float(ratio.sum()), float(shape_error), float(joint_error.mean() * 1000))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "data" / "open_body_smpl.npz")
    parser.add_argument("--shapes", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    report = build(args.out, n_shapes=args.shapes, seed=args.seed)
    print(f"wrote {args.out}: {report}")


if __name__ == "__main__":
    main()
