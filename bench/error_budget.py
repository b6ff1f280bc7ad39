"""Where the shipped network's error is made, stage by stage, on one split (non-overlapping
32-frame windows, behind the shipped segmenter, unmirrored, frames with a human point):

- root-relative joint error (mm) of the tracker's joints, the KPO's, and the SMPL joints that the
  solver's rotations give (the pelvis at the origin, the predicted shape);
- the same solver given the ground-truth joints instead of the KPO's (an oracle for its input),
  and each joint's rotation read off the joints by swing alone (``bone_swing``, no learning);
- Ang Err (deg) of each, all frames and without the front/back flipped ones (root > 90 deg),
  per joint, and the share of the arm joints' error that is twist about their own bone.

    .venv/bin/python bench/error_budget.py runs/d4/val64/val.h5
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body.skeleton import PARENTS
from livehps.capture import load_model
from livehps.eval.metrics import geodesic_deg
from livehps.models import frames
from livehps.models.segmenter import segment_inputs
from livehps.preprocess import fill_missing_loc
from livehps.rotations import axis_angle_to_matrix
from livehps.synth.storage import SynthSplit

CHILDREN = [[c for c, p in enumerate(PARENTS) if p == j] for j in range(24)]
ARMS = (16, 17, 18, 19)  # shoulders and elbows


def kabsch(source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(..., K, 3) -> the rotation (..., 3, 3) minimising |R s - t|^2."""
    u, _, vh = torch.linalg.svd(target.transpose(-1, -2) @ source)
    fix = torch.ones_like(u[..., 0])
    fix[..., 2] = torch.where(torch.linalg.det(u @ vh) < 0, -1.0, 1.0)
    return (u * fix[..., None, :]) @ vh


