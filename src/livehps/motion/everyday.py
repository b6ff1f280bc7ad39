"""Everyday activities, generated from a seed: what people do in front of a LiDAR (issue 16).

One clip (``everyday_clip``, ~30 s at 10 Hz) chains segments with ``ops.blend``:

- **locomotion**: walk or run (``procedural.locomotion``: curved paths, speed changes, planted
  stance feet) in a random gait style (``gait_style``: from a stiff walk to a bouncy one, from a
  jog to a sprint with a flight phase, a bent stance knee, the knee driven forward, arms swinging
  forward and back, the body leaning forward), a fifth of the walks backwards; each segment in
  its own upper-body style (torso lean, arm carriage), with a gesture layered over the upper body
  on some (wave, point, phone to the ear, carry with both arms, look around, dance arms, a
  boxing guard);
- **actions**: a random script of key poses (stand, crouch, squat, kneel, sit, lunge, bend to
  pick up, reach up / forward, wave, point, look around, jump, kicks (front, side, roundhouse,
  from a chambered knee, some spinning), boxing (a guard in a staggered stance, jabs, crosses,
  hooks, uppercuts), balances on one leg (some turning: a pirouette), dance (free arms, torso
  bend and twist, tendu, plie), side steps), each drawn with random depth and angles, eased from
  one to the next and held with a little sway. The pelvis is placed so that the lowest vertex
  stays on the floor and the standing foot (the lower ankle) stays where it was planted, which
  also keeps the body over its support and makes side steps travel; a jump leaves the floor on a
  ballistic arc.

Key poses are written as intrinsic XYZ Euler degrees of SMPL's local joints (``limits.py``'s
convention: left side given, the right mirrored as (x, -y, -z)); every generated pose is clamped
into ``limits.GENERATION_LIMITS_DEG``. Not generated: steps up, sitting on objects (the scene has
none to step or sit on).

Versions (``VERSIONS``; ``everyday_clip(version=)``, ``SynthConfig.everyday_version``): 4 as above;
5 varies every action key (``vary_key``: hips turned out or in, the standing knee bent under a
kick or a balance, the pelvis pitched and rolled) and gives half the runs a sprinter's ranges
(``gait_style``). Version 4 is kept: it made the shipped model's training motion.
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
from livehps.motion.retarget import floor_lift, posed_heights

VERSIONS = (4, 5)  # what a seed generates (cache key, ``SynthConfig.everyday_version``); 4 made the shipped data
LATEST = max(VERSIONS)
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
    elif kind in ("guard", "jab", "cross", "hook", "uppercut"):  # boxing; ``side`` is the punching arm
        for s in ("left", "right"):  # fists up in front, from a tight guard at the chin to a loose one
            one("shoulder", (u(-20, 50), -u(15, 70), u(-75, -40)), s)
            one("elbow", (0, -u(60, 145), 0), s)
        twist = (1.0 if side == "right" else -1.0) * u(10, 25)  # the punching shoulder comes forward
        if kind in ("jab", "cross"):
            one("shoulder", (u(-20, 20), -u(70, 85), u(-15, 10)))
            one("elbow", (0, -u(0, 20), 0))
        elif kind == "hook":
            one("shoulder", (u(-30, 0), -u(40, 70), u(-10, 15)))
            one("elbow", (0, -u(80, 110), 0))
            twist *= 1.5
        elif kind == "uppercut":
            one("shoulder", (u(-10, 30), -u(30, 60), u(-60, -30)))
            one("elbow", (0, -u(90, 130), 0))
        if kind != "guard":
            angles["spine2"] = (u(0, 10), twist, 0)
            angles["spine3"] = (0, twist / 2, 0)
    elif kind in ("front_kick", "side_kick", "roundhouse", "chamber"):  # ``side`` kicks
        lean = (1.0 if side == "left" else -1.0) * u(5, 25)  # the torso leans away from a sideways kick
        if kind == "front_kick":
            one("hip", (-u(70, 110), u(-10, 10), u(0, 15)))
            one("knee", (u(0, 25), 0, 0))
            angles["spine1"] = (-u(5, 25), 0, 0)
        elif kind == "side_kick":
            one("hip", (-u(10, 50), -u(0, 30), u(45, 75)))
            one("knee", (u(0, 30), 0, 0))
            angles["spine1"] = (0, 0, lean)
        elif kind == "roundhouse":
            one("hip", (-u(30, 70), -u(10, 40), u(40, 70)))
            one("knee", (u(10, 70), 0, 0))
            angles["spine1"] = (u(-10, 10), u(-20, 20), lean)
        else:
            one("hip", (-u(70, 100), 0, u(0, 40)))
            one("knee", (u(90, 130), 0, 0))
        one("ankle", (u(0, 35), 0, 0))
        one("knee", (u(5, 20), 0, 0), other)
        both("shoulder", (u(-20, 20), -u(20, 70), u(-70, -20)))
        both("elbow", (0, -u(30, 130), 0))
    elif kind == "balance":  # on the ``other`` leg, ``side`` raised (retire, attitude, a knee lift)
        one("hip", (-u(30, 95), u(-40, 20), u(0, 45)))
        one("knee", (u(50, 130), 0, 0))
        one("ankle", (u(0, 40), 0, 0))
        one("knee", (u(0, 15), 0, 0), other)
        _arms(rng, both, one)
    elif kind == "expressive":  # a dance key: free arms, torso bend and twist, one of four leg shapes
        anywhere = rng.random() < 0.5  # arms anywhere in the shoulder's range, or in front and to the sides
        for s in ("left", "right"):
            if anywhere:
                one("shoulder", (u(-100, 100), u(-85, 65), u(-100, 95)), s)
            else:
                one("shoulder", (u(-40, 40), u(-85, 40), u(-80, 85)), s)
            one("elbow", (0, -u(0, 140), 0), s)
            one("wrist", (u(-30, 30), u(-20, 20), u(-30, 30)), s)
        bend, twist, pitch = u(-12, 12), u(-12, 12), u(-10, 15)
        for name in ("spine1", "spine2", "spine3"):
            angles[name] = (pitch, twist, bend)
        angles["neck"] = (u(-20, 20), u(-30, 30), u(-15, 15))
        legs = rng.random()
        if legs < 0.3:  # tendu: one leg out straight, foot pointed
            one("hip", (u(-45, 30), 0, u(0, 35)))
            one("ankle", (u(20, 45), 0, 0))
            one("knee", (u(0, 15), 0, 0), other)
        elif legs < 0.6:  # plie: both knees bent over turned-out feet
            bent = u(20, 60)
            both("hip", (-bent * u(0.6, 0.9), -u(0, 30), u(5, 30)))
            both("knee", (bent, 0, 0))
            both("ankle", (-bent * 0.3, 0, 0))
        elif legs < 0.8:  # weight on one bent leg
            one("knee", (u(15, 40), 0, 0), other)
            one("hip", (-u(10, 35), 0, u(0, 15)), other)
    elif kind in ("side_lift", "wide", "trail_lift"):  # side steps towards ``side``
        if kind == "side_lift":
            one("hip", (-u(0, 10), 0, u(15, 30)))
            one("knee", (u(10, 30), 0, 0))
        elif kind == "wide":
            both("hip", (0, 0, u(8, 15)))
        else:
            one("hip", (-u(0, 10), 0, u(0, 8)), other)
            one("knee", (u(15, 35), 0, 0), other)
    elif kind != "stand":
        raise ValueError(f"unknown key pose {kind!r}")
    return angles


def _arms(rng: np.random.Generator, both, one) -> None:
    """Arms for a balance: out to the sides, raised above the head or rounded in front."""
    style = rng.random()
    if style < 0.4:
        both("shoulder", (0, rng.uniform(-25, 10), rng.uniform(-25, 20)))
        both("elbow", (0, -rng.uniform(0, 40), 0))
    elif style < 0.7:
        both("shoulder", (0, -rng.uniform(0, 30), rng.uniform(55, 85)))
        both("elbow", (0, -rng.uniform(0, 50), 0))
    else:
        both("shoulder", (0, -rng.uniform(50, 80), rng.uniform(-50, -20)))
        both("elbow", (0, -rng.uniform(30, 70), 0))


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


Step = tuple[dict, float, float, float, bool]  # key pose angles, move s, hold s, spin rad, airborne
BENT_KINDS = ("crouch", "squat", "sit", "kneel", "pick_up", "lunge")


def _turned(xyz: tuple[float, float, float] | None, tilt: Rotation, power: float = 1.0) -> tuple[float, float, float]:
    """The Euler triple (degrees) of tilt^-power * R(xyz): a child joint's local rotation that keeps
    its world direction (``power`` 1) or a share of it while its parent tilts by ``tilt``."""
    rotation = Rotation.from_euler("XYZ", xyz or (0.0, 0.0, 0.0), degrees=True)
    inverse = Rotation.from_rotvec(-power * tilt.as_rotvec())
    return tuple(float(a) for a in (inverse * rotation).as_euler("XYZ", degrees=True))


def vary_key(rng: np.random.Generator, angles: dict[str, tuple[float, float, float]], action: str
             ) -> dict[str, tuple[float, float, float]]:  # fmt: skip
    """Generator version 5's additions to one key pose of ``action`` (a new dict):

    - the hips turned out (or in) about the thigh: -10 to 25 degrees, each side +-5 more;
    - where one leg is free (a kick, a balance: its hip flexed or raised 30 degrees past the
      other's), the standing knee bent 5-45 degrees, the hip and ankle with it;
    - the pelvis tilted (``pelvis``: pitch about the body's left axis, roll about its forward
      axis): forward 5-35 degrees in bent poses (a hip hinge), -20 to 5 with the free leg's side
      raised 0-25 in kicks and balances, -8 to 15 / +-8 otherwise. The standing legs keep their
      direction in the world (their hips turn back by the tilt), the torso 30-100 % of it.
    """
    u = lambda low, high: float(rng.uniform(low, high))  # noqa: E731
    key = dict(angles)
    turnout = u(-10, 25)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        x, y, z = key.get(f"{side}_hip", (0.0, 0.0, 0.0))
        key[f"{side}_hip"] = (x, y + sign * (turnout + u(-5, 5)), z)
    raised = {side: max(-key[f"{side}_hip"][0], abs(key[f"{side}_hip"][2])) for side in ("left", "right")}
    free = next((side for side, other in (("left", "right"), ("right", "left")) if raised[side] > raised[other] + 30),
                None)  # fmt: skip
    standing = [s for s in ("left", "right") if s != free]
    if free is not None:
        (stand,) = standing
        bend = u(5, 45)
        knee = key.get(f"{stand}_knee", (0.0, 0.0, 0.0))
        if knee[0] < bend:
            hip, ankle = key[f"{stand}_hip"], key.get(f"{stand}_ankle", (0.0, 0.0, 0.0))
            key[f"{stand}_knee"] = (bend, knee[1], knee[2])
            key[f"{stand}_hip"] = (hip[0] - 0.5 * (bend - knee[0]), hip[1], hip[2])
            key[f"{stand}_ankle"] = (ankle[0] - 0.4 * (bend - knee[0]), ankle[1], ankle[2])
        pitch, roll = u(-20, 5), (1.0 if free == "left" else -1.0) * u(0, 25)
    elif action in BENT_KINDS:
        pitch, roll = u(5, 35), u(-5, 5)
    else:
        pitch, roll = u(-8, 15), u(-8, 8)
    tilt = Rotation.from_euler("XYZ", (pitch, 0.0, roll), degrees=True)
    key["pelvis"] = (pitch, 0.0, roll)
    for side in standing:
        key[f"{side}_hip"] = _turned(key[f"{side}_hip"], tilt)
    key["spine1"] = _turned(key.get("spine1"), tilt, u(0.3, 1.0))
    return key


ACTION_WEIGHTS = {"crouch": 1.0, "squat": 1.0, "sit": 1.0, "kneel": 1.0, "lunge": 1.0, "pick_up": 1.0,
                  "reach_up": 1.0, "reach_forward": 1.0, "wave": 1.0, "point": 1.0, "look_around": 1.0,
                  "kick": 2.0, "jump": 1.0, "box": 2.0, "balance": 1.5, "dance": 3.0, "side_steps": 1.5}  # fmt: skip


def _script(rng: np.random.Generator, action: str) -> list[Step]:
    """The key poses of one action, from standing; the caller returns to standing after the last."""
    u = lambda low, high: float(rng.uniform(low, high))  # noqa: E731
    side = "left" if rng.random() < 0.5 else "right"
    if action == "jump":
        return [(key_pose(rng, "jump_crouch"), 0.35, 0.1, 0.0, False), (key_pose(rng, "jump_air"), 0.2, 0.0, 0.0, True),
                (key_pose(rng, "jump_crouch"), 0.2, 0.15, 0.0, False)]  # fmt: skip
    if action == "box":  # a guard in a staggered stance, then punches back to the guard
        lead = "left" if rng.random() < 0.5 else "right"
        rear, bend = ("right" if lead == "left" else "left"), u(10, 60)
        legs = dict([_side("hip", (-u(10, 25) - bend * 0.6, 0, u(0, 30)), lead), _side("knee", (bend, 0, 0), lead),
                     _side("hip", (u(5, 20) - bend * 0.6, 0, u(0, 30)), rear), _side("knee", (bend, 0, 0), rear),
                     _side("ankle", (-bend * 0.4, 0, 0), lead), _side("ankle", (-bend * 0.4, 0, 0), rear)])  # fmt: skip
        steps = [({**key_pose(rng, "guard"), **legs}, u(0.4, 0.7), u(0.2, 0.6), 0.0, False)]
        for _ in range(int(rng.integers(2, 7))):
            punch = ("jab", "cross", "hook", "uppercut")[int(rng.integers(4))]
            arm = "left" if rng.random() < 0.5 else "right"
            steps += [({**key_pose(rng, punch, arm), **legs}, u(0.15, 0.3), u(0.0, 0.1), 0.0, False),
                      ({**key_pose(rng, "guard"), **legs}, u(0.15, 0.3), u(0.1, 0.5), 0.0, False)]  # fmt: skip
        return steps
    if action == "kick":
        kind = ("kick", "front_kick", "side_kick", "roundhouse")[int(rng.integers(4))]
        spin = u(-np.pi, np.pi) if kind == "roundhouse" and rng.random() < 0.3 else 0.0  # a spinning kick
        return [(key_pose(rng, "chamber", side), u(0.3, 0.5), u(0.0, 0.1), spin / 2, False),
                (key_pose(rng, kind, side), u(0.15, 0.3), u(0.1, 0.5), spin / 2, False),
                (key_pose(rng, "chamber", side), u(0.2, 0.3), 0.0, 0.0, False)]  # fmt: skip
    if action == "balance":  # held on one leg, half of them spinning (a pirouette)
        spin = u(-2 * np.pi, 2 * np.pi) if rng.random() < 0.5 else 0.0
        return [(key_pose(rng, "balance", side), u(0.4, 0.9), u(0.5, 2.0), spin, False)]
    if action == "dance":
        return [(key_pose(rng, "expressive"), u(0.3, 0.8), u(0.0, 0.4), u(-np.pi, np.pi) if rng.random() < 0.2 else 0.0,
                 False) for _ in range(int(rng.integers(4, 11)))]  # fmt: skip
    if action == "side_steps":
        steps = []
        for _ in range(int(rng.integers(2, 6))):
            steps += [(key_pose(rng, kind, side), u(0.25, 0.45), u(0.0, 0.15), 0.0, False)
                      for kind in ("side_lift", "wide", "trail_lift", "stand")]  # fmt: skip
        return steps
    return [(key_pose(rng, action), u(0.6, 1.2), u(0.3, 2.0), 0.0, False)]


def action_segment(rng: np.random.Generator, body: BodyModel, seconds: float,
                   actions: dict[str, float] | None = None, version: int = LATEST) -> MotionClip:  # fmt: skip
    """Actions for about ``seconds``: stand -> action -> stand -> ..., drawn by ``actions``'
    weights (``ACTION_WEIGHTS``); the heading changes only where an action spins. ``version`` 5
    varies every key after the first (``vary_key``: turned-out hips, a bent standing knee, the pelvis tilted)."""
    keys, holds, spins = [pose_array(key_pose(rng, "stand"))], [_n(rng, 0.2, 0.7)], [0.0]
    durations, flight_frames = [], []
    actions = actions or ACTION_WEIGHTS
    names, weights = list(actions), np.array(list(actions.values()))
    while sum(holds) + sum(durations) < seconds * FPS:
        action = names[int(rng.choice(len(names), p=weights / weights.sum()))]
        back = (key_pose(rng, "stand"), rng.uniform(0.6, 1.2), rng.uniform(0.2, 1.0), 0.0, False)
        for angles, move, hold, spin, airborne in _script(rng, action) + [back]:
            if version >= 5:
                angles = vary_key(rng, angles, action)
            if airborne:  # key k is held from frame sum(holds[:k]) + sum(durations[:k]), after its move
                flight_frames.append(sum(holds) + sum(durations) + max(1, round(move * FPS)))
            durations.append(max(1, round(move * FPS)))
            keys.append(pose_array(angles))
            holds.append(round(hold * FPS))
            spins.append(spin)
    poses = _interpolate(keys, durations, holds)
    poses = _add_euler(poses, _sway(rng, len(poses)))
    poses = clamp_to_limits(poses)
    turn = np.zeros(len(poses))  # yaw change per frame: a key's spin spread over its move and hold
    frame = holds[0]
    for k in range(1, len(keys)):
        span = durations[k - 1] + holds[k]
        turn[frame : frame + span] = spins[k] / max(span, 1)
        frame += span
    yaw = rng.uniform(-np.pi, np.pi) + np.cumsum(turn)
    tilt = Rotation.from_rotvec(poses[:, 0])  # the keys' pelvis tilts (version 5; the identity before)
    poses[:, 0] = (Rotation.from_rotvec(procedural._upright_root(yaw)) * tilt).as_rotvec()
    flight = np.zeros(len(poses))
    for peak in flight_frames:  # ballistic: h(t) = h_max (1 - ((t - peak) / half)^2) over the air pose's +-half frames
        half, height = max(1, round(0.2 * FPS)), rng.uniform(0.15, 0.35)
        t = np.arange(max(peak - half, 0), min(peak + half + 1, len(poses)))
        flight[t] = height * np.clip(1 - ((t - peak) / half) ** 2, 0, None)
    trans = place_on_floor(poses, body, flight)
    return MotionClip(poses, trans, FPS, name="actions", source="procedural", licence=LICENCE)


GESTURES = ("wave", "point", "phone", "carry", "look_around", "expressive", "guard")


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
    elif gesture in ("expressive", "guard"):  # both arms from a dance key or a boxing guard
        keep = [f"{s}_{j}" for s in ("left", "right") for j in ("shoulder", "elbow", "wrist")]
        angles = {k: v for k, v in key_pose(rng, gesture).items() if k in keep}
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


def gait_style(rng: np.random.Generator, gait: str, version: int = LATEST) -> dict[str, float]:
    """Random ``procedural.locomotion`` style keywords (radians): walks from stiff to bouncy,
    runs from a jog to a sprint (a flight phase, a bent stance knee, heels kicked up, the knee
    driven forward, bent elbows swinging forward and back, the body leaning forward). ``version``
    5 gives half the runs a sprinter's ranges: the knee driven forward up to 74 degrees, the arms
    swinging up to 69, the trunk leaning up to 29."""
    u = lambda low, high: float(rng.uniform(low, high))  # noqa: E731
    if gait == "walk":
        return dict(stance_knee=u(0.0, 0.25), swing_knee=u(0.8, 1.25), elbow=u(0.1, 0.6), arm_swing=u(0.0, 0.8),
                    arm_pitch=u(0.1, 0.5), lean=u(0.0, 0.12), pelvis_pitch=u(0.0, 0.1))  # fmt: skip
    sprint = version >= 5 and rng.random() < 0.5  # v5: half the runs in a sprinter's ranges
    drive, swing, lean = (1.3, 1.2, 0.5) if sprint else (0.9, 1.0, 0.3)
    return dict(stance_share=u(0.3, 0.45), stance_knee=u(0.25, 0.6), swing_knee=u(1.2, 2.1), knee_drive=u(0.3, drive),
                elbow=u(0.9, 1.7), arm_swing=u(0.0, 0.8), arm_pitch=u(0.4, swing), lean=u(0.05, lean),
                pelvis_pitch=u(0.05, 0.35))  # fmt: skip


def backward(clip: MotionClip) -> MotionClip:
    """``clip`` played in reverse: a forward walk becomes a backward one (the same path, reversed)."""
    return replace(clip, poses=clip.poses[::-1].copy(), trans=clip.trans[::-1].copy())


def everyday_clip(seed: int, body: BodyModel, seconds: float = 30.0, version: int = LATEST) -> MotionClip:
    """One clip of at least ``seconds`` of everyday activity (10 Hz), deterministic from ``seed``
    and the generator ``version`` (``VERSIONS``: what changed is in the functions it names)."""
    if version not in VERSIONS:
        raise ValueError(f"unknown everyday generator version {version}: one of {list(VERSIONS)}")
    rng = np.random.default_rng(seed)
    clip: MotionClip | None = None
    while clip is None or clip.duration < seconds:
        if rng.random() < 0.5:
            gait = "walk" if rng.random() < 0.65 else "run"
            segment = procedural.locomotion(int(rng.integers(2**31)), body, seconds=float(rng.uniform(3, 8)), fps=FPS,
                                            gait=gait, foot_on_floor=True,
                                            **gait_style(rng, gait, version))  # fmt: skip
            if gait == "walk" and rng.random() < 0.2:
                segment = backward(segment)
            segment = restyle(rng, segment)
            if rng.random() < 0.5:
                segment = layer_gesture(rng, segment)
        else:
            segment = action_segment(rng, body, float(rng.uniform(4, 10)), version=version)
        clip = segment if clip is None else blend(clip, segment, body, frames=max(2, int(0.5 * FPS)))
    trans = clip.trans.copy()  # a cross-fade between a crouched run and a stand can dip into the floor: lift it
    trans[:, 2] += floor_lift(clip, body)
    return replace(clip, trans=trans, name=f"everyday_{seed}", source="procedural", licence=LICENCE)
