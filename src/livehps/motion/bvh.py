"""BVH importer: any skeleton through a joint-name mapping table (CMU cgspeed and Mixamo built in).

Euler orders come from each joint's CHANNELS line; BVH files are taken as Y up (as CMU and
Mixamo export) and turned into the Z-up world. Units are detected from the rest skeleton's height
(metres, centimetres, inches, or CMU's 1/0.45-inch units); ``scale`` overrides.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.body.skeleton import JOINT_NAMES
from livehps.motion.clip import MotionClip, MotionFileError
from livehps.motion.retarget import IMPORT_OPTIONS, LATEST_IMPORT, Y_UP_TO_Z_UP, SourceMotion, retarget

CMU_MAPPING = {0: "Hips", 1: "LeftUpLeg", 2: "RightUpLeg", 3: "LowerBack", 4: "LeftLeg", 5: "RightLeg",
               6: "Spine", 7: "LeftFoot", 8: "RightFoot", 9: "Spine1", 10: "LeftToeBase", 11: "RightToeBase",
               12: "Neck", 13: "LeftShoulder", 14: "RightShoulder", 15: "Head", 16: "LeftArm", 17: "RightArm",
               18: "LeftForeArm", 19: "RightForeArm", 20: "LeftHand", 21: "RightHand"}  # fmt: skip
MIXAMO_MAPPING = {0: "Hips", 1: "LeftUpLeg", 2: "RightUpLeg", 3: "Spine", 4: "LeftLeg", 5: "RightLeg",
                  6: "Spine1", 7: "LeftFoot", 8: "RightFoot", 9: "Spine2", 10: "LeftToeBase", 11: "RightToeBase",
                  12: "Neck", 13: "LeftShoulder", 14: "RightShoulder", 15: "Head", 16: "LeftArm", 17: "RightArm",
                  18: "LeftForeArm", 19: "RightForeArm", 20: "LeftHand", 21: "RightHand"}  # fmt: skip
SMPL_MAPPING = dict(enumerate(JOINT_NAMES))  # our own BVH export (livehps capture)
# CMU takes re-exported on Reallusion Character Creator's "Motion Dummy" rig (iClone), centimetres
ICLONE_MAPPING = {0: "CC_Base_Hip", 1: "CC_Base_L_Thigh", 2: "CC_Base_R_Thigh", 3: "CC_Base_Waist",
                  4: "CC_Base_L_Calf", 5: "CC_Base_R_Calf", 6: "CC_Base_Spine01", 7: "CC_Base_L_Foot",
                  8: "CC_Base_R_Foot", 9: "CC_Base_Spine02", 10: "CC_Base_L_ToeBase", 11: "CC_Base_R_ToeBase",
                  12: "CC_Base_NeckTwist01", 13: "CC_Base_L_Clavicle", 14: "CC_Base_R_Clavicle", 15: "CC_Base_Head",
                  16: "CC_Base_L_Upperarm", 17: "CC_Base_R_Upperarm", 18: "CC_Base_L_Forearm",
                  19: "CC_Base_R_Forearm", 20: "CC_Base_L_Hand", 21: "CC_Base_R_Hand"}  # fmt: skip
# cgspeed's 3dsMax-friendly CMU release: the ASF skeleton renamed (lfemur -> LeftHip, ...), ASF units
CMU_3DSMAX_MAPPING = {0: "Hips", 1: "LeftHip", 2: "RightHip", 3: "lowerback", 4: "LeftKnee", 5: "RightKnee",
                      6: "Chest", 7: "LeftAnkle", 8: "RightAnkle", 9: "Chest2", 10: "LeftToe", 11: "RightToe",
                      12: "lowerneck", 13: "LeftCollar", 14: "RightCollar", 15: "Head", 16: "LeftShoulder",
                      17: "RightShoulder", 18: "LeftElbow", 19: "RightElbow", 20: "LeftWrist",
                      21: "RightWrist"}  # fmt: skip
# cgspeed's DAZ/Poser-friendly CMU release (no toes, two spine joints)
CMU_DAZ_MAPPING = {0: "hip", 1: "lThigh", 2: "rThigh", 3: "abdomen", 4: "lShin", 5: "rShin", 6: "chest",
                   7: "lFoot", 8: "rFoot", 12: "neck", 13: "lCollar", 14: "rCollar", 15: "head", 16: "lShldr",
                   17: "rShldr", 18: "lForeArm", 19: "rForeArm", 20: "lHand", 21: "rHand"}  # fmt: skip
MAPPINGS = {"cmu": CMU_MAPPING, "mixamo": MIXAMO_MAPPING, "smpl": SMPL_MAPPING, "iclone": ICLONE_MAPPING,
            "cmu-3dsmax": CMU_3DSMAX_MAPPING, "cmu-daz": CMU_DAZ_MAPPING}  # fmt: skip
REQUIRED = (0, 1, 2, 4, 5, 7, 8, 12)  # SMPL joints a mapping must name (pelvis, legs, neck)
CHANNEL_NAMES = ("xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation")


@dataclass
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)


def _strip_prefix(name: str) -> str:
    return name.split(":")[-1]  # "mixamorig:Hips" -> "Hips"


def parse_bvh(path: Path) -> tuple[list[BvhJoint], np.ndarray, float]:
    """Joints (with End Sites as channel-less joints), motion (T, C) and frame time (s)."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise MotionFileError(f"{path}: cannot read BVH ({error})") from error
    joints: list[BvhJoint] = []
    stack: list[int] = []
    line_no = 0

    def fail(message: str):
        raise MotionFileError(f"{path}:{line_no + 1}: {message}")

    while line_no < len(lines):
        tokens = lines[line_no].split()
        if not tokens:
            line_no += 1
            continue
        key = tokens[0].upper()
        if key in ("JOINT", "END", "OFFSET", "CHANNELS") and not joints:
            fail(f"{tokens[0]} before ROOT")
        if key in ("ROOT", "JOINT"):
            if len(tokens) < 2:
                fail(f"{key} without a name")
            joints.append(BvhJoint(_strip_prefix(tokens[1]), stack[-1] if stack else -1, np.zeros(3)))
        elif key == "END":
            joints.append(BvhJoint(f"{joints[stack[-1]].name}_end", stack[-1], np.zeros(3)))
        elif key == "{":
            stack.append(len(joints) - 1)
        elif key == "}":
            if not stack:
                fail("unbalanced '}'")
            stack.pop()
        elif key in ("OFFSET", "CHANNELS") and not stack:
            fail(f"{tokens[0]} outside a joint's braces")
        elif key == "OFFSET":
            try:
                joints[stack[-1]].offset = np.array([float(v) for v in tokens[1:4]])
            except (ValueError, IndexError):
                fail("OFFSET needs 3 numbers")
        elif key == "CHANNELS":
            try:
                count = int(tokens[1])
            except (ValueError, IndexError):
                fail("CHANNELS needs a count")
            joints[stack[-1]].channels = [c.lower() for c in tokens[2 : 2 + count]]
            if len(joints[stack[-1]].channels) != count or len(tokens) - 2 != count:
                fail(f"CHANNELS announces {count} channels, lists {len(tokens) - 2}")
            unknown = [c for c in joints[stack[-1]].channels if c not in CHANNEL_NAMES]
            if unknown:
                fail(f"unknown channel {unknown[0]!r} (known: {', '.join(CHANNEL_NAMES)})")
        elif key == "MOTION":
            break
        line_no += 1
    if stack:
        fail("the HIERARCHY ends inside a joint (truncated file?)")
    if not joints:
        raise MotionFileError(f"{path}: no HIERARCHY found")
    header = {}
    line_no += 1
    for _ in range(2):
        if line_no >= len(lines):
            fail("MOTION section truncated before 'Frames:' / 'Frame Time:'")
        name, _, value = lines[line_no].partition(":")
        header[name.strip().lower()] = value.strip()
        line_no += 1
    try:
        n_frames, frame_time = int(header["frames"]), float(header["frame time"])
    except (KeyError, ValueError):
        fail("expected 'Frames: N' and 'Frame Time: S'")
    if n_frames <= 0:
        raise MotionFileError(f"{path}: 'Frames: {n_frames}': a clip needs at least one frame")
    if not (np.isfinite(frame_time) and 1e-4 <= frame_time <= 10.0):
        raise MotionFileError(f"{path}: 'Frame Time: {frame_time:g}' s is not a frame period (0.0001-10 s)")
    if not any(np.linalg.norm(joint.offset) > 0 for joint in joints):
        raise MotionFileError(f"{path}: every OFFSET is zero: the skeleton has no size")
    n_channels = sum(len(j.channels) for j in joints)
    rows = [line.split() for line in lines[line_no:] if line.strip()]
    if len(rows) < n_frames:
        raise MotionFileError(f"{path}: header says {n_frames} frames, file has {len(rows)} (truncated?)")
    motion = np.zeros((n_frames, n_channels))
    for frame, row in enumerate(rows[:n_frames]):
        if len(row) != n_channels:
            raise MotionFileError(
                f"{path}:{line_no + frame + 1}: frame {frame} has {len(row)} values, expected {n_channels}"
            )
        try:
            motion[frame] = [float(v) for v in row]
        except ValueError as error:
            raise MotionFileError(f"{path}:{line_no + frame + 1}: frame {frame}: {error}") from error
    bad = ~np.isfinite(motion).all(1)
    if bad.any():
        raise MotionFileError(f"{path}: frame {int(np.flatnonzero(bad)[0])} holds non-finite values")
    return joints, motion, frame_time