def swing(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The smallest rotation (..., 3, 3) turning direction a onto b."""
    a, b = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-8), b / b.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    v, c = torch.cross(a, b, dim=-1), (a * b).sum(-1).clamp_min(-0.999)
    zero = torch.zeros_like(c)
    cross = torch.stack([zero, -v[..., 2], v[..., 1], v[..., 2], zero, -v[..., 0], -v[..., 1], v[..., 0], zero], -1)
    cross = cross.reshape(*c.shape, 3, 3)
    return torch.eye(3, dtype=a.dtype) + cross + cross @ cross / (1 + c)[..., None, None]


def bone_swing(joints: torch.Tensor, rest: torch.Tensor) -> torch.Tensor:
    """(..., 24, 3) pelvis-relative joints -> local rotations (..., 24, 3, 3): each joint turns its
    rest bone onto the observed one by the smallest rotation (Kabsch where it has several
    children, the identity at the leaves); twist about a bone is left at the parent's."""
    glob, local = [None] * 24, [None] * 24
    eye = torch.eye(3, dtype=joints.dtype).expand(*joints.shape[:-2], 3, 3)
    for joint in range(24):
        parent = eye if PARENTS[joint] < 0 else glob[PARENTS[joint]]
        children = CHILDREN[joint]
        if not children:
            rotation = parent
        elif len(children) == 1:
            bone = (parent @ (rest[children[0]] - rest[joint])[:, None])[..., 0]
            rotation = swing(bone, joints[..., children[0], :] - joints[..., joint, :]) @ parent
        else:
            source = (rest[children] - rest[joint]) @ parent.transpose(-1, -2)
            rotation = kabsch(source, joints[..., children, :] - joints[..., joint : joint + 1, :]) @ parent
        glob[joint], local[joint] = rotation, parent.transpose(-1, -2) @ rotation
    return torch.stack(local, dim=-3)


def twist_deg(pred: np.ndarray, gt: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(F, J, 3, 3) global rotations, (J, 3) rest bone directions -> (F, J) the twist angle about
    each bone of the rotation taking the ground truth to the prediction."""
    relative = np.einsum("fjba,fjbc->fjac", gt, pred)
    quat = Rotation.from_matrix(relative.reshape(-1, 3, 3)).as_quat().reshape(*relative.shape[:2], 4)
    along = np.abs(np.einsum("fjk,jk->fj", quat[..., :3], axes))
    return np.degrees(2 * np.arctan2(along, np.abs(quat[..., 3])))


@torch.no_grad()
def main() -> None:
    torch.set_num_threads(2)
    model = load_model(mirror=False)
    body, length = model.body, model.config.window
    split = SynthSplit(sys.argv[1])
    rest = body.rest_joints(torch.zeros(1, body.n_betas))[0]
    axes = np.stack([(rest[CHILDREN[j][0]] - rest[j]).numpy() if CHILDREN[j] else np.zeros(3) for j in range(24)])
    axes = axes / np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-9)
    joint_error = {"tracker joints": [], "KPO joints": []}
    solved = {name: ([], [], []) for name in ("solver on KPO joints", "solver on GT joints", "swing of KPO joints",
                                              "swing of GT joints")}  # fmt: skip
    for sequence in range(split.n_sequences):
        n_frames = split.sequence_length(sequence)
        if n_frames < length:
            continue
        keys = ("points", "loc", "valid", "poses", "joints", "betas", "n_human")
        window = split.window(sequence, 0, n_frames, keys)
        loc = fill_missing_loc(window["loc"], window["valid"])
        points, loc, _ = segment_inputs(model, window["points"], loc, window["valid"])
        starts = list(range(0, n_frames - length + 1, length))

        def cut(array: np.ndarray, starts: list[int] = starts) -> torch.Tensor:
            return torch.as_tensor(np.stack([array[s : s + length] for s in starts]), dtype=torch.float32)

        gt_joints, seen = cut(window["joints"]), np.stack([window["n_human"][s : s + length] > 0 for s in starts])
        windows = len(starts) * length
        betas = torch.as_tensor(window["betas"][0], dtype=torch.float32)[None].expand(windows, -1)
        gt = body(axis_angle_to_matrix(cut(window["poses"])).reshape(windows, 24, 3, 3), betas, torch.zeros(windows, 3))
        gt_rotations = gt.joint_rotations.reshape(len(starts), length, 24, 3, 3).double().numpy()
        gt_local = gt.joints.reshape(len(starts), length, 24, 3)
        gt_local = gt_local - gt_local[:, :, :1]
        out = model(cut(points), cut(loc), until="kpo")
        inputs = model.solver_inputs(cut(points), cut(loc))
        for name, key in (("tracker joints", "joints_tbt"), ("KPO joints", "joints_kpo")):
            joints = out[key] - out[key][:, :, :1]
            joint_error[name].append(1000 * (joints - (gt_joints - gt_joints[:, :, :1])).norm(dim=-1).mean(-1)[seen])
        gt_in_frame = frames.rotate_points(gt_joints, inputs["to_world"].transpose(1, 2))
        for name, (errors, angles, twists) in solved.items():
            joints = inputs["joints_kpo"] if "KPO" in name else gt_in_frame
            result = model.solve(joints, inputs["translation_kpo"], inputs["feature"])
            if name.startswith("swing"):
                result["rotmat"] = bone_swing(joints - joints[:, :, :1], rest)
            result = frames.outputs_to_world(result, inputs["to_world"])
            shape = result["betas"][:, None].expand(-1, length, -1).reshape(windows, -1)
            posed = body(result["rotmat"].reshape(windows, 24, 3, 3), shape, torch.zeros(windows, 3))
            joints = posed.joints.reshape(len(starts), length, 24, 3)
            errors.append(1000 * ((joints - joints[:, :, :1]) - gt_local).norm(dim=-1).mean(-1)[seen])
            rotations = posed.joint_rotations.reshape(len(starts), length, 24, 3, 3).double().numpy()
            angles.append(geodesic_deg(rotations, gt_rotations)[seen])
            twists.append(twist_deg(rotations[seen], gt_rotations[seen], axes))
    print(f"{split.path}: root-relative joint error (mm), Ang Err (deg), per joint without the flipped frames")
    for name, errors in joint_error.items():
        print(f"  {name:22s} {float(torch.cat(errors).mean()):6.1f} mm")
    for name, (errors, angles, twists) in solved.items():
        angle, twist = np.concatenate(angles), np.concatenate(twists)
        upright = angle[:, 0] <= 90
        arms = f"{angle[upright][:, ARMS].mean():.1f} deg, twist {twist[upright][:, ARMS].mean():.1f}"
        print(f"  {name:22s} {float(torch.cat(errors).mean()):6.1f} mm, Ang Err {angle.mean():5.2f} deg "
              f"({angle[upright].mean():5.2f} unflipped, {1 - upright.mean():.1%} flipped); arms {arms}")  # fmt: skip
        print("    per joint:", " ".join(f"{v:.0f}" for v in angle[upright].mean(0)))


if __name__ == "__main__":
    main()
