"""Where the shipped network's error is made, stage by stage, on one split (non-overlapping
32-frame windows, behind the shipped segmenter, unmirrored, frames with a human point):

- root-relative joint error (mm) of the tracker's joints, the KPO's, and the SMPL joints that the
  solver's rotations give (the pelvis at the origin, the predicted shape);
- the same solver given the ground-truth joints instead of the KPO's (an oracle for its input),
  and the rotations that the BVH importer's IK reads off the joints (no learning:
  ``retarget.local_rotations_from_positions``, twists from the knees' and elbows' bend);
- Ang Err (deg) of each, all frames and without the front/back flipped ones (root > 90 deg),
  per joint, and the share of the arm joints' error that is twist about their own bone.

``--solver PATH``: also the solver of that checkpoint on the same joints and frame feature (with
``--zero-feature``, a feature of zeros: ``scripts/solver_pretrain.py``'s solver, trained on
body-model samples alone, never saw one).

    .venv/bin/python bench/error_budget.py runs/d4/val64/val.h5 [--solver PATH [--zero-feature]]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body.skeleton import children
from livehps.capture import load_model
from livehps.eval.metrics import geodesic_deg
from livehps.models import frames
from livehps.models.checkpoint import model_from_checkpoint
from livehps.models.segmenter import segment_inputs
from livehps.motion.limits import swing_twist_deg
from livehps.motion.retarget import local_rotations_from_positions
from livehps.preprocess import fill_missing_loc
from livehps.rotations import axis_angle_to_matrix
from livehps.synth.storage import SynthSplit

ARMS = (16, 17, 18, 19)  # shoulders and elbows (their one child: the elbow, the wrist)


def arm_twist_deg(pred: np.ndarray, gt: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(F, 24, 3, 3) global rotations -> (F, len(ARMS)) |twist| about each arm bone's rest direction
    of the rotation taking the ground truth to the prediction (``limits.swing_twist_deg``)."""
    relative = np.einsum("fjba,fjbc->fjac", gt[:, ARMS], pred[:, ARMS])
    twists = []
    for column, joint in enumerate(ARMS):
        bone = rest[children(joint)[0]] - rest[joint]
        rotvecs = Rotation.from_matrix(relative[:, column]).as_rotvec()
        twists.append(np.abs(swing_twist_deg(rotvecs, bone / np.linalg.norm(bone))[1]))
    return np.stack(twists, axis=1)


@torch.no_grad()
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("split", type=Path)
    parser.add_argument("--solver", type=Path, help="also this checkpoint's solver")
    parser.add_argument("--zero-feature", action="store_true", help="--solver reads a frame feature of zeros")
    args = parser.parse_args()
    torch.set_num_threads(2)
    model = load_model(mirror=False)
    body, length = model.body, model.config.window
    other = model_from_checkpoint(args.solver, body).eval() if args.solver else None
    split = SynthSplit(args.split)
    rest = body.rest_joints(torch.zeros(1, body.n_betas))[0].double().numpy()
    joint_error = {"tracker joints": [], "KPO joints": []}
    names = ["solver on KPO joints", "solver on GT joints", "IK of KPO joints", "IK of GT joints"]
    if other is not None:
        names += ["--solver on KPO joints", "--solver on GT joints"]
    solved = {name: ([], [], []) for name in names}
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
            solver, feature = (other, inputs["feature"]) if name.startswith("--") else (model, inputs["feature"])
            if name.startswith("--") and args.zero_feature:
                feature = torch.zeros_like(feature)
            result = frames.outputs_to_world(
                solver.solve(joints, inputs["translation_kpo"], feature), inputs["to_world"]
            )
            if name.startswith("IK"):  # the BVH importer's, from the joints in the world
                world = (out["joints_kpo"] if "KPO" in name else gt_joints).reshape(windows, 24, 3).double().numpy()
                local = local_rotations_from_positions({joint: world[:, joint] for joint in range(24)}, rest)
                result["rotmat"] = torch.as_tensor(local, dtype=torch.float32).view(len(starts), length, 24, 3, 3)
            shape = result["betas"][:, None].expand(-1, length, -1).reshape(windows, -1)
            posed = body(result["rotmat"].reshape(windows, 24, 3, 3), shape, torch.zeros(windows, 3))
            joints = posed.joints.reshape(len(starts), length, 24, 3)
            errors.append(1000 * ((joints - joints[:, :, :1]) - gt_local).norm(dim=-1).mean(-1)[seen])
            rotations = posed.joint_rotations.reshape(len(starts), length, 24, 3, 3).double().numpy()
            angles.append(geodesic_deg(rotations, gt_rotations)[seen])
            twists.append(arm_twist_deg(rotations[seen], gt_rotations[seen], rest))
    print(f"{split.path}: root-relative joint error (mm), Ang Err (deg), per joint without the flipped frames")
    for name, errors in joint_error.items():
        print(f"  {name:22s} {float(torch.cat(errors).mean()):6.1f} mm")
    for name, (errors, angles, twists) in solved.items():
        angle, twist = np.concatenate(angles), np.concatenate(twists)
        upright = angle[:, 0] <= 90
        arms = f"{angle[upright][:, ARMS].mean():.1f} deg, twist {twist[upright].mean():.1f}"
        print(f"  {name:22s} {float(torch.cat(errors).mean()):6.1f} mm, Ang Err {angle.mean():5.2f} deg "
              f"({angle[upright].mean():5.2f} unflipped, {1 - upright.mean():.1%} flipped); arms {arms}")  # fmt: skip
        print("    per joint:", " ".join(f"{v:.0f}" for v in angle[upright].mean(0)))


if __name__ == "__main__":
    main()
