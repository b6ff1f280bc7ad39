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
from livehps.body.skeleton import PARENTS
from livehps.motion.clip import MotionClip

# each SMPL joint's main child (the bone whose direction is matched)
MAIN_CHILD = {0: 3, 3: 6, 6: 9, 9: 12, 12: 15, 1: 4, 4: 7, 7: 10, 2: 5, 5: 8, 8: 11,
              13: 16, 16: 18, 18: 20, 20: 22, 14: 17, 17: 19, 19: 21, 21: 23}  # fmt: skip
SPINE = (3, 6, 9)
# Y-up frames (SMPL canonical, DeepMimic, BVH) -> the Z-up world: +90 degrees about X.
Y_UP_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True).as_matrix()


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


def retarget(source: SourceMotion, mapping: dict[int, str], body: BodyModel, name: str, source_label: str,
             licence: str) -> MotionClip:  # fmt: skip
    """Source motion -> SMPL clip on ``body`` (betas 0), grounded so the lowest vertex is at z=0."""
    index = {n: i for i, n in enumerate(source.names)}
    smpl_rest = body.J_template.detach().double().numpy()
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
    poses = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(n_frames, 24, 3)
    # pelvis path, scaled by leg length so that steps fit the body
    positions = source.positions()
    hip, ankle = index[mapping[1]], index[mapping[7]]
    source_leg = np.linalg.norm(source.rest_positions[hip] - source.rest_positions[index[mapping[4]]]) + np.linalg.norm(
        source.rest_positions[index[mapping[4]]] - source.rest_positions[ankle]
    )
    smpl_leg = np.linalg.norm(smpl_rest[1] - smpl_rest[4]) + np.linalg.norm(smpl_rest[4] - smpl_rest[7])
    pelvis = positions[:, index[mapping[0]]] * (smpl_leg / source_leg)
    trans = pelvis - smpl_rest[0]
    clip = MotionClip(poses=poses, trans=trans, fps=source.fps, name=name, source=source_label, licence=licence)
    return ground(clip, body)


def lowest_vertex_height(clip: MotionClip, body: BodyModel, batch: int = 256) -> np.ndarray:
    """(T,) height (z) of the lowest body vertex in each frame, metres."""
    heights = []
    betas = torch.as_tensor(clip.betas[None], dtype=body.v_template.dtype)
    with torch.no_grad():
        for start in range(0, clip.n_frames, batch):
            stop = min(start + batch, clip.n_frames)
            out = body(
                torch.as_tensor(clip.poses[start:stop], dtype=body.v_template.dtype),
                betas.expand(stop - start, -1),
                torch.as_tensor(clip.trans[start:stop], dtype=body.v_template.dtype),
            )
            heights.append(out.vertices[..., 2].amin(1).double().numpy())
    return np.concatenate(heights)


def ground(clip: MotionClip, body: BodyModel) -> MotionClip:
    """Shift the clip vertically so that its lowest vertex over all frames touches z = 0."""
    trans = clip.trans.copy()
    trans[:, 2] -= lowest_vertex_height(clip, body).min()
    clip.trans = trans
    return clip
