"""Import every CMU clip of ``../shared/mocap/cmu`` (three rigs, auto-detected name tables) onto
the default body at 10 Hz, and measure how faithful each import is.

Per clip: the angle between every mapped source bone (FK of the BVH) and the same SMPL bone of
the imported clip (median and 99th percentile over frames and bones, degrees), the share of
joint-frames outside the joint limits (``motion/limits.py``; per joint for the worst), foot
skating. Clips go to ``OUT/<subject>_<trial>.npz`` with CMU's terms and attribution. Subject 01
is not in the folder and is never read (reserved for evaluation).

    .venv/bin/python scripts/import_cmu.py [--cmu ../shared/mocap/cmu] [--out runs/cmu] [--fps 10]
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from livehps.body import BodyModel, posed
from livehps.body.skeleton import JOINT_NAMES
from livehps.motion.bvh import detect_mapping, import_bvh, load_mapping, parse_bvh, source_motion
from livehps.motion.clip import save_clip
from livehps.motion.limits import LIMITS_DEG, excess_deg
from livehps.motion.quality import measure
from livehps.motion.retarget import (
    IMPORT_OPTIONS,
    LATEST_IMPORT,
    MAIN_CHILD,
    calibrate_feet,
    driven_joints,
    foot_contacts,
    heel_above_toes,
    posed_heights,
    sole_heights,
)

LICENCE = ("CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), free for research and commercial use, "
           "not to be resold; created with funding from NSF EIA-0196217")  # fmt: skip


def bone_errors(source, index: dict[str, int], clip, body: BodyModel, mapping: dict[int, str], step: int) -> np.ndarray:
    """(T, B) angle (deg) between each mapped source bone and the imported clip's SMPL bone: the
    limbs bone by bone, the spine from pelvis to neck (its vertebrae follow SMPL's curvature)."""
    driven = set(driven_joints(source, mapping))
    positions = source.positions()[::step][: clip.n_frames]
    joints = posed(body, clip.poses, np.zeros((clip.n_frames, 10)), clip.trans)["joints"]
    angles = []
    # the spine as one segment; the feet are calibrated to SMPL's neutral foot (retarget.calibrate_feet),
    # not copied: a rig's toe joint sits anywhere on its foot (their calibration is reported apart)
    bones = [(0, 12)] + [(j, c) for j, c in MAIN_CHILD.items() if j not in (0, 3, 6, 9, 7, 8)]
    for joint, child in bones:
        if joint not in driven or child not in driven:  # e.g. collars sitting on the chest: no bone
            continue
        source_bone = positions[:, index[mapping[child]]] - positions[:, index[mapping[joint]]]
        smpl_bone = joints[:, child] - joints[:, joint]
        if np.linalg.norm(source_bone, axis=-1).min() < 1e-4:
            continue  # a zero-length source bone (LowerBack, Neck): carried by the next one
        cos = (
            (source_bone * smpl_bone).sum(-1)
            / np.linalg.norm(source_bone, axis=-1)
            / np.linalg.norm(smpl_bone, axis=-1)
        )
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.stack(angles, 1)


# The hinges whose two bones the bone check measures: joint -> (the parent bone's start, the child
# bone's end). Inside the table a hinge bends its two bones by at most ``table_bend_deg``, so a
# source bent further by e degrees forces one of the two bones e / 2 off its source in any import
# that keeps every rotation inside the table.
HINGES = {18: (16, 20), 19: (17, 21), 4: (1, 7), 5: (2, 8)}  # elbows, knees


def table_bend_deg(body: BodyModel, joint: int, start: int, end: int, step_deg: float = 1.0) -> float:
    """The largest angle between a hinge's two bones (the SMPL rest bones, the child one turned by the
    joint's rotation) over the joint's Euler box in ``LIMITS_DEG``, on a ``step_deg`` grid."""
    from scipy.spatial.transform import Rotation

    rest = body.J_template.double().numpy()
    upper, lower = rest[joint] - rest[start], rest[end] - rest[joint]
    axes = [np.arange(low, high + step_deg / 2, step_deg) for low, high in LIMITS_DEG[joint]]
    angles = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    turned = Rotation.from_euler("XYZ", angles, degrees=True).apply(lower)
    cos = turned @ upper / np.linalg.norm(turned, axis=-1) / np.linalg.norm(upper)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max())


