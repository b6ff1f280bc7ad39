"""Operations on clips: resampling (slerp), mirroring, speed warp, heading, offsets, shapes, blends,
upper over lower body, arm variants."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.body.skeleton import MIRROR
from livehps.motion.clip import MotionClip
from livehps.motion.limits import clamp_to_limits
from livehps.motion.retarget import floor_lift, ground

# SMPL joints of the upper body (spine, neck, head, collars, arms, hands): ``layer`` takes them
# from one clip; the pelvis (global orientation), legs, feet and path come from the other
UPPER_BODY = (3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23)


def _slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Quaternion slerp, (..., 4) xyzw, alpha broadcast over the last axis."""
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot).clip(max=1.0)
    angle = np.arccos(dot)
    sin = np.sin(angle)
    small = sin < 1e-8
    w0 = np.where(small, 1 - alpha, np.sin((1 - alpha) * angle) / np.where(small, 1, sin))
    w1 = np.where(small, alpha, np.sin(alpha * angle) / np.where(small, 1, sin))
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def resample(clip: MotionClip, fps: float) -> MotionClip:
    """Resample to ``fps`` Hz over the clip's span: slerp for rotations, linear for translation."""
    span = (clip.n_frames - 1) / clip.fps
    times = np.arange(0.0, span + 1e-9, 1.0 / fps)
    position = times * clip.fps
    lower = np.clip(np.floor(position).astype(int), 0, clip.n_frames - 1)
    upper = np.clip(lower + 1, 0, clip.n_frames - 1)
    alpha = (position - lower)[:, None]
    quats = Rotation.from_rotvec(clip.poses.reshape(-1, 3)).as_quat().reshape(clip.n_frames, 24, 4)
    blended = _slerp(quats[lower], quats[upper], alpha[:, :, None])
    poses = Rotation.from_quat(blended.reshape(-1, 4)).as_rotvec().reshape(len(times), 24, 3)
    trans = (1 - alpha) * clip.trans[lower] + alpha * clip.trans[upper]
    return replace(clip, poses=poses, trans=trans, fps=float(fps))


def mirror(clip: MotionClip, body: BodyModel) -> MotionClip:
    """Left-right mirror across the world plane x = 0: swap joints, reflect rotations.

    A reflection M = diag(-1, 1, 1) turns a rotation R into M R M, whose axis-angle is
    (x, -y, -z); SMPL's rest frames all align with its canonical axes, so this holds for every
    local rotation and, world and canonical x being the same axis, for the global orientation.
    """
    poses = clip.poses[:, list(MIRROR)] * np.array([1.0, -1.0, -1.0])
    pelvis_rest = body.J_template[0].double().numpy()
    pelvis = clip.trans + pelvis_rest
    pelvis[:, 0] *= -1
    return replace(clip, poses=poses, trans=pelvis - pelvis_rest, name=f"{clip.name}_mirror")


def rotate_heading(clip: MotionClip, body: BodyModel, yaw: float) -> MotionClip:
    """Rotate the whole clip about the world Z axis through the origin by ``yaw`` radians."""
    rotation = Rotation.from_euler("z", yaw)
    poses = clip.poses.copy()
    poses[:, 0] = (rotation * Rotation.from_rotvec(poses[:, 0])).as_rotvec()
    pelvis_rest = body.J_template[0].double().numpy()
    trans = rotation.apply(clip.trans + pelvis_rest) - pelvis_rest
    return replace(clip, poses=poses, trans=trans)


def offset_path(clip: MotionClip, offset: np.ndarray) -> MotionClip:
    """Shift the root path by (3,) metres."""
    return replace(clip, trans=clip.trans + np.asarray(offset, dtype=np.float64))


def speed_warp(clip: MotionClip, factor: float) -> MotionClip:
    """Play ``factor`` times faster (same output rate): resample a time-scaled copy."""
    fast = replace(clip, fps=clip.fps * factor)
    return replace(resample(fast, clip.fps), name=f"{clip.name}_x{factor:.2f}")


def with_shape(clip: MotionClip, body: BodyModel, betas: np.ndarray) -> MotionClip:
    """Same motion on another body shape, re-grounded (feet height changes with shape)."""
    padded = np.zeros(10)
    padded[: len(betas)] = betas
    return ground(replace(clip, betas=padded, trans=clip.trans.copy()), body)


def sample_betas(rng: np.random.Generator, n_betas: int = 10, sigma: float = 1.0, clip_at: float = 2.5) -> np.ndarray:
    """Shape from the body model's own prior (betas ~ N(0, sigma^2), clipped)."""
    return np.clip(rng.normal(0.0, sigma, n_betas), -clip_at, clip_at)


