"""Everyday activities, generated from a seed: what people do in front of a LiDAR (issue 16).

One clip (``everyday_clip``, ~30 s at 10 Hz) chains segments with ``ops.blend``:

- **locomotion**: walk or run (``procedural.locomotion``: curved paths, speed changes, planted
  stance feet), each segment in its own upper-body style (torso lean, arm carriage), with a
  gesture layered over the upper body on some segments (wave, point, phone to the ear, carry with
  both arms, look around);
- **actions** on the spot: a random script of key poses (stand, crouch, squat, kneel, sit, lunge,
  bend to pick up, reach up / forward, wave, point, look around, kick, jump), each drawn with
  random depth and angles within the joint limits, eased from one to the next and held with a
  little sway. The pelvis is placed so that the lowest vertex stays on the floor and the standing
  foot (the lower ankle) stays where it was planted, which also keeps the body over its support;
  a jump leaves the floor on a ballistic arc.

Key poses are written as intrinsic XYZ Euler degrees of SMPL's local joints (``limits.py``'s
convention: left side given, the right mirrored as (x, -y, -z)); every generated pose is clamped
into ``limits.LIMITS_DEG``. Not generated: side and backward steps, steps up, sitting on objects
(the scene has none to sit on).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.body import JOINT_NAMES, BodyModel
from livehps.motion import procedural
from livehps.motion.clip import MotionClip
from livehps.motion.limits import clamp_to_limits
from livehps.motion.ops import _slerp, blend
from livehps.motion.retarget import posed_heights

FPS = 10.0  # the LiDAR rate: the library is used at 10 Hz (a clip costs ~3x more at 30 Hz)
LICENCE = procedural.LICENCE
JOINT = {name: index for index, name in enumerate(JOINT_NAMES)}
UPPER = [JOINT[n] for n in JOINT_NAMES if n.split("_")[-1] in ("collar", "shoulder", "elbow", "wrist", "hand")]


def _n(rng: np.random.Generator, low_s: float, high_s: float) -> int:
    """A random number of frames between ``low_s`` and ``high_s`` seconds (at least 1)."""
    return max(1, int(round(rng.uniform(low_s, high_s) * FPS)))


def _side(name: str, xyz: tuple[float, float, float], side: str) -> tuple[str, tuple[float, float, float]]:
    x, y, z = xyz
    return (f"left_{name}", (x, y, z)) if side == "left" else (f"right_{name}", (x, -y, -z))


def key_pose(rng: np.random.Generator, kind: str, side: str | None = None) -> dict[str, tuple[float, float, float]]:
    """Joint name -> XYZ Euler degrees of one randomly drawn key pose of ``kind`` (one-sided kinds
    on ``side``, random if None)."""
    u = lambda low, high: float(rng.uniform(low, high))  # noqa: E731
    side = side or ("left" if rng.random() < 0.5 else "right")
    other = "right" if side == "left" else "left"
    angles: dict[str, tuple[float, float, float]] = {}

    def both(name: str, xyz) -> None:
        for s in ("left", "right"):
            key, value = _side(name, xyz, s)
            angles[key] = value

    def one(name: str, xyz, which: str = side) -> None:
        key, value = _side(name, xyz, which)
        angles[key] = value

    both("shoulder", (0, u(-10, 10), u(-80, -62)))
    both("elbow", (0, u(-25, -5), 0))
    if kind in ("crouch", "squat", "sit"):
        depth = {"crouch": u(0.6, 1.0), "squat": u(0.5, 0.9), "sit": 1.0}[kind]
        hip, knee = -100 * depth, 125 * depth
        if kind == "sit":
            hip, knee = -u(75, 95), u(80, 100)
        both("hip", (hip, 0, u(0, 12)))
        both("knee", (knee, 0, 0))
        both("ankle", (-(hip + knee) * 0.9, 0, 0))
        angles["spine1"] = (u(10, 30), 0, 0)
        angles["spine2"] = (u(0, 15), 0, 0)
        reach = u(20, 80) if kind != "sit" else u(0, 30)
        both("shoulder", (0, -reach, u(-70, -30)))
        both("elbow", (0, u(-60, -10), 0))
    elif kind == "kneel":
        one("hip", (-u(80, 95), 0, 0))
        one("knee", (u(80, 100), 0, 0))
        one("ankle", (u(-5, 10), 0, 0))
        one("hip", (u(-10, 10), 0, 0), other)
        one("knee", (u(85, 100), 0, 0), other)
        one("ankle", (u(25, 40), 0, 0), other)
        angles["spine1"] = (u(0, 20), 0, 0)
    elif kind == "lunge":
        one("hip", (-u(45, 70), 0, 0))
        one("knee", (u(60, 90), 0, 0))
        one("ankle", (-u(10, 25), 0, 0))
        one("hip", (u(15, 30), 0, 0), other)
        one("knee", (u(20, 45), 0, 0), other)
        one("ankle", (u(0, 20), 0, 0), other)
    elif kind == "pick_up":
        bend = u(25, 30)
        for name in ("spine1", "spine2", "spine3"):
            angles[name] = (bend, 0, 0)
        both("hip", (-u(15, 45), 0, 0))
        both("knee", (u(10, 50), 0, 0))
        one("shoulder", (0, -u(40, 80), u(-75, -50)))
        angles["neck"] = (-u(0, 20), 0, 0)
    elif kind == "reach_up":
        both("shoulder", (0, u(-20, 0), u(40, 80)))
        both("elbow", (0, u(-20, 0), 0))
        angles["spine3"] = (-u(0, 10), 0, 0)
        angles["neck"] = (-u(10, 30), 0, 0)
    elif kind == "reach_forward":
        one("shoulder", (0, -u(60, 95), u(-20, 10)))
        one("elbow", (0, -u(0, 20), 0))
        angles["spine1"] = (u(0, 20), u(-15, 15), 0)
    elif kind == "wave":
        one("shoulder", (0, -u(0, 30), u(30, 60)))
        one("elbow", (0, -u(60, 110), 0))
    elif kind == "point":
        one("shoulder", (0, -u(50, 90), u(-10, 25)))
        one("elbow", (0, -u(0, 10), 0))
        angles["neck"] = (0, u(-30, 30), 0)
    elif kind == "look_around":
        angles["neck"] = (u(-15, 15), u(-55, 55), 0)
        angles["head"] = (u(-15, 15), u(-30, 30), 0)
        angles["spine3"] = (0, u(-20, 20), 0)
    elif kind == "kick":
        one("hip", (-u(50, 85), 0, 0))
        one("knee", (u(0, 30), 0, 0))
        one("ankle", (u(10, 30), 0, 0))
        angles["spine1"] = (-u(0, 15), 0, 0)
        both("shoulder", (0, u(-30, 10), u(-60, -30)))
    elif kind == "jump_crouch":
        both("hip", (-u(45, 70), 0, 0))
        both("knee", (u(60, 95), 0, 0))
        both("ankle", (-u(15, 25), 0, 0))
        both("shoulder", (0, u(20, 50), u(-75, -55)))
        angles["spine1"] = (u(15, 30), 0, 0)
    elif kind == "jump_air":
        both("hip", (-u(0, 20), 0, 0))
        both("knee", (u(0, 30), 0, 0))
        both("ankle", (u(20, 35), 0, 0))
        both("shoulder", (0, -u(20, 60), u(-20, 40)))
    elif kind != "stand":
        raise ValueError(f"unknown key pose {kind!r}")
    return angles


def pose_array(angles: dict[str, tuple[float, float, float]]) -> np.ndarray:
    """Joint name -> XYZ Euler degrees -> (24, 3) axis-angle (unnamed joints at rest)."""
    euler = np.zeros((24, 3))
    for name, xyz in angles.items():
        euler[JOINT[name]] = xyz
    return Rotation.from_euler("XYZ", euler, degrees=True).as_rotvec()


def _ease(n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return t * t * (3 - 2 * t)


def _interpolate(keys: list[np.ndarray], durations: list[int], holds: list[int]) -> np.ndarray:
    """(24, 3) key poses -> (T, 24, 3): each held ``holds[k]`` frames, eased into the next over
    ``durations[k]`` frames (slerp per joint)."""
    quats = [Rotation.from_rotvec(key).as_quat() for key in keys]
    frames = []
    for k, quat in enumerate(quats):
        frames += [quat] * holds[k]
        if k + 1 < len(quats):
            alpha = _ease(durations[k])[:, None, None]
            frames += list(_slerp(np.broadcast_to(quat, (durations[k], 24, 4)), np.broadcast_to(quats[k + 1],
                                  (durations[k], 24, 4)), alpha))  # fmt: skip
    quat = np.stack(frames)
    return Rotation.from_quat(quat.reshape(-1, 4)).as_rotvec().reshape(len(quat), 24, 3)


def _sway(rng: np.random.Generator, n_frames: int, degrees: float = 3.0) -> np.ndarray:
    """(T, 24, 3) small smooth Euler offsets (degrees) of the spine, neck, head and arms: nobody stands still."""
    sway = np.zeros((n_frames, 24, 3))
    joints = [JOINT[n] for n in ("spine1", "spine2", "spine3", "neck", "head")] + UPPER
    noise = procedural._smooth_noise(rng, n_frames, len(joints) * 3, 0.8 * FPS).reshape(n_frames, -1, 3)
    sway[:, joints] = degrees * noise
    return sway


def _add_euler(poses: np.ndarray, euler_deg: np.ndarray) -> np.ndarray:
    """Axis-angle ``poses`` with XYZ Euler offsets (degrees) added; the middle angle kept inside
    +-85 degrees (``procedural.GENERATION_MIDDLE_AXIS_DEG``: no Euler ambiguity at the limits)."""
    angles = Rotation.from_rotvec(poses.reshape(-1, 3)).as_euler("XYZ", degrees=True) + euler_deg.reshape(-1, 3)
    middle = procedural.GENERATION_MIDDLE_AXIS_DEG
    angles[:, 1] = angles[:, 1].clip(-middle, middle)
    return Rotation.from_euler("XYZ", angles, degrees=True).as_rotvec().reshape(poses.shape)


def place_on_floor(poses: np.ndarray, body: BodyModel, flight: np.ndarray | None = None) -> np.ndarray:
    """(T, 3) SMPL trans for upright ``poses`` (root included): the lowest vertex on z = 0 (plus
    ``flight`` (T,) metres: a jump), and the lower ankle kept where it was planted."""
    n_frames = len(poses)
    heights, joints = posed_heights(MotionClip(poses, np.zeros((n_frames, 3)), FPS, name="placing"), body)
    lowest = heights.min(1)
    ankles = joints[:, [JOINT["left_ankle"], JOINT["right_ankle"]]]
    trans = np.zeros((n_frames, 3))
    trans[:, 2] = -lowest + (0.0 if flight is None else flight)
    support = int(np.argmin(ankles[0, :, 2]))
    anchor = ankles[0, support, :2].copy()
    for t in range(n_frames):
        lower = int(np.argmin(ankles[t, :, 2]))
        if lower != support and ankles[t, lower, 2] + 0.02 < ankles[t, support, 2]:
            anchor = ankles[t, lower, :2] + trans[t - 1, :2] if t else anchor  # the new foot is planted where it is
            support = lower
        trans[t, :2] = anchor - ankles[t, support, :2]
    return trans


ACTIONS = ("crouch", "squat", "sit", "kneel", "lunge", "pick_up", "reach_up", "reach_forward", "wave", "point",
           "look_around", "kick", "jump")  # fmt: skip


def action_segment(rng: np.random.Generator, body: BodyModel, seconds: float) -> MotionClip:
    """Actions on the spot for about ``seconds``: stand -> action -> stand -> ..., at a fixed heading."""
    keys, holds, durations, flight_frames = [pose_array(key_pose(rng, "stand"))], [_n(rng, 0.2, 0.7)], [], []
    while sum(holds) + sum(durations) < seconds * FPS:
        action = ACTIONS[int(rng.integers(len(ACTIONS)))]
        if action == "jump":
            for kind, hold, move in (("jump_crouch", 0.1, 0.35), ("jump_air", 0.0, 0.2), ("jump_crouch", 0.15, 0.2)):
                durations.append(max(1, round(move * FPS)))
                keys.append(pose_array(key_pose(rng, kind)))
                holds.append(round(hold * FPS))
            air = len(keys) - 2  # key k is held from frame sum(holds[:k]) + sum(durations[:k])
            flight_frames.append(sum(holds[:air]) + sum(durations[:air]))
        else:
            durations.append(_n(rng, 0.6, 1.2))
            keys.append(pose_array(key_pose(rng, action)))
            holds.append(_n(rng, 0.3, 2.0))
        durations.append(_n(rng, 0.6, 1.2))
        keys.append(pose_array(key_pose(rng, "stand")))
        holds.append(_n(rng, 0.2, 1.0))
    poses = _interpolate(keys, durations, holds)
    poses = _add_euler(poses, _sway(rng, len(poses)))
    poses = clamp_to_limits(poses)
    poses[:, 0] = procedural._upright_root(np.full(len(poses), rng.uniform(-np.pi, np.pi)))
    flight = np.zeros(len(poses))
    for peak in flight_frames:  # ballistic: h(t) = h_max (1 - ((t - peak) / half)^2) over the air pose's +-half frames
        half, height = max(1, round(0.2 * FPS)), rng.uniform(0.15, 0.35)
        t = np.arange(max(peak - half, 0), min(peak + half + 1, len(poses)))
        flight[t] = height * np.clip(1 - ((t - peak) / half) ** 2, 0, None)
    trans = place_on_floor(poses, body, flight)
    return MotionClip(poses, trans, FPS, name="actions", source="procedural", licence=LICENCE)


GESTURES = ("wave", "point", "phone", "carry", "look_around")


def layer_gesture(rng: np.random.Generator, clip: MotionClip) -> MotionClip:
    """``clip`` (locomotion) with one gesture over its arms or head, eased in and out."""
    gesture = GESTURES[int(rng.integers(len(GESTURES)))]
    if gesture == "phone":
        side = "left" if rng.random() < 0.5 else "right"
        angles = dict([_side("shoulder", (0, -rng.uniform(30, 60), rng.uniform(-60, -30)), side),
                       _side("elbow", (0, -rng.uniform(120, 150), 0), side)])  # fmt: skip
    elif gesture == "carry":
        angles = {}
        for s in ("left", "right"):
            angles.update(dict([_side("shoulder", (0, -rng.uniform(20, 50), rng.uniform(-70, -50)), s),
                                _side("elbow", (0, -rng.uniform(70, 100), 0), s)]))  # fmt: skip
    else:  # one arm (or the head) from the key pose; the other arm keeps swinging
        side = "left" if rng.random() < 0.5 else "right"
        keep = ("neck", "head", "spine3") if gesture == "look_around" else (f"{side}_shoulder", f"{side}_elbow", "neck")
        angles = {k: v for k, v in key_pose(rng, gesture, side).items() if k in keep}
    target = pose_array(angles)
    joints = [JOINT[name] for name in angles]
    n_frames = clip.n_frames
    start = int(rng.integers(0, max(n_frames // 3, 1)))
    stop = int(rng.integers(min(start + int(2 * FPS), n_frames), n_frames + 1))
    weight = np.zeros(n_frames)
    ramp = min(int(0.6 * FPS), max((stop - start) // 2, 1))
    weight[start:stop] = 1.0
    weight[start : start + ramp] = _ease(ramp)
    weight[max(stop - ramp, start) : stop] = _ease(len(weight[max(stop - ramp, start) : stop]))[::-1]
    poses = clip.poses.copy()
    quat = Rotation.from_rotvec(poses[:, joints].reshape(-1, 3)).as_quat().reshape(n_frames, len(joints), 4)
    goal = np.broadcast_to(Rotation.from_rotvec(target[joints]).as_quat(), quat.shape)
    poses[:, joints] = Rotation.from_quat(_slerp(quat, goal, weight[:, None, None]).reshape(-1, 4)).as_rotvec().reshape(
        n_frames, len(joints), 3)  # fmt: skip
    poses[:, 1:] = clamp_to_limits(poses)[:, 1:]
    return replace(clip, poses=poses)


def restyle(rng: np.random.Generator, clip: MotionClip) -> MotionClip:
    """``clip`` (locomotion) with a random style over its upper body, constant over the segment:
    torso lean, arm carriage (elbow bend, arms out or in, forward or back), head pitch; the legs
    and so the planted feet stay as they are."""
    offsets = np.zeros((24, 3))
    offsets[JOINT["spine1"], 0] = rng.uniform(-5, 15)
    offsets[JOINT["spine2"], 0] = rng.uniform(-5, 10)
    offsets[JOINT["neck"], 0] = rng.uniform(-10, 10)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        offsets[JOINT[f"{side}_elbow"], 1] = -sign * rng.uniform(0, 70)
        offsets[JOINT[f"{side}_shoulder"], 1] = sign * rng.uniform(-15, 15)
        offsets[JOINT[f"{side}_shoulder"], 2] = sign * rng.uniform(-10, 20)
    poses = clip.poses.copy()
    poses[:, 1:] = _add_euler(poses[:, 1:], np.broadcast_to(offsets[1:], poses[:, 1:].shape))
    poses[:, 1:] = clamp_to_limits(poses)[:, 1:]
    return replace(clip, poses=poses)


def everyday_clip(seed: int, body: BodyModel, seconds: float = 30.0) -> MotionClip:
    """One clip of at least ``seconds`` of everyday activity (10 Hz), deterministic from ``seed``."""
    rng = np.random.default_rng(seed)
    clip: MotionClip | None = None
    while clip is None or clip.duration < seconds:
        if rng.random() < 0.55:
            gait = "walk" if rng.random() < 0.7 else "run"
            segment = procedural.locomotion(int(rng.integers(2**31)), body, seconds=float(rng.uniform(3, 8)), fps=FPS,
                                            gait=gait)  # fmt: skip
            segment = restyle(rng, segment)
            if rng.random() < 0.5:
                segment = layer_gesture(rng, segment)
        else:
            segment = action_segment(rng, body, float(rng.uniform(4, 10)))
        clip = segment if clip is None else blend(clip, segment, body, frames=max(2, int(0.5 * FPS)))
    return replace(clip, name=f"everyday_{seed}", source="procedural", licence=LICENCE)