def detect_scale(height: float) -> float:
    """Metres per file unit from the rest skeleton's height (head to feet)."""
    for scale in (1.0, 0.01, 0.0254):  # metres, centimetres, inches
        if 1.0 <= height * scale <= 2.3:
            return scale
    if 1.0 <= height * 0.0254 / 0.45 <= 2.3:  # CMU cgspeed: inches scaled by 0.45
        return 0.0254 / 0.45
    return 1.7 / height  # unknown unit: assume a 1.7 m tall skeleton


def source_motion(path: Path, scale: float | None = None) -> tuple[SourceMotion, dict[str, int]]:
    joints, motion, frame_time = parse_bvh(path)
    n_frames = motion.shape[0]
    parents = [j.parent for j in joints]
    rest = np.zeros((len(joints), 3))
    for index, joint in enumerate(joints):
        rest[index] = joint.offset + (rest[joint.parent] if joint.parent >= 0 else 0.0)
    scale = scale or detect_scale(float(np.ptp(rest[:, 1])))
    local = np.tile(np.eye(3), (n_frames, len(joints), 1, 1))
    root_positions = np.zeros((n_frames, 3))
    column = 0
    for index, joint in enumerate(joints):
        rotation_channels = [c for c in joint.channels if c.endswith("rotation")]
        for c_index, channel in enumerate(joint.channels):
            if channel.endswith("position") and index == 0:
                root_positions[:, "xyz".index(channel[0])] = motion[:, column + c_index]
        if rotation_channels:
            order = "".join(c[0].upper() for c in rotation_channels)  # intrinsic, as written
            angles = np.stack([motion[:, column + joint.channels.index(c)] for c in rotation_channels], 1)
            local[:, index] = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        column += len(joint.channels)
    if not any(c.endswith("position") for c in joints[0].channels):
        root_positions[:] = rest[0]
    world = np.zeros_like(local)
    for index, parent in enumerate(parents):
        world[:, index] = local[:, index] if parent < 0 else world[:, parent] @ local[:, index]
    source = SourceMotion(
        names=[j.name for j in joints],
        parents=parents,
        rest_positions=(rest * scale) @ Y_UP_TO_Z_UP.T,
        rotations=Y_UP_TO_Z_UP @ world @ Y_UP_TO_Z_UP.T,
        root_positions=(root_positions * scale) @ Y_UP_TO_Z_UP.T,
        fps=1.0 / frame_time,
    )
    return source, {j.name: i for i, j in enumerate(joints)}