def blend(first: MotionClip, second: MotionClip, body: BodyModel, frames: int = 10) -> MotionClip:
    """Transition: ``second`` re-headed and moved to continue ``first``, cross-faded over ``frames``."""
    if first.fps != second.fps:
        second = resample(second, first.fps)
    yaw = _heading(first.poses[-1, 0]) - _heading(second.poses[0, 0])
    second = rotate_heading(second, body, yaw)
    shift = first.trans[-1] - second.trans[0]
    shift[2] = 0.0
    second = offset_path(second, shift)
    frames = min(frames, first.n_frames, second.n_frames)
    alpha = np.linspace(0.0, 1.0, frames)[:, None]
    qa = Rotation.from_rotvec(first.poses[-frames:].reshape(-1, 3)).as_quat().reshape(frames, 24, 4)
    qb = Rotation.from_rotvec(second.poses[:frames].reshape(-1, 3)).as_quat().reshape(frames, 24, 4)
    mixed = Rotation.from_quat(_slerp(qa, qb, alpha[:, :, None]).reshape(-1, 4)).as_rotvec().reshape(frames, 24, 3)
    mixed_trans = (1 - alpha) * first.trans[-frames:] + alpha * second.trans[:frames]
    poses = np.concatenate([first.poses[:-frames], mixed, second.poses[frames:]])
    trans = np.concatenate([first.trans[:-frames], mixed_trans, second.trans[frames:]])
    return replace(first, poses=poses, trans=trans, name=f"{first.name}+{second.name}", source="blend")


def _heading(global_orient: np.ndarray) -> float:
    """Yaw (radians) of the body's facing direction (canonical +Z) in the world."""
    facing = Rotation.from_rotvec(global_orient).apply([0.0, 0.0, 1.0])
    return float(np.arctan2(facing[1], facing[0]))


def layer(lower: MotionClip, upper: MotionClip, body: BodyModel, speed: float = 1.0, offset_s: float = 0.0,
          max_seconds: float = 10.0) -> MotionClip:  # fmt: skip
    """``lower``'s pelvis, legs and path with ``upper``'s spine, head and arms (``UPPER_BODY``),
    at ``lower``'s rate, over its first ``max_seconds``. ``upper`` plays ``speed`` times as fast
    from ``offset_s`` seconds in, looping; its local rotations ride on ``lower``'s pelvis. A frame
    where the new upper body reaches below the floor (a hand down while the legs crouch) is lifted
    onto it. Named ``<lower>+<upper>`` (a clip of two groups: ``coverage.leave_one_out``)."""
    n_frames = min(lower.n_frames, max(1, int(round(max_seconds * lower.fps))))
    times = offset_s + np.arange(n_frames) / lower.fps * speed
    position = np.mod(times * upper.fps, upper.n_frames)
    before = np.floor(position).astype(int) % upper.n_frames
    after = (before + 1) % upper.n_frames
    alpha = (position - np.floor(position))[:, None, None]
    quats = Rotation.from_rotvec(upper.poses[:, UPPER_BODY].reshape(-1, 3)).as_quat().reshape(upper.n_frames, -1, 4)
    mixed = _slerp(quats[before], quats[after], alpha)
    poses = lower.poses[:n_frames].copy()
    poses[:, UPPER_BODY] = Rotation.from_quat(mixed.reshape(-1, 4)).as_rotvec().reshape(n_frames, -1, 3)
    clip = replace(lower, poses=poses, trans=lower.trans[:n_frames].copy(), name=f"{lower.name}+{upper.name}",
                   source="layered", licence=f"{lower.licence}; {upper.licence}")  # fmt: skip
    clip.trans[:, 2] += floor_lift(clip, body)
    return clip


# ``vary_arms``: the collars, shoulders and elbows and the spread (rad, the offsets' standard
# deviation) of each one's smooth random offset; an elbow's offset turns mostly about its hinge (y)
ARM_SPREAD_RAD = {13: 0.15, 14: 0.15, 16: 0.35, 17: 0.35, 18: 0.4, 19: 0.4}
ELBOWS = (18, 19)


def vary_arms(clip: MotionClip, body: BodyModel, seed: int, scale: float = 1.0, period_s: float = 0.8) -> MotionClip:
    """``clip`` with another carriage of the arms: each collar, shoulder and elbow turned by a
    smooth random offset (Gaussian noise smoothed over ``period_s`` seconds, ``ARM_SPREAD_RAD`` x
    ``scale`` standard deviation; an elbow's mostly about its hinge), the arm joints then clamped
    into the generation limits; every other joint and the path unchanged, but lifted onto the floor
    where a hand now reaches below it. Named ``<clip>~arms<seed>`` (its parent's group in
    ``synth.run.clip_group``). Arm poses that no capture holds: real everyday clips' arms are the
    widest gap of the library's coverage (docs/motion.md)."""
    rng = np.random.default_rng(seed)
    sigma = max(1.0, period_s * clip.fps)
    poses = clip.poses.copy()
    joints = list(ARM_SPREAD_RAD)
    for joint, spread in ARM_SPREAD_RAD.items():
        offset = gaussian_filter1d(rng.normal(size=(clip.n_frames, 3)), sigma, axis=0, mode="wrap")
        offset *= scale * spread / (offset.std(0, keepdims=True) + 1e-12)
        if joint in ELBOWS:
            offset[:, [0, 2]] *= 0.2
        poses[:, joint] = (Rotation.from_rotvec(poses[:, joint]) * Rotation.from_rotvec(offset)).as_rotvec()
    poses[:, joints] = clamp_to_limits(poses)[:, joints]
    varied = replace(clip, poses=poses, trans=clip.trans.copy(), name=f"{clip.name}~arms{seed}", source="arms")
    varied.trans[:, 2] += floor_lift(varied, body)
    return varied