def forced_bone_error(source, index: dict[str, int], mapping: dict[int, str], step: int, n_frames: int,
                      most: dict[int, float]) -> np.ndarray:  # fmt: skip
    """(T, hinges) the bone error (deg) that the joint limits force on any import: half of what the
    source's elbow or knee bends past ``most`` (``table_bend_deg`` per hinge); 0 where it does not,
    or where the rig lacks one of the bones."""
    positions = source.positions()[::step][:n_frames]
    forced = np.zeros((len(positions), len(HINGES)))
    for column, (joint, (start, end)) in enumerate(HINGES.items()):
        if not all(j in mapping for j in (start, joint, end)):
            continue
        upper = positions[:, index[mapping[joint]]] - positions[:, index[mapping[start]]]
        lower = positions[:, index[mapping[end]]] - positions[:, index[mapping[joint]]]
        cos = (upper * lower).sum(-1) / np.linalg.norm(upper, axis=-1) / np.linalg.norm(lower, axis=-1)
        bend = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        forced[:, column] = np.maximum(bend - most[joint], 0.0) / 2
    return forced


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", type=Path, default=Path("../shared/mocap/cmu"))
    parser.add_argument("--out", type=Path, default=Path("runs/cmu"))
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--import-version", type=int, default=LATEST_IMPORT, help="retarget.IMPORT_OPTIONS")
    args = parser.parse_args()
    body = BodyModel()
    args.out.mkdir(parents=True, exist_ok=True)
    rows, per_joint = [], defaultdict(list)
    most_bend = {joint: table_bend_deg(body, joint, *bones) for joint, bones in HINGES.items()}
    print("largest bend inside the table: " + ", ".join(f"{JOINT_NAMES[j]} {v:.1f} deg" for j, v in most_bend.items()))
    described = {row["file"]: row["description"] for row in csv.DictReader((args.cmu / "clips.csv").open())}
    for path in sorted(args.cmu.glob("*/*.bvh")):
        if path.parent.name == "01":
            raise SystemExit("subject 01 is reserved for evaluation: remove it from the training folder")
        names = [joint.name for joint in parse_bvh(path)[0]]
        rig = detect_mapping(names)
        mapping = {j: n for j, n in load_mapping(rig).items() if n in names}
        source_fps = 1.0 / parse_bvh(path)[2]
        step = max(1, round(source_fps / args.fps))
        report: dict = {}
        clip = import_bvh(path, body, rig, fps=args.fps, import_version=args.import_version, report=report)
        clip.licence, clip.source = LICENCE, f"CMU {path.stem} ({described.get(f'{path.parent.name}/{path.name}', '')})"
        save_clip(clip, args.out / f"{path.stem}.npz")
        source, index = source_motion(path)
        errors = bone_errors(source, index, clip, body, mapping, step)
        forced = forced_bone_error(source, index, mapping, step, clip.n_frames, most_bend)
        positions = source.positions()
        points = {j: positions[:, index[mapping[j]]] for j in driven_joints(source, mapping)}
        reference = IMPORT_OPTIONS[args.import_version].foot_reference
        _, corrections = calibrate_feet(points, body.J_template.double().numpy(), source.fps, reference=reference)
        excess = excess_deg(clip.poses)
        outside = excess > 0.0
        for joint in range(1, 24):
            per_joint[(rig, JOINT_NAMES[joint])].append(outside[:, joint])
        quality = measure(clip, body)
        posed = posed_heights(clip, body)
        soles, speed, lowest = sole_heights(clip, body, posed=posed)
        contact = foot_contacts(soles, speed)
        at_contact = np.abs(soles[contact]) if contact.any() else np.zeros(1)
        heels = heel_above_toes(posed[0], body)
        heel_at_contact = [1000 * heels[contact[:, side], side] for side in range(2)]
        rows.append({"clip": path.stem, "rig": rig, "frames": clip.n_frames,
                     "bone_median_deg": float(np.median(errors)), "bone_p99_deg": float(np.percentile(errors, 99)),
                     "bone_max_deg": float(errors.max()), "bone_over_5_deg": float((errors > 5.0).mean()),
                     "forced_over_5_deg_frames": int((forced > 5.0).any(-1).sum()),
                     "forced_max_deg": float(forced.max()),
                     "twisted_joint_frames": report.get("twisted", 0), "clamped_joint_frames": report.get("clamped", 0),
                     "clamped_max_deg": report.get("clamped_max_deg", 0.0),
                     "limit_violations": float(outside.mean()), "outside_joint_frames": int(outside.sum()),
                     "outside_by_30_deg": int((excess > 30.0).sum()), "foot_skating": quality.foot_skating,
                     "heel_above_toes_mm": np.concatenate(heel_at_contact).tolist(),
                     "foot_calibration_deg": float(np.mean([abs(v) for v in corrections.values()] or [0.0])),
                     "contact_sole_p95_mm": 1000 * float(np.percentile(at_contact, 95)),
                     "contact_within_3cm": float((at_contact <= 0.03).mean()),
                     "lowest_grounding_float_mm": 1000 * float(np.median(soles[contact]) - lowest.min())
                     if contact.any() else 0.0})  # fmt: skip
        row = rows[-1]
        print(f"{path.stem:8s} {rig:11s} {clip.n_frames:5d} frames  bones {row['bone_median_deg']:.2f} / "
              f"{row['bone_p99_deg']:.2f} (max {row['bone_max_deg']:.1f}) deg  outside limits "
              f"{100 * row['limit_violations']:.1f} %  twisted {row['twisted_joint_frames']} clamped "
              f"{row['clamped_joint_frames']} (max {row['clamped_max_deg']:.0f} deg)  feet at contact "
              f"p95 {row['contact_sole_p95_mm']:.0f} mm (lowest vertex: +{row['lowest_grounding_float_mm']:.0f})",
              flush=True)  # fmt: skip
    print("\n| rig | clips | frames (10 Hz) | bone angle median / p99 (deg, feet apart) | foot calibration (deg, "
          "median) | joint-frames outside limits | worst joints |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for rig in sorted({row["rig"] for row in rows}):
        mine = [row for row in rows if row["rig"] == rig]
        frames = sum(row["frames"] for row in mine)
        weights = np.array([row["frames"] for row in mine], dtype=float)
        worst = sorted(((float(np.concatenate(v).mean()), name) for (r, name), v in per_joint.items() if r == rig),
                       reverse=True)[:3]  # fmt: skip
        median = np.average([r["bone_median_deg"] for r in mine], weights=weights)
        print(f"| {rig} | {len(mine)} | {frames:,} | {median:.2f}"
              f" / {max(r['bone_p99_deg'] for r in mine):.2f} | "
              f"{np.median([r['foot_calibration_deg'] for r in mine]):.1f} | "
              f"{100 * np.average([r['limit_violations'] for r in mine], weights=weights):.1f} % | "
              + ", ".join(f"{name} {100 * share:.0f} %" for share, name in worst) + " |")  # fmt: skip
    subjects = defaultdict(list)
    for row in rows:
        subjects[row["clip"].split("_")[0]].append(row)
    print("joint-frames outside the limits per subject: " + ", ".join(
        f"{subject} {100 * np.average([r['limit_violations'] for r in mine], weights=[r['frames'] for r in mine]):.1f} %"  # noqa: E501
        for subject, mine in sorted(subjects.items())))  # fmt: skip
    print("joint-frames outside the limits (of 23 joints) / more than 30 degrees outside: " + ", ".join(
        f"{subject} {sum(r['outside_joint_frames'] for r in mine):,} / {sum(r['outside_by_30_deg'] for r in mine)}"
        for subject, mine in sorted(subjects.items())))  # fmt: skip
    print("heel above the toes (lowest vertices) where the foot stands, median mm: " + ", ".join(
        f"{subject} {np.median(sum((r['heel_above_toes_mm'] for r in mine), [])):.1f}"
        for subject, mine in sorted(subjects.items()) if any(r["heel_above_toes_mm"] for r in mine)))  # fmt: skip
    print(f"limits (import version {args.import_version}): twisted about the bone / clamped joint-frames (max "
          "degrees clamped), bone errors over 5 deg (share of bone-frames; max deg) per subject: " + ", ".join(
        f"{subject} {sum(r['twisted_joint_frames'] for r in mine):,} / "
        f"{sum(r['clamped_joint_frames'] for r in mine):,} ({max(r['clamped_max_deg'] for r in mine):.0f}); "
        f"{100 * np.average([r['bone_over_5_deg'] for r in mine], weights=[r['frames'] for r in mine]):.2f} % "
        f"({max(r['bone_max_deg'] for r in mine):.1f})"
        for subject, mine in sorted(subjects.items())))  # fmt: skip
    forced = [row for row in rows if row["forced_over_5_deg_frames"]]
    print("frames where the table forces a bone more than 5 deg off on any import (an elbow or knee bent more "
          "than 10 deg past the table's largest bend): " + (", ".join(
        f"{row['clip']} {row['forced_over_5_deg_frames']} ({row['forced_max_deg']:.1f} deg)" for row in forced)
          or "none"))  # fmt: skip
    contact = np.array([row["contact_within_3cm"] for row in rows])
    floats = np.array([row["lowest_grounding_float_mm"] for row in rows])
    print(f"\nfeet at contact within 3 cm of the floor: {100 * contact.mean():.1f} % of contact foot-frames on "
          f"average (worst clip {100 * contact.min():.1f} %); grounding on the lowest vertex instead would float "
          f"the feet by median {np.median(floats):.0f} mm, max {floats.max():.0f} mm")  # fmt: skip
    (args.out / "import_report.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
