"""Rest-pose-aware retargeting of any skeleton's motion onto SMPL's 24 joints.

A source skeleton gives, per frame, each joint's global rotation *relative to its own rest
pose* (``Q``) in the world frame W (Z up, metres). Its rest pose differs from SMPL's T-pose
(DeepMimic's arms hang down, BVH rests vary). For an SMPL joint j driven by source joint s(j),
the rest offset ``O_j`` takes SMPL's rest bone (j -> its main child) onto the source's rest
bone, and ``G_j = Q_s(j) O_j`` is j's global rotation; bone directions then match exactly.
Joints the source lacks keep an identity local rotation, except the spine, which shares the
rotation between its nearest driven ancestor and descendant equally (slerp).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.body.model import forward_kinematics
from livehps.body.skeleton import PARENTS
from livehps.motion.clip import MotionClip
from livehps.rotations import axis_angle_to_matrix

# each SMPL joint's main child (the bone whose direction is matched)
MAIN_CHILD = {0: 3, 3: 6, 6: 9, 9: 12, 12: 15, 1: 4, 4: 7, 7: 10, 2: 5, 5: 8, 8: 11,
              13: 16, 16: 18, 18: 20, 20: 22, 14: 17, 17: 19, 19: 21, 21: 23}  # fmt: skip
SPINE = (3, 6, 9)
REQUIRED_POSITIONS = (0, 1, 2, 4, 5, 7, 8, 12)  # what the position-based solver cannot do without
# Y-up frames (SMPL canonical, DeepMimic, BVH) -> the Z-up world: +90 degrees about X.
Y_UP_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True).as_matrix()


@dataclass(frozen=True)
class ImportOptions:
    """The position solver's choices that changed between import versions (``IMPORT_OPTIONS``).

    folded_limbs: a knee or elbow counts as hyperextended (bent backwards) only where its child
    bone continues the limb (the two bones less than 90 degrees apart); before version 5 a limb
    folded nearly shut (the hand at the shoulder, sin of its angle as small as a straight limb's)
    could be read as hyperextended and bent ~160 degrees backwards.
    source_twist: the joints (``hip``, ``shoulder``, ``ankle``) that, where their bend plane is
    undefined (a straight knee or elbow, a foot pointed along the shin), take their twist from the
    source joint's own rotation, carrying the pole that the clip's well-bent frames show in that
    joint's frame (a calibration on the same clip), instead of a fixed guess (the foot, the back,
    the shin). Version 5 does it for the ankles only: over the 89 CMU takes the hips and shoulders
    came out worse this way (shoulder joint-frames over 30 degrees past the Euler table 35 -> 146,
    the iClone ballet's), the ankles better (a foot pointed along the shin had an arbitrary twist).
    foot_reference: what ``calibrate_feet`` makes match SMPL's neutral foot: ``floor``, the foot's
    pitch where it stands flat (heel and toe down), which no plie or releve biases; ``shin`` (before
    version 5), the angle between shin and foot wherever the toe is down, which a dancer's plies
    and releves moved by up to 50 degrees per clip.
    twist_to_limits: each limb joint's twist about its own bone (hip, knee, ankle, collar, shoulder,
    elbow) is turned, where it or its child's local rotation leaves the joint limits, to the twist
    that brings both nearest inside (``twist_into_limits``; version 6 on). Every joint position is
    unchanged: the child turns back by the same twist.
    clamp_to_limits: what no twist brings inside (a swing past the table: an elbow bent past 155
    degrees, an ankle dorsiflexed past 45) is clipped into it (``limits.project_into_limits``;
    version 7 on): the limbs below such a joint move; ``retarget``'s ``report`` counts it.
    spread_to_limits: before that clamp, each frame still outside the table is re-solved inside it
    with its bones kept as near as the table allows (``spread_into_limits``; version 8): the excess
    moves to the neighbouring joints and the pelvis instead of the limb below the joint.
    """

    folded_limbs: bool = True
    source_twist: tuple[str, ...] = ("ankle",)
    foot_reference: str = "floor"
    twist_to_limits: bool = True
    clamp_to_limits: bool = True
    spread_to_limits: bool = False

    def __post_init__(self) -> None:
        if not set(self.source_twist) <= set(TWIST_JOINTS.values()):
            raise ValueError(f"source_twist {self.source_twist}: of {sorted(set(TWIST_JOINTS.values()))}")
        if self.foot_reference not in ("floor", "shin"):
            raise ValueError(f"unknown foot reference {self.foot_reference!r}: floor or shin")


# the joints that ImportOptions.source_twist names
TWIST_JOINTS = {1: "hip", 2: "hip", 16: "shoulder", 17: "shoulder", 7: "ankle", 8: "ankle"}
IMPORT_OPTIONS = {
    4: ImportOptions(False, (), "shin", False, False),
    5: ImportOptions(twist_to_limits=False, clamp_to_limits=False),
    6: ImportOptions(clamp_to_limits=False),
    7: ImportOptions(),
    8: ImportOptions(spread_to_limits=True),
}  # by import version
LATEST_IMPORT = max(IMPORT_OPTIONS)


@dataclass
class SourceMotion:
    """A source skeleton and its motion in W (Z up, metres).

    names (S,); parents (S,) with -1 for the root; rest_positions (S, 3) rest-pose joint
    positions; rotations (T, S, 3, 3) global rotations relative to the rest pose; root_positions
    (T, 3) of joint 0; fps Hz.
    """

    names: list[str]
    parents: list[int]
    rest_positions: np.ndarray
    rotations: np.ndarray
    root_positions: np.ndarray
    fps: float

    def positions(self) -> np.ndarray:
        """(T, S, 3) joint positions by forward kinematics."""
        positions = np.zeros(self.rotations.shape[:2] + (3,))
        positions[:, 0] = self.root_positions
        for joint, parent in enumerate(self.parents):
            if parent < 0:
                continue
            offset = self.rest_positions[joint] - self.rest_positions[parent]
            positions[:, joint] = positions[:, parent] + self.rotations[:, parent] @ offset
        return positions


def _minimal_rotation(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    source, target = source / np.linalg.norm(source), target / np.linalg.norm(target)
    axis = np.cross(source, target)
    sin, cos = np.linalg.norm(axis), float(source @ target)
    if sin < 1e-9:
        if cos > 0:
            return np.eye(3)
        perpendicular = np.cross(source, [1.0, 0.0, 0.0] if abs(source[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * perpendicular / np.linalg.norm(perpendicular)).as_matrix()
    return Rotation.from_rotvec(axis / sin * np.arctan2(sin, cos)).as_matrix()


def bone_direction(source: SourceMotion, joint: int, child: int, min_length: float = 1e-4) -> np.ndarray:
    """Rest-pose vector from source ``joint`` to ``child``; where that bone has (near) zero length
    (CMU's ``LowerBack`` and ``Neck`` sit on their parents), the first descendant of ``child``
    (down its first-child chain) that lies apart from ``joint`` stands in for it."""
    rest = source.rest_positions
    current = child
    while np.linalg.norm(rest[current] - rest[joint]) < min_length:
        children = [k for k, parent in enumerate(source.parents) if parent == current]
        if not children:
            break
        current = children[0]
    bone = rest[current] - rest[joint]
    if np.linalg.norm(bone) < min_length:
        raise ValueError(f"bone {source.names[joint]} -> {source.names[child]} has zero length and no descendant "
                         "apart from it")  # fmt: skip
    return bone


def rest_frame(source: SourceMotion, mapping: dict[int, str]) -> np.ndarray:
    """Rotation from SMPL's canonical frame to the source rest pose's facing in W.

    Up from the pelvis to the neck, left from the right hip to the left hip; SMPL's canonical
    axes are (left, up, forward = left x up).
    """
    index = {name: i for i, name in enumerate(source.names)}
    rest = source.rest_positions
    up = rest[index[mapping[12]]] - rest[index[mapping[0]]]
    left = rest[index[mapping[1]]] - rest[index[mapping[2]]]
    up = up / np.linalg.norm(up)
    left = left - (left @ up) * up
    left = left / np.linalg.norm(left)
    return np.stack([left, up, np.cross(left, up)], axis=1)


def _frames(bone: np.ndarray, pole: np.ndarray) -> np.ndarray:
    """(..., 3, 3) orthonormal frames with columns (bone, pole made perpendicular, bone x pole)."""
    bone = bone / np.linalg.norm(bone, axis=-1, keepdims=True)
    pole = pole - (pole * bone).sum(-1, keepdims=True) * bone
    pole = pole / np.linalg.norm(pole, axis=-1, keepdims=True)
    return np.stack([bone, pole, np.cross(bone, pole)], axis=-1)


def _pole(preferred: np.ndarray, fallback: np.ndarray, bone: np.ndarray, min_share: float = 0.3) -> np.ndarray:
    """``preferred`` (T, 3) where it is far enough from collinear with ``bone``, else ``fallback``:
    blended by how perpendicular ``preferred`` is (a straight knee has no bend plane)."""
    unit = bone / np.linalg.norm(bone, axis=-1, keepdims=True)

    def perpendicular(v: np.ndarray) -> np.ndarray:
        v = v - (v * unit).sum(-1, keepdims=True) * unit
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)

    strength = np.linalg.norm(preferred - (preferred * unit).sum(-1, keepdims=True) * unit, axis=-1)
    strength = strength / np.maximum(np.linalg.norm(preferred, axis=-1), 1e-12)
    weight = np.clip(strength / min_share, 0.0, 1.0)[:, None]
    return weight * perpendicular(preferred) + (1 - weight) * perpendicular(fallback)


HYPEREXTENSION_SHARE = 0.13  # sin(7.5 deg): a knee or elbow within 15 degrees of straight may bend backwards


def _perpendicular(v: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """(T, 3) unit part of ``v`` perpendicular to the (T, 3) unit vectors ``unit``."""
    v = v - (v * unit).sum(-1, keepdims=True) * unit
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _bend(bend: np.ndarray, bone: np.ndarray, min_share: float = 0.2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A knee's or elbow's bend: (T, 3) unit direction it points (``bend``, its offset from the line
    between its neighbours, made perpendicular to ``bone``), (T,) weight in [0, 1] (its share of
    the bone length over ``min_share``, ~23 degrees of bend: 1) and (T,) share."""
    unit = bone / np.linalg.norm(bone, axis=-1, keepdims=True)
    offset = bend - (bend * unit).sum(-1, keepdims=True) * unit
    share = np.linalg.norm(offset, axis=-1) / np.maximum(np.linalg.norm(bone, axis=-1), 1e-12)
    return _perpendicular(bend, unit), np.clip(share / min_share, 0.0, 1.0), share


def _limb_pole(bend: np.ndarray, fallback: np.ndarray, bone: np.ndarray, child: np.ndarray | None = None,
               min_share: float = 0.2) -> np.ndarray:  # fmt: skip
    """The direction a knee or elbow points: ``bend`` (T, 3), the joint's offset from the line
    between its neighbours, where the limb is bent (``_bend``), blended into ``fallback`` as it
    straightens. A limb within 15 degrees of straight whose bend points away from ``fallback`` is
    hyperextended (bent backwards), not twisted by half a turn: its bend direction is flipped.
    With ``child`` (T, 3), the next bone (shin, forearm), the flip applies only where that bone
    continues ``bone``: a limb folded nearly shut lies as close to its line as a straight one
    (``ImportOptions.folded_limbs``)."""
    unit = bone / np.linalg.norm(bone, axis=-1, keepdims=True)
    towards, weight, share = _bend(bend, bone, min_share)
    fallback = _perpendicular(fallback, unit)
    backwards = (share < HYPEREXTENSION_SHARE) & ((towards * fallback).sum(-1) < 0)
    if child is not None:
        backwards &= (child * bone).sum(-1) > 0
    towards = np.where(backwards[:, None], -towards, towards)
    return _perpendicular(weight[:, None] * towards + (1 - weight[:, None]) * fallback, unit)


def _carried_pole(
    observed: np.ndarray, weight: np.ndarray, frame: np.ndarray, min_weight: float = 3.0
) -> np.ndarray | None:
    """The pole a source joint's own rotation carries: the weighted mean of the ``observed`` (T, 3)
    unit poles (where ``weight`` (T,) says they are defined) in the joint's frame ``frame`` (T, 3, 3),
    turned back by each frame's rotation; None where fewer than ``min_weight`` frames' worth define it."""
    if weight.sum() < min_weight:
        return None
    local = (weight[:, None] * np.einsum("tji,tj->ti", frame, observed)).sum(0)
    if np.linalg.norm(local) < 0.5 * weight.sum():  # the observed poles disagree in the joint's frame
        return None
    return frame @ (local / np.linalg.norm(local))


def _swing(rest_bone: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(T, 3, 3) minimal rotations taking the fixed ``rest_bone`` (3,) onto ``target`` (T, 3)."""
    return np.stack([_minimal_rotation(rest_bone, t) for t in target])


def local_rotations_from_positions(points: dict[int, np.ndarray], smpl_rest: np.ndarray,
                                   source_frames: dict[int, np.ndarray] | None = None,
                                   options: ImportOptions = ImportOptions()) -> np.ndarray:  # fmt: skip
    """SMPL local rotations (T, 24, 3, 3) that put SMPL's bones along the source's, with every
    twist chosen anatomically (the pole-vector method of IK rigs) rather than inherited from the
    source's joint axes: the pelvis and spine from the hip and shoulder lines, each upper limb
    from the direction its knee or elbow points (the foot or the torso where the limb is
    straight), knees and elbows as pure swings in that frame, the feet from the shin.

    ``points`` maps SMPL joint -> (T, 3) source joint positions in the Z-up world; SMPL's rest
    (``smpl_rest``, (24, 3), canonical Y up, Z forward, X left) gives the rest bones and poles.
    Joints without a position keep the identity local rotation (the spine shares with its
    neighbours by taking the nearest driven bone). ``source_frames`` maps SMPL joint -> (T, 3, 3)
    global rotation of the source joint that drives it, for ``options.source_twist``.
    """
    frames_of = {j: f for j, f in (source_frames or {}).items() if TWIST_JOINTS.get(j) in options.source_twist}

    def carried(joint: int, observed: np.ndarray, weight: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        """``fallback``, or the pole the source joint's rotation carries where the clip defines one."""
        pole = _carried_pole(observed, weight, frames_of[joint]) if joint in frames_of else None
        return fallback if pole is None else pole

    n_frames = len(points[0])
    world = np.zeros((n_frames, 24, 3, 3))
    local = np.tile(np.eye(3), (n_frames, 24, 1, 1))
    have = set(points)
    rest = smpl_rest
    left_rest, up_rest, forward_rest = np.eye(3)[0], np.eye(3)[1], np.eye(3)[2]
    hips = points[1] - points[2]
    neck = points[12]
    shoulders = points[13] - points[14] if {13, 14} <= have else (points[16] - points[17] if {16, 17} <= have else hips)
    up = neck - points[0]
    forward = np.cross(hips, up)

    def place(joint: int, frame: np.ndarray) -> None:
        parent = PARENTS[joint]
        world[:, joint] = frame
        local[:, joint] = frame if parent < 0 else np.swapaxes(world[:, parent], -1, -2) @ frame

    def aligned(joint: int, child: int, rest_pole: np.ndarray, pole: np.ndarray) -> None:
        rest_frame = _frames(rest[child] - rest[joint], rest_pole)
        place(joint, _frames(points[child] - points[joint], pole) @ rest_frame.T)

    def swung(joint: int, child: int) -> None:
        parent_world = world[:, PARENTS[joint]]
        target = np.einsum("tji,tj->ti", parent_world, points[child] - points[joint])
        place(joint, parent_world @ _swing(rest[child] - rest[joint], target))

    def inherit(joint: int) -> None:
        place(joint, world[:, PARENTS[joint]])

    place(0, _frames(up, hips) @ _frames(up_rest, left_rest).T)
    # the spine as one segment: the chest's frame (its bone to the neck, the shoulder line) shared out
    # equally over spine1-3, so a rig whose spine curves otherwise than SMPL's adds no false bends
    chest_bone = points[12] - points[9] if 9 in have else points[12] - points[0]
    chest_rest = rest[12] - rest[9] if 9 in have else rest[12] - rest[0]
    chest = _frames(chest_bone, shoulders) @ _frames(chest_rest, left_rest).T
    relative = np.swapaxes(world[:, 0], -1, -2) @ chest
    step = Rotation.from_rotvec(Rotation.from_matrix(relative).as_rotvec() / 3).as_matrix()
    for joint in SPINE:
        place(joint, world[:, PARENTS[joint]] @ step)
    torso = points[12] - points[0]
    for _ in range(3):  # then turn the whole spine so that pelvis -> neck matches the source's exactly
        neck = world[:, 0] @ (rest[3] - rest[0]) + sum(world[:, j] @ (rest[MAIN_CHILD[j]] - rest[j]) for j in SPINE)
        correction = np.stack([_minimal_rotation(a, b) for a, b in zip(neck, torso, strict=True)])
        for joint in SPINE:
            world[:, joint] = correction @ world[:, joint]
        local[:, 3] = np.swapaxes(world[:, 0], -1, -2) @ world[:, 3]
    if 15 in have:
        aligned(12, 15, left_rest, shoulders)
    else:
        inherit(12)
    inherit(15)
    for hip, knee, ankle, toe in ((1, 4, 7, 10), (2, 5, 8, 11)):
        knee_points = points[knee] - 0.5 * (points[hip] + points[ankle])
        foot = points[toe] - points[ankle] if toe in have else forward
        thigh, shin = points[knee] - points[hip], points[ankle] - points[knee]
        child = shin if options.folded_limbs else None
        fallback = _pole(foot, forward, thigh)
        if hip in frames_of:
            towards, weight, _ = _bend(knee_points, thigh)
            fallback = carried(hip, towards, weight >= 1, fallback)
        aligned(hip, knee, forward_rest, _limb_pole(knee_points, fallback, thigh, child))
        swung(knee, ankle)
        if toe in have:
            up_shin = points[knee] - points[ankle]
            if ankle in frames_of:  # a foot pointed along the shin has no shin-foot plane
                unit = foot / np.linalg.norm(foot, axis=-1, keepdims=True)
                sine = np.linalg.norm(np.cross(unit, up_shin), axis=-1) / np.linalg.norm(up_shin, axis=-1)
                observed = _perpendicular(up_shin, unit)
                up_shin = _pole(up_shin, carried(ankle, observed, sine >= 0.5, up_shin), foot)
            aligned(ankle, toe, up_rest, up_shin)
        else:
            inherit(ankle)
        inherit(toe)
    for collar, shoulder, elbow, wrist in ((13, 16, 18, 20), (14, 17, 19, 21)):
        if collar in have:
            aligned(collar, shoulder, up_rest, up)
        else:  # a rig without collars (or with them on the chest): the shoulder takes the whole swing
            inherit(collar)
        elbow_points = points[elbow] - 0.5 * (points[shoulder] + points[wrist])
        upper_arm, forearm = points[elbow] - points[shoulder], points[wrist] - points[elbow]
        fallback = _pole(-forward, -up, upper_arm)  # a straight arm's elbow points back, or down where the arm does
        if shoulder in frames_of:
            towards, weight, _ = _bend(elbow_points, upper_arm)
            fallback = carried(shoulder, towards, weight >= 1, fallback)
        child = forearm if options.folded_limbs else None
        aligned(shoulder, elbow, -forward_rest, _limb_pole(elbow_points, fallback, upper_arm, child))
        swung(elbow, wrist)
        inherit(wrist)
    for hand in (22, 23):
        inherit(hand)
    return local


# (joint, child) pairs whose twist ``twist_into_limits`` resolves, in chain order: legs, then arms
TWIST_PAIRS = ((1, 4), (4, 7), (7, 10), (2, 5), (5, 8), (8, 11),
               (13, 16), (16, 18), (18, 20), (14, 17), (17, 19), (19, 21))  # fmt: skip


def twist_into_limits(poses: np.ndarray, smpl_rest: np.ndarray, step_deg: float = 1.0, sweeps: int = 3,
                      tolerance_deg: float = 0.25) -> tuple[np.ndarray, int]:  # fmt: skip
    """(T, 24, 3) axis-angle with each limb joint's twist about its bone resolved by the joint limits.

    A position-driven solver fixes every bone's direction but not the twist about it: a foot
    pointed along the shin, a straight leg or arm leave it to a pole guess, which can put a joint a
    half turn out (an ankle with its sole up and the foot joint turned back). For each pair of
    ``TWIST_PAIRS`` (joint j, child c), where j or c leaves the table (``limits.joint_excess_deg``),
    j's local rotation turns by phi about j's rest bone and c's by -phi before it, so that c's world
    frame, and so every joint position, stays as it was. phi (a ``step_deg`` grid) minimises the
    larger of the two joints' excess (the smallest |phi| among equals: inside the table they are
    all 0), kept only where it lowers that by more than ``tolerance_deg`` (no half turn for a tenth
    of a degree). ``sweeps`` passes over the pairs: coordinate descent along each chain (a hip's
    excess handed to the knee can go on to the ankle). Returns the poses and the number of
    joint-frames turned."""
    from livehps.motion.limits import joint_excess_deg

    out = poses.copy()
    phis = np.radians(np.arange(-180.0, 180.0, step_deg))
    phis = phis[np.argsort(np.abs(phis), kind="stable")]  # by |phi|: argmin then finds the smallest turn first
    changed = np.zeros(poses.shape[:2], dtype=bool)
    for joint, child in TWIST_PAIRS * sweeps:
        current = np.maximum(joint_excess_deg(out[:, joint], joint), joint_excess_deg(out[:, child], child))
        frames = np.nonzero(current > 0)[0]
        if not len(frames):
            continue
        axis = smpl_rest[MAIN_CHILD[joint]] - smpl_rest[joint]
        twist = Rotation.from_rotvec(np.outer(phis, axis / np.linalg.norm(axis)))  # (K,)
        n, k = len(frames), len(phis)
        every_twist = Rotation.from_quat(np.tile(twist.as_quat(), (n, 1)))  # (n k,): frame-major, as below
        turned = Rotation.from_rotvec(np.repeat(out[frames, joint], k, axis=0)) * every_twist  # R_j twist
        untwisted = every_twist.inv() * Rotation.from_rotvec(np.repeat(out[frames, child], k, axis=0))  # twist^-1 R_c
        excess = np.maximum(joint_excess_deg(turned.as_rotvec(), joint),
                            joint_excess_deg(untwisted.as_rotvec(), child)).reshape(n, k)  # fmt: skip
        best = excess.argmin(1)  # the grid runs by |phi|: the first minimum is the smallest turn (all 0 inside)
        better = excess[np.arange(n), best] < current[frames] - tolerance_deg
        pick = np.arange(n) * k + best
        out[frames[better], joint] = turned[pick[better]].as_rotvec()
        out[frames[better], child] = untwisted[pick[better]].as_rotvec()
        changed[frames[better], joint] = True
    return out, int(changed.sum())


# The bones whose directions the importer keeps (the import check's: every limb bone, the spine
# from pelvis to neck as one segment; the feet are calibrated, not copied, and weigh less).
KEPT_BONES = tuple((j, c) for j, c in MAIN_CHILD.items() if j not in (0, 3, 6, 9, 7, 8)) + ((0, 12),)
FOOT_BONES = ((7, 10), (8, 11))
SPREAD_TARGET_DEG = 4.0  # bones further off than this are pushed hard (the check's bound is 5)
FEET = [7, 8, 10, 11]  # ankles and toes: where they stood relative to the pelvis is kept too
FEET_WEIGHT = 10.0  # per m^2: a 2 cm shift weighs as a bone 4 degrees off


def _euler_matrix(angles: torch.Tensor) -> torch.Tensor:
    """(..., 3) intrinsic XYZ Euler angles (radians) -> (..., 3, 3) Rx(a) Ry(b) Rz(c) (scipy's "XYZ";
    ``roma.euler_to_rotmat("XYZ", ...)`` computes the same, 4.5x slower forward and backward)."""
    cos, sin = angles.cos(), angles.sin()
    one, zero = torch.ones_like(cos[..., 0]), torch.zeros_like(cos[..., 0])

    def matrix(rows: list[list[torch.Tensor]]) -> torch.Tensor:
        return torch.stack([torch.stack(row, -1) for row in rows], -2)

    ca, cb, cc = cos.unbind(-1)
    sa, sb, sc = sin.unbind(-1)
    rx = matrix([[one, zero, zero], [zero, ca, -sa], [zero, sa, ca]])
    ry = matrix([[cb, zero, sb], [zero, one, zero], [-sb, zero, cb]])
    rz = matrix([[cc, -sc, zero], [sc, cc, zero], [zero, zero, one]])
    return rx @ ry @ rz


def _bone_directions(local: list[torch.Tensor], smpl_rest: torch.Tensor,
                     bones: tuple) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """24 local rotations (n, 3, 3) -> (n, len(bones), 3) unit world directions of ``bones`` (joint,
    end), the end's position minus the joint's, and (n, 24, 3) the joints relative to the pelvis
    (metres): the body model's forward kinematics of the rest offsets."""
    rotations = torch.stack(local, 1)
    _, posed = forward_kinematics(rotations, (smpl_rest - smpl_rest[0]).expand(len(rotations), -1, -1), PARENTS)
    directions = torch.stack([posed[:, end] - posed[:, joint] for joint, end in bones], 1)
    return directions / directions.norm(dim=-1, keepdim=True), posed


def _cone_basis(axis: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) orthogonal to ``axis`` and to each other."""
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    first = np.cross(axis, helper)
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(axis, first)])


def _cone_bounds() -> tuple[float, float]:
    """The shoulder cone's (swing, twist) bounds in radians: ``limits.SHOULDER_SWING_TWIST_DEG``
    less half a degree."""
    from livehps.motion.limits import SHOULDER_SWING_TWIST_DEG

    max_swing, max_twist = (np.radians(bound - 0.5) for bound in SHOULDER_SWING_TWIST_DEG)
    return float(max_swing), float(max_twist)


def _cone_matrix(parameters: torch.Tensor, axis: np.ndarray) -> torch.Tensor:
    """(n, 3) free parameters -> (n, 3, 3) swing * twist inside ``limits.SHOULDER_SWING_TWIST_DEG``
    (less half a degree): twist tanh(p0) x its bound about ``axis``, then a swing whose direction
    is (p1, p2) in the plane across ``axis`` and whose angle is tanh(|(p1, p2)|) x its bound."""
    max_swing, max_twist = _cone_bounds()
    axis_t = torch.as_tensor(axis, dtype=parameters.dtype)
    basis = torch.as_tensor(_cone_basis(axis), dtype=parameters.dtype)
    twist = axis_angle_to_matrix((max_twist * torch.tanh(parameters[:, :1])) * axis_t)
    plane = parameters[:, 1:] @ basis  # (n, 3) across the axis
    length = plane.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    swing = axis_angle_to_matrix(plane / length * (max_swing * torch.tanh(length)))
    return swing @ twist


def _cone_start(rotvecs: np.ndarray, axis: np.ndarray) -> torch.Tensor:
    """(n, 3) shoulder rotations -> ``_cone_matrix``'s parameters of the nearest rotation inside the
    cone (swing and twist clipped to their bounds less a degree), as a leaf tensor to optimise."""
    from livehps.motion.limits import swing_twist_deg

    max_swing, max_twist = _cone_bounds()
    swing_deg, twist_deg = swing_twist_deg(rotvecs, axis)
    twist = np.clip(np.radians(twist_deg), -(max_twist - 0.0087), max_twist - 0.0087)
    swung = Rotation.from_rotvec(rotvecs).apply(axis)  # where the swing takes the axis
    across = np.cross(axis, swung)
    norm = np.linalg.norm(across, axis=-1, keepdims=True)
    direction = np.where(norm > 1e-9, across / np.maximum(norm, 1e-12), _cone_basis(axis)[0])
    angle = np.clip(np.radians(swing_deg), 1e-6, max_swing - 0.0087)
    plane = (direction @ _cone_basis(axis).T) * np.arctanh(angle / max_swing)[:, None]
    return torch.tensor(np.concatenate([np.arctanh(twist / max_twist)[:, None], plane], 1), requires_grad=True)


def spread_into_limits(poses: np.ndarray, smpl_rest: np.ndarray, iterations: int = 600,
                       learning_rate: float = 0.03) -> tuple[np.ndarray, int]:  # fmt: skip
    """(T, 24, 3) axis-angle with every frame that leaves the table re-solved inside it, its bones
    kept where they were as far as the table allows: what a twist cannot mend is spread over the
    neighbouring joints (a hip flexed past 130 degrees in a deep bend becomes a pelvis tipped
    forward, the spine straightened to keep the torso, both hips less flexed; an elbow bent past
    155 degrees opens by moving both arm bones half the excess). Every non-root joint of such a
    frame is an Euler angle triple inside the table (squashed into its box by tanh, started from the
    ``limits.project_into_limits`` clip half a degree inside the bounds); a shoulder that starts
    outside its box is a swing and a twist inside its cone (``_cone_matrix``); the pelvis turns
    freely. Adam (cosine learning rate) minimises the squared angles between each ``KEPT_BONES``
    direction and its direction before (those past ``SPREAD_TARGET_DEG`` 100 times harder; the feet
    at a tenth), where the ankles and toes stood relative to the pelvis (``FEET_WEIGHT``), and a
    small pull of every joint back to its start; each frame keeps its best iterate by its largest
    bone angle (the first is the clip). Returns the poses (every re-solved joint inside the table
    by construction) and the number of frames re-solved."""
    from livehps.motion.limits import LIMITS_DEG, SHOULDER_AXES, euler_xyz, excess_deg, nearest_inside

    frames = np.nonzero((excess_deg(poses) > 1e-6).any(1))[0]  # past float rounding: the clamp takes that
    if not len(frames):
        return poses, 0
    rest = torch.as_tensor(smpl_rest, dtype=torch.float64)
    bones = KEPT_BONES + FOOT_BONES
    weights = torch.tensor([1.0] * len(KEPT_BONES) + [0.1] * len(FOOT_BONES), dtype=torch.float64)
    start_local = [torch.as_tensor(Rotation.from_rotvec(poses[frames, j]).as_matrix()) for j in range(24)]
    with torch.no_grad():
        targets, start_positions = _bone_directions(start_local, rest, bones)
    # each joint's start inside its box: the Euler solution that needs the least clipping, half a
    # degree inside the bound (tanh's inverse stays finite)
    low, high = np.radians(LIMITS_DEG[:, :, 0]), np.radians(LIMITS_DEG[:, :, 1])
    middle, half = (high + low) / 2, (high - low) / 2
    clipped_deg, moved = nearest_inside(euler_xyz(poses[frames]), LIMITS_DEG)
    clipped = np.radians(clipped_deg)
    inset = 1.0 - np.radians(0.5) / half
    unconstrained = torch.tensor(np.arctanh(np.clip((clipped - middle) / half, -inset, inset)), requires_grad=True)
    middle_t, half_t = torch.as_tensor(middle), torch.as_tensor(half)
    # a shoulder whose start is outside the Euler box moves inside its swing-twist cone instead
    # (an arm lowered in front of the body is only there): swing and twist squashed by tanh
    cone = {joint: moved[:, joint] > 1e-9 for joint in SHOULDER_AXES}
    cone_parameters = {joint: _cone_start(poses[frames, joint], axis) for joint, axis in SHOULDER_AXES.items()}
    root = torch.zeros(len(frames), 3, dtype=torch.float64, requires_grad=True)  # a turn of the pelvis
    optimizer = torch.optim.Adam([unconstrained, root, *cone_parameters.values()], lr=learning_rate)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, iterations, eta_min=learning_rate / 30)
    best = None
    best_score = torch.full((len(frames),), float("inf"), dtype=torch.float64)

    def locals_now() -> tuple[list[torch.Tensor], torch.Tensor]:
        inside = middle_t + half_t * torch.tanh(unconstrained)  # (n, 24, 3) radians, inside every box
        matrices = _euler_matrix(inside)
        local = [axis_angle_to_matrix(root) @ start_local[0]]
        for joint in range(1, 24):
            if joint in cone:
                in_cone = _cone_matrix(cone_parameters[joint], SHOULDER_AXES[joint])
                local.append(torch.where(torch.as_tensor(cone[joint])[:, None, None], in_cone, matrices[:, joint]))
            else:
                local.append(matrices[:, joint])
        return local, inside

    start_angles = (middle_t + half_t * torch.tanh(unconstrained)).detach()
    for _ in range(iterations + 1):
        local, inside = locals_now()
        directions, positions = _bone_directions(local, rest, bones)
        angle = torch.acos((directions * targets).sum(-1).clamp(-1.0, 1.0 - 1e-12))
        with torch.no_grad():  # each frame keeps its best iterate (the first: the clip)
            score = angle[:, : len(KEPT_BONES)].amax(1)
            better = score < best_score
            best_score = torch.where(better, score, best_score)
            current = torch.stack(local, 1)
            best = current if best is None else torch.where(better[:, None, None, None], current, best)
        past = torch.relu(angle - np.radians(SPREAD_TARGET_DEG))
        feet = (positions[:, FEET] - start_positions[:, FEET]).square().sum()
        loss = (weights * (angle.square() + 100.0 * past.square())).sum() + FEET_WEIGHT * feet
        loss = loss + 1e-3 * (inside - start_angles).square().sum()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
    out = poses.copy()
    out[frames] = Rotation.from_matrix(best.reshape(-1, 3, 3).numpy()).as_rotvec().reshape(len(frames), 24, 3)
    return out, len(frames)


def into_limits(poses: np.ndarray, smpl_rest: np.ndarray, options: ImportOptions,
                report: dict | None = None) -> np.ndarray:  # fmt: skip
    """``poses`` (T, 24, 3) with ``options``' twist resolution and clamping (``twist_into_limits``,
    ``limits.project_into_limits``). ``report`` gets ``twisted`` (joint-frames turned about their
    bone), ``clamped`` (joint-frames clipped), ``clamped_max_deg``, ``clamped_median_deg``, and
    ``outside`` / ``outside_max_deg``: what is left past the table (0 where clamped)."""
    from livehps.motion.limits import excess_deg, project_into_limits

    twisted = clamped = 0
    clipped = np.zeros(0)
    spread = 0
    if options.twist_to_limits:
        poses, twisted = twist_into_limits(poses, smpl_rest)
    if options.spread_to_limits:
        poses, spread = spread_into_limits(poses, smpl_rest)
    if options.clamp_to_limits:
        poses, excess = project_into_limits(poses)
        clipped = excess[excess > 0]
        clamped = len(clipped)
    if report is not None:
        left = excess_deg(poses)
        report.update(twisted=twisted, spread=spread, clamped=clamped,
                      clamped_max_deg=float(clipped.max()) if clamped else 0.0,
                      clamped_median_deg=float(np.median(clipped)) if clamped else 0.0,
                      outside=int((left > 1e-6).sum()), outside_max_deg=float(left.max()))  # fmt: skip
    return poses


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def calibrate_feet(
    points: dict[int, np.ndarray], smpl_rest: np.ndarray, fps: float, max_speed: float = 0.3, height: float = 0.05,
    reference: str = "floor",
) -> tuple[dict[int, np.ndarray], dict[int, float]]:  # fmt: skip
    """Source toe positions turned so that the foot's neutral pitch matches SMPL's.

    Rigs put their toe joint anywhere on the foot (the iClone and cgspeed 3dsMax CMU rigs: about
    level with the ankle; SMPL: at the ball of the foot, below it), so copying the ankle -> toe
    direction gives a constant plantar- or dorsiflexion (24-28 degrees on those rigs, past the
    ankle's limits on up to a third of the frames). Per foot, every frame's toe is turned about the
    ankle, in the shin-foot plane, by one angle (a calibration, as IK rigs take one; the foot's twist
    is left as captured). ``reference`` (``ImportOptions.foot_reference``): ``floor`` matches the
    foot's pitch below the horizontal where it stands flat (ankle slower than ``max_speed`` m/s
    horizontally, toe within ``height`` m of its 5th-percentile height and the ankle within
    ``height`` / 2 of its own: heel and toe down) to SMPL's rest pitch; ``shin`` matches the median
    angle between shin and foot where the foot stands (the toe down) to SMPL's rest angle. Either
    uses every frame where under 10 % qualify. Returns the points and the correction per ankle (degrees)."""
    if reference not in ("floor", "shin"):
        raise ValueError(f"unknown foot reference {reference!r}: floor or shin")
    corrected, corrections = dict(points), {}
    for ankle, toe in FOOT_JOINTS:
        knee = PARENTS[ankle]
        if not {knee, ankle, toe} <= set(points):
            continue
        shin, foot = points[knee] - points[ankle], points[toe] - points[ankle]
        speed = np.zeros(len(foot))
        speed[1:] = np.linalg.norm(np.diff(points[ankle][:, :2], axis=0), axis=-1) * fps
        toe_height, ankle_height = points[toe][:, 2], points[ankle][:, 2]
        standing = (speed < max_speed) & (toe_height < np.percentile(toe_height, 5) + height)
        if reference == "floor":
            standing &= ankle_height < np.percentile(ankle_height, 5) + height / 2
            pitch = np.degrees(np.arcsin(np.clip(-foot[:, 2] / np.linalg.norm(foot, axis=-1), -1.0, 1.0)))
            rest_foot = smpl_rest[toe] - smpl_rest[ankle]  # canonical: Y up
            rest_pitch = float(np.degrees(np.arcsin(-rest_foot[1] / np.linalg.norm(rest_foot))))
            delta = rest_pitch - float(np.median(pitch[standing] if standing.mean() >= 0.1 else pitch))
        else:
            angles = _angle_deg(shin, foot)
            neutral = float(np.median(angles[standing] if standing.mean() >= 0.1 else angles))
            delta = float(_angle_deg(smpl_rest[knee] - smpl_rest[ankle], smpl_rest[toe] - smpl_rest[ankle])) - neutral
        axis = np.cross(shin, foot)  # turning the foot about shin x foot opens the angle (lowers the toes)
        axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
        corrected[toe] = points[ankle] + Rotation.from_rotvec(axis * np.radians(delta)).apply(foot)
        corrections[ankle] = delta
    return corrected, corrections


def driven_joints(source: SourceMotion, mapping: dict[int, str]) -> list[int]:
    """The mapped SMPL joints that drive the position solver: a joint on top of its mapped parent
    (CMU's lowerback on the hips, cgspeed's collars on the chest) or a spine joint on the neck
    gives way (it has no bone of its own)."""
    index = {n: i for i, n in enumerate(source.names)}
    rest = {joint: source.rest_positions[index[name]] for joint, name in mapping.items()}
    kept = set(rest)
    for joint in sorted(rest)[1:]:
        parent = PARENTS[joint]
        while parent not in rest and parent > 0:
            parent = PARENTS[parent]
        if joint not in REQUIRED_POSITIONS and np.linalg.norm(rest[joint] - rest[parent]) < 1e-3:
            kept.discard(joint)
    for joint in SPINE:
        if joint in kept and np.linalg.norm(rest[joint] - rest[12]) < 1e-3:
            kept.discard(joint)
    return sorted(kept)


def retarget(source: SourceMotion, mapping: dict[int, str], body: BodyModel, name: str, source_label: str,
             licence: str, method: str = "rotations", grounding: str = "lowest",
             calibrate: bool = True, options: ImportOptions = ImportOptions(),
             report: dict | None = None) -> MotionClip:  # fmt: skip
    """Source motion -> SMPL clip on ``body`` (betas 0), grounded (``ground``: ``lowest`` vertex
    at z = 0, or the feet's ``contacts`` on it).

    ``method``: ``rotations`` composes the source's joint rotations with rest offsets (exact for
    rigs whose rest pose is near a T-pose: DeepMimic, cgspeed); ``positions`` solves every joint
    from the source's joint positions with anatomical twists (``local_rotations_from_positions``:
    for rigs whose rest pose has every limb along one axis, where inherited twists are arbitrary;
    with ``calibrate`` the feet are turned to SMPL's neutral foot angle first, ``calibrate_feet``;
    ``options``: the position solver's choices, ``IMPORT_OPTIONS`` by import version). ``report``,
    where given, receives what the limits changed (``into_limits``)."""
    index = {n: i for i, n in enumerate(source.names)}
    smpl_rest = body.J_template.detach().double().numpy()
    if method == "positions":
        positions = source.positions()
        points = {joint: positions[:, index[name]] for joint, name in mapping.items()}
        points = {joint: points[joint] for joint in driven_joints(source, mapping)}
        if calibrate:
            points, _ = calibrate_feet(points, smpl_rest, source.fps, reference=options.foot_reference)
        frames = {joint: source.rotations[:, index[mapping[joint]]] for joint in points}
        local = local_rotations_from_positions(points, smpl_rest, frames, options)
        n_frames = len(local)
        poses = into_limits(Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(n_frames, 24, 3),
                            smpl_rest, options, report)  # fmt: skip
        return _with_trajectory(poses, source, mapping, index, smpl_rest, body, name, source_label, licence, grounding)
    canonical = rest_frame(source, mapping)
    offsets: dict[int, np.ndarray] = {}
    for joint in range(24):
        if joint not in mapping:
            continue
        child = MAIN_CHILD.get(joint)
        if child in mapping:
            smpl_bone = canonical @ (smpl_rest[child] - smpl_rest[joint])
            source_bone = bone_direction(source, index[mapping[joint]], index[mapping[child]])
            offsets[joint] = _minimal_rotation(smpl_bone, source_bone) @ canonical
        else:
            ancestor = PARENTS[joint]
            while ancestor >= 0 and ancestor not in offsets:
                ancestor = PARENTS[ancestor]
            offsets[joint] = offsets.get(ancestor, canonical)
    n_frames = source.rotations.shape[0]
    targets = {j: source.rotations[:, index[mapping[j]]] @ offsets[j] for j in offsets}
    local = np.tile(np.eye(3), (n_frames, 24, 1, 1))
    world = np.zeros((n_frames, 24, 3, 3))
    for joint in range(24):
        parent = PARENTS[joint]
        parent_world = world[:, parent] if parent >= 0 else np.eye(3)
        if joint in targets:
            chain = [joint]  # undriven spine joints between here and the driven ancestor share the rotation
            while PARENTS[chain[-1]] in SPINE and PARENTS[chain[-1]] not in targets:
                chain.append(PARENTS[chain[-1]])
            top_parent = PARENTS[chain[-1]]
            top_world = world[:, top_parent] if top_parent >= 0 else np.eye(3)
            relative = np.swapaxes(top_world, -1, -2) @ targets[joint]
            share = Rotation.from_matrix(relative.reshape(-1, 3, 3)).as_rotvec() / len(chain)
            step = Rotation.from_rotvec(share).as_matrix().reshape(n_frames, 3, 3)
            current = top_world
            for link in reversed(chain):
                local[:, link] = step
                current = current @ step
                world[:, link] = current
        else:
            world[:, joint] = parent_world @ local[:, joint]
    poses = into_limits(Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(n_frames, 24, 3),
                        smpl_rest, options, report)  # fmt: skip
    return _with_trajectory(poses, source, mapping, index, smpl_rest, body, name, source_label, licence, grounding)


def _with_trajectory(poses: np.ndarray, source: SourceMotion, mapping: dict[int, str], index: dict[str, int],
                     smpl_rest: np.ndarray, body: BodyModel, name: str, source_label: str,
                     licence: str, grounding: str = "lowest") -> MotionClip:  # fmt: skip
    """The clip of ``poses`` with the source's pelvis path, scaled by leg length, grounded."""
    positions = source.positions()
    hip, ankle = index[mapping[1]], index[mapping[7]]
    source_leg = np.linalg.norm(source.rest_positions[hip] - source.rest_positions[index[mapping[4]]]) + np.linalg.norm(
        source.rest_positions[index[mapping[4]]] - source.rest_positions[ankle]
    )
    smpl_leg = np.linalg.norm(smpl_rest[1] - smpl_rest[4]) + np.linalg.norm(smpl_rest[4] - smpl_rest[7])
    pelvis = positions[:, index[mapping[0]]] * (smpl_leg / source_leg)
    trans = pelvis - smpl_rest[0]
    clip = MotionClip(poses=poses, trans=trans, fps=source.fps, name=name, source=source_label, licence=licence)
    return ground(clip, body, grounding)


def lowest_vertex_height(clip: MotionClip, body: BodyModel, batch: int = 256) -> np.ndarray:
    """(T,) height (z) of the lowest body vertex in each frame, metres."""
    return sole_heights(clip, body, batch)[2]


FOOT_JOINTS = ((7, 10), (8, 11))  # (ankle, toes) of the left and the right foot
CONTACT_SPEED = 0.3  # m/s: a foot slower than this (horizontally) may stand on the floor
CONTACT_BAND = 0.05  # m: ... and its sole within this of the clip's low soles


def foot_vertices(body: BodyModel) -> list[np.ndarray]:
    """(V,) bool masks of the left and the right foot: vertices skinned mostly to its ankle or toes."""
    owner = body.weights.argmax(1).numpy()
    return [np.isin(owner, joints) for joints in FOOT_JOINTS]


def ankle_speed(joints: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) horizontal speed (m/s) of the two ankles of (T, 24, 3) joints."""
    if len(joints) < 2:
        return np.zeros((len(joints), 2))
    return np.linalg.norm(np.gradient(joints[:, [7, 8], :2], axis=0), axis=-1) * fps


def posed_heights(clip: MotionClip, body: BodyModel, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """The clip posed ``batch`` frames at a time: (T, V) vertex heights (z) and (T, 24, 3) joints, metres."""
    heights, joints = [], []
    betas = torch.as_tensor(clip.betas[None], dtype=body.v_template.dtype)
    with torch.no_grad():
        for start in range(0, clip.n_frames, batch):
            stop = min(start + batch, clip.n_frames)
            out = body(torch.as_tensor(clip.poses[start:stop], dtype=body.v_template.dtype),
                       betas.expand(stop - start, -1),
                       torch.as_tensor(clip.trans[start:stop], dtype=body.v_template.dtype))  # fmt: skip
            heights.append(out.vertices[..., 2].double().numpy())
            joints.append(out.joints.double().numpy())
    return np.concatenate(heights), np.concatenate(joints)


def floor_lift(clip: MotionClip, body: BodyModel) -> np.ndarray:
    """(T,) how far (m) each frame must rise so that no vertex is below the floor (z = 0): 0 where
    none is."""
    return np.maximum(-posed_heights(clip, body)[0].min(1), 0.0)


def sole_heights(clip: MotionClip, body: BodyModel, batch: int = 256, posed: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Per frame: (T, 2) height of each foot's lowest vertex (left, right; ``foot_vertices``),
    (T, 2) horizontal speed of each ankle (m/s), (T,) lowest vertex height. ``posed``: the clip's
    ``posed_heights`` where the caller has them."""
    heights, joints = posed if posed is not None else posed_heights(clip, body, batch)
    soles = np.stack([heights[:, foot].min(1) for foot in foot_vertices(body)], 1)
    return soles, ankle_speed(joints, clip.fps), heights.min(1)


def heel_above_toes(heights: np.ndarray, body: BodyModel) -> np.ndarray:
    """(T, 2) height of each foot's lowest heel vertex (skinned mostly to the ankle) above its lowest
    toe vertex, from (T, V) vertex heights (``posed_heights``), metres: about 0 where a foot stands flat."""
    owner = body.weights.argmax(1).numpy()
    return np.stack(
        [heights[:, owner == ankle].min(1) - heights[:, owner == toe].min(1) for ankle, toe in FOOT_JOINTS], 1
    )


def foot_contacts(soles: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """(T, 2) bool: the foot is still and its sole among the clip's low ones (within ``CONTACT_BAND``
    of the 5th percentile of all sole heights)."""
    return (speed < CONTACT_SPEED) & (soles < np.percentile(soles, 5) + CONTACT_BAND)


def floor_height(soles: np.ndarray, speed: np.ndarray, lowest: np.ndarray, method: str) -> float:
    """The floor's height under a motion (``ground``) from its (T, 2) sole heights, (T, 2) ankle
    speeds and (T,) lowest vertex heights."""
    if method not in ("lowest", "contacts"):
        raise ValueError(f"unknown grounding {method!r}: lowest or contacts")
    contact = foot_contacts(soles, speed) if method == "contacts" else np.zeros(1, dtype=bool)
    return float(np.median(soles[contact])) if contact.any() else float(lowest.min())


def ground(clip: MotionClip, body: BodyModel, method: str = "lowest") -> MotionClip:
    """Shift the clip vertically onto the floor z = 0. ``lowest``: its lowest vertex over all
    frames touches it; ``contacts``: the soles of the feet where they stand still (``foot_contacts``)
    rest on it (median height), so that one frame with a hand or knee below the feet (a crouch,
    a capture glitch) does not float the rest; ``lowest`` where no foot ever stands still."""
    trans = clip.trans.copy()
    trans[:, 2] -= floor_height(*sole_heights(clip, body), method)
    clip.trans = trans
    return clip