def detect_mapping(names: list[str]) -> str:
    """The built-in table that names the most of the file's joints (ties: the first listed), which
    must cover every joint of ``REQUIRED``; ``MotionFileError`` when none does."""
    present = {_strip_prefix(name) for name in names}
    covered = {key: sum(name in present for name in table.values()) for key, table in MAPPINGS.items()
               if all(table.get(j) in present for j in REQUIRED)}  # fmt: skip
    if not covered:
        raise MotionFileError(f"no built-in joint-name table fits this skeleton ({sorted(present)[:12]}...); "
                              "give --mapping FILE.yaml (SMPL joint -> BVH joint name)")  # fmt: skip
    return max(covered, key=covered.get)


def import_bvh(path: str | os.PathLike, body: BodyModel, mapping: str | dict[int, str] = "auto",
               scale: float | None = None, fps: float | None = None,
               method: str = "positions", import_version: int = LATEST_IMPORT, report: dict | None = None,
               ) -> MotionClip:  # fmt: skip
    """A BVH clip retargeted onto ``body``; ``mapping``: 'auto' (the built-in table that fits the
    file's joint names), a built-in name ('cmu', 'mixamo', 'iclone', ...), a YAML path, or
    {SMPL joint: BVH name}. ``fps``: keep every k-th frame for about that rate (before the
    retargeting, which costs per frame). ``import_version``: the position solver's choices of
    that version (``retarget.IMPORT_OPTIONS``; 4 made the shipped model's training motion).
    ``report``, where given, receives what the joint limits changed (``retarget.into_limits``)."""
    if import_version not in IMPORT_OPTIONS:
        raise MotionFileError(f"unknown import version {import_version}: one of {sorted(IMPORT_OPTIONS)}")
    path = Path(path)
    source, index = source_motion(path, scale)
    if fps is not None and fps < source.fps:
        step = max(1, round(source.fps / fps))
        source = replace(source, rotations=source.rotations[::step], root_positions=source.root_positions[::step],
                         fps=source.fps / step)  # fmt: skip
    if mapping == "auto":
        try:
            mapping = detect_mapping(source.names)
        except MotionFileError as error:
            raise MotionFileError(f"{path}: {error}") from None
    table = load_mapping(mapping) if isinstance(mapping, str) else dict(mapping)
    unknown = sorted(name for name in table.values() if name not in index)
    missing_required = [j for j in REQUIRED if j not in table or table[j] not in index]
    if missing_required:
        raise MotionFileError(
            f"{path}: joint name(s) {unknown} not in the file; known joints: {sorted(index)}"
            if unknown
            else f"{path}: the mapping must name SMPL joints {list(REQUIRED)}"
        )
    table = {j: name for j, name in table.items() if name in index}
    try:
        # real captures: one crouching frame or a glitch below the feet must not float the whole clip
        return retarget(
            source,
            table,
            body,
            path.stem,
            f"BVH ({path.name})",
            "as the BVH file's licence",
            method,
            grounding="contacts",
            options=IMPORT_OPTIONS[import_version],
            report=report,
        )
    except ValueError as error:
        raise MotionFileError(f"{path}: {error}") from error


def load_mapping(name_or_path: str) -> dict[int, str]:
    """A built-in name table (``cmu``, ``mixamo``, ``smpl``) or a YAML file mapping SMPL joint
    names or indices to the file's joint names (``pelvis: Hips``, ``left_hip: LeftUpLeg``, ...)."""
    if name_or_path in MAPPINGS:
        return dict(MAPPINGS[name_or_path])
    path = Path(name_or_path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise MotionFileError(f"unknown mapping {name_or_path!r}: use one of {sorted(MAPPINGS)} or a YAML file "
                              "of SMPL joint -> BVH joint names")  # fmt: skip
    import yaml

    try:
        entries = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise MotionFileError(f"{path}: cannot read the mapping ({error})") from error
    if not isinstance(entries, dict):
        raise MotionFileError(f"{path}: a mapping is a YAML dictionary of SMPL joint -> BVH joint name")
    table = {}
    for key, value in entries.items():
        joint = JOINT_NAMES.index(key) if key in JOINT_NAMES else key
        if not isinstance(joint, int) or not 0 <= joint < len(JOINT_NAMES):
            raise MotionFileError(f"{path}: {key!r} is not an SMPL joint (names: {list(JOINT_NAMES)}, or 0-23)")
        table[joint] = str(value)
    return table
