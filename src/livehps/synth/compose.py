"""One synthetic sequence: a person moving among objects, scanned by a simulated LiDAR, cropped
by a simulated upstream detector, and preprocessed as the paper does.

World frame: Z up, metres; the sensor sits at (0, 0, mounting height) looking along +x (its
azimuth 0); the person's path is centred ``distance`` metres away at a random azimuth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from livehps.body import BodyModel
from livehps.lidar.raycast import (
    DYNAMIC,
    GROUND,
    HUMAN,
    PERSON,
    STATIC,
    MeshInstance,
    Scan,
    cast_rays,
    front_facing,
    ground_quad,
    in_azimuth_window,
)
from livehps.lidar.sensor import Sensor
from livehps.motion.clip import MotionClip
from livehps.motion.ops import blend, offset_path, resample, rotate_heading, sample_betas, with_shape
from livehps.motion.retarget import ankle_speed, floor_height, foot_vertices
from livehps.preprocess import fill_missing_loc, normalise_frame, sample_indices
from livehps.scene.config import SynthConfig
from livehps.scene.objects import ObjectMesh, primitive, sample_object

HANDS_AND_FEET = (20, 21, 7, 8)


@dataclass
class Mover:
    """A mesh moving through the scene: world vertices per frame (T, V, 3), faces, label."""

    vertices: np.ndarray
    faces: np.ndarray
    label: int
    visible_faces: np.ndarray | None = None  # (T, F) front faces of a closed mesh, None: all
    _bounds: tuple[np.ndarray, np.ndarray] | None = None

    def at(self, frame: int) -> np.ndarray:
        return self.vertices[min(frame, len(self.vertices) - 1)]

    def bounds_at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal bounding box (low, high) of the mesh at ``frame``."""
        if self._bounds is None:
            self._bounds = (self.vertices[..., :2].min(-2), self.vertices[..., :2].max(-2))
        frame = min(frame, len(self.vertices) - 1)
        return self._bounds[0][frame], self._bounds[1][frame]

    def faces_at(self, frame: int) -> np.ndarray:
        if self.visible_faces is None:
            return self.faces
        return self.faces[self.visible_faces[min(frame, len(self.visible_faces) - 1)]]


def chain_clips(clips: list[MotionClip], body: BodyModel, n_frames: int, fps: float,
                rng: np.random.Generator) -> MotionClip:  # fmt: skip
    """Random clips of a split joined by blended transitions until ``n_frames`` at ``fps``."""
    motion = resample(clips[int(rng.integers(len(clips)))], fps)
    while motion.n_frames < n_frames:
        following = resample(clips[int(rng.integers(len(clips)))], fps)
        motion = blend(motion, following, body, frames=min(5, following.n_frames // 2, motion.n_frames // 2))
    start = int(rng.integers(motion.n_frames - n_frames + 1))
    return motion.slice(start, start + n_frames)


def place_motion(motion: MotionClip, body: BodyModel, centre_xy: np.ndarray, rng: np.random.Generator) -> MotionClip:
    """Random heading, then shift so the pelvis path's mean is at ``centre_xy``."""
    motion = rotate_heading(motion, body, float(rng.uniform(-np.pi, np.pi)))
    pelvis = motion.trans + body.J_template[0].double().numpy()
    shift = np.zeros(3)
    shift[:2] = centre_xy - pelvis[:, :2].mean(0)
    return offset_path(motion, shift)


def pose_frames(motion: MotionClip, body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """World vertices (T, V, 3) and joints (T, 24, 3) of every frame."""
    dtype = body.v_template.dtype
    with torch.no_grad():
        out = body(torch.as_tensor(motion.poses, dtype=dtype),
                   torch.as_tensor(motion.betas[None], dtype=dtype).expand(motion.n_frames, -1),
                   torch.as_tensor(motion.trans, dtype=dtype))  # fmt: skip
    return out.vertices.double().numpy(), out.joints.double().numpy()


def static_objects(config: SynthConfig, joints: np.ndarray, rng: np.random.Generator,
                   shapenet: list[Path] | None) -> list[tuple[ObjectMesh, np.ndarray, float]]:  # fmt: skip
    """(object, position, yaw) near the person's path, some touching a hand or foot."""
    low, high = config.static.count
    placed = []
    pelvis = joints[:, 0]
    for _ in range(int(rng.integers(low, high + 1))):
        mesh = sample_object(config.static.sources, rng, shapenet)
        mesh = replace(mesh, vertices=mesh.vertices * rng.uniform(*config.static.scale))
        yaw = float(rng.uniform(-np.pi, np.pi))
        frame = int(rng.integers(len(joints)))
        if rng.random() < config.static.contact_prob:  # touching: the surface at a hand or foot
            anchor = joints[frame, HANDS_AND_FEET[int(rng.integers(4))], :2]
            away = anchor - pelvis[frame, :2]
            away = away / max(np.linalg.norm(away), 1e-6)
            centre = anchor + away * mesh.radius * rng.uniform(0.5, 1.0)
        else:
            angle = rng.uniform(-np.pi, np.pi)
            gap = rng.uniform(*config.static.near_m) + mesh.radius + 0.25
            centre = pelvis[frame, :2] + gap * np.array([np.cos(angle), np.sin(angle)])
        placed.append((mesh, np.array([centre[0], centre[1], 0.0]), yaw))
    return placed


def dynamic_objects(config: SynthConfig, clips: list[MotionClip], body: BodyModel, joints: np.ndarray,
                    fps: float, rng: np.random.Generator) -> list[Mover]:  # fmt: skip
    """Another person, balls or carts passing near the person during the sequence."""
    low, high = config.dynamic.count
    n_frames = len(joints)
    kinds = [k for k, w in config.dynamic.kinds.items() if w > 0]
    weights = np.array([config.dynamic.kinds[k] for k in kinds])
    movers = []
    for _ in range(int(rng.integers(low, high + 1))):
        kind = kinds[rng.choice(len(kinds), p=weights / weights.sum())]
        meet = int(rng.integers(n_frames))  # frame of closest approach
        angle = rng.uniform(-np.pi, np.pi)
        side = np.array([np.cos(angle), np.sin(angle)])
        closest = joints[meet, 0, :2] + side * rng.uniform(*config.dynamic.pass_m)
        if kind == "person":
            other = chain_clips(clips, body, n_frames, fps, rng)
            other = with_shape(other, body, sample_betas(rng, sigma=config.betas_sigma))
            other = rotate_heading(other, body, float(rng.uniform(-np.pi, np.pi)))
            pelvis = other.trans[meet] + body.J_template[0].double().numpy()
            shift = np.zeros(3)
            shift[:2] = closest + side * 0.35 - pelvis[:2]
            vertices, _ = pose_frames(offset_path(other, shift), body)
            movers.append(Mover(vertices, body.faces.numpy(), PERSON))  # faces culled in generate_sequence
            continue
        mesh = primitive("ball" if kind == "ball" else "cart", rng)
        speed = rng.uniform(2.0, 6.0) if kind == "ball" else rng.uniform(0.5, 1.5)
        direction = np.array([-side[1], side[0]])  # moving across, perpendicular to the offset
        times = (np.arange(n_frames) - meet) / fps
        centres = closest + side * mesh.radius + times[:, None] * speed * direction
        height = rng.uniform(0.1, 1.3) if kind == "ball" else 0.0
        yaw = float(np.arctan2(direction[1], direction[0]))
        vertices = np.stack([mesh.placed(np.array([c[0], c[1], height]), yaw) for c in centres])
        movers.append(Mover(vertices, mesh.faces, DYNAMIC))
    return movers


def occluder(
    config: SynthConfig, centre_xy: np.ndarray, rng: np.random.Generator
) -> tuple[ObjectMesh, np.ndarray] | None:
    """A pole, box or wall between the sensor and the person (with ``occluder_prob``)."""
    if rng.random() >= config.occluder_prob:
        return None
    mesh = primitive(("pole", "box", "wall")[int(rng.integers(3))], rng)
    along = rng.uniform(0.3, 0.8)
    lateral = np.array([-centre_xy[1], centre_xy[0]]) / np.linalg.norm(centre_xy) * rng.uniform(-0.5, 0.5)
    position = centre_xy * along + lateral
    return mesh, np.array([position[0], position[1], 0.0])


def smooth_track_error(n_frames: int, sigma_m: float, rng: np.random.Generator) -> np.ndarray:
    """(T, 2) slowly varying tracker error with standard deviation ``sigma_m``."""
    noise = gaussian_filter1d(rng.normal(size=(n_frames, 2)), 2.0, axis=0, mode="reflect")
    return noise / max(noise.std(), 1e-9) * sigma_m


def generate_sequence(
    config: SynthConfig,
    sensor: Sensor,
    body: BodyModel,
    clips: list[MotionClip],
    seed_key: tuple[int, ...],
    shapenet: list[Path] | None = None,
) -> dict[str, np.ndarray]:
    """All frames of one sequence, as arrays (see ``synth.storage`` for the layout)."""
    rng = np.random.default_rng(seed_key)
    n_frames = config.frames_per_sequence
    fps = sensor.rate_hz
    distance = rng.uniform(*config.distance_m)
    azimuth = rng.uniform(-np.pi, np.pi)
    centre_xy = distance * np.array([np.cos(azimuth), np.sin(azimuth)])
    motion = chain_clips(clips, body, n_frames, fps, rng)
    betas = np.zeros(10)
    betas[: body.n_betas] = sample_betas(rng, body.n_betas, config.betas_sigma)
    motion = place_motion(replace(motion, betas=betas), body, centre_xy, rng)
    vertices, joints = pose_frames(motion, body)
    # ground the new shape (one forward pass): the lowest vertex of the sequence, or the feet where
    # they stand still (``grounding: contacts``), on z = 0
    masks = foot_vertices(body)
    soles = np.stack([vertices[:, mask, 2].min(1) for mask in masks], 1)
    lift = floor_height(soles, ankle_speed(joints, fps), vertices[..., 2].min(1), config.grounding)
    vertices[..., 2] -= lift
    joints[..., 2] -= lift
    motion.trans[:, 2] -= lift
    faces = body.faces.numpy()
    statics = static_objects(config, joints, rng, shapenet)
    movers = dynamic_objects(config, clips, body, joints, fps, rng)
    blocker = occluder(config, centre_xy, rng)
    fixed = [MeshInstance(mesh.placed(position, yaw), mesh.faces, STATIC, i + 1)
             for i, (mesh, position, yaw) in enumerate(statics)]  # fmt: skip
    if blocker is not None:
        fixed.append(MeshInstance(blocker[0].placed(blocker[1], 0.0), blocker[0].faces, STATIC, 100))
    fixed.append(ground_quad(centre_xy))
    origin = np.array([0.0, 0.0, sensor.mounting_height_m])
    subject = Mover(vertices, faces, HUMAN)
    if config.sweep_substeps == 1:  # bodies are closed: cast against their front faces only
        for mover in [subject, *movers]:
            if mover.label in (HUMAN, PERSON):
                mover.visible_faces = front_facing(mover.vertices, mover.faces, origin)
    track = joints[:, 0, :2] + smooth_track_error(n_frames, config.crop.track_noise_m, rng)
    half_width = rng.uniform(*config.crop.half_width_m)
    floor = rng.uniform(*config.crop.ground_margin_m)
    frames: dict[str, list] = {key: [] for key in ("raw_points", "raw_labels", "raw_instances", "human_clean")}
    scene = [subject, *movers], fixed, [(m.vertices[:, :2].min(0), m.vertices[:, :2].max(0)) for m in fixed]
    for frame in range(n_frames):
        box_low = np.array([*(track[frame] - half_width), floor])
        box_high = np.array([*(track[frame] + half_width), config.crop.height_m])
        scan = scan_frame(config, sensor, scene, origin, frame, box_low, box_high, rng)
        inside = np.all((scan.points >= box_low) & (scan.points <= box_high), axis=1)
        frames["raw_points"].append(scan.points[inside].astype(np.float32))
        frames["raw_labels"].append(scan.labels[inside])
        frames["raw_instances"].append(scan.instances[inside])
        frames["human_clean"].append(scan.clean_points[inside][scan.labels[inside] == HUMAN])
    return finish_sequence(config, motion, joints, vertices, frames, distance, origin, seed_key)


def scan_frame(config: SynthConfig, sensor: Sensor, scene: tuple, origin: np.ndarray, frame: int, box_low: np.ndarray,
               box_high: np.ndarray, rng: np.random.Generator) -> Scan:  # fmt: skip
    """Cast the rays that can reach the detector box (its azimuth and elevation span) at one frame.

    ``scene`` = (movers with the subject first, fixed meshes, their horizontal bounds). With
    ``sweep_substeps`` > 1 the rays are binned by their time in the sweep and the movers are
    interpolated towards the next frame.
    """
    movers, fixed, fixed_bounds = scene
    corners = np.array([[x, y] for x in (box_low[0], box_high[0]) for y in (box_low[1], box_high[1])])
    centre = (box_low[:2] + box_high[:2]) / 2
    centre_angle = np.arctan2(centre[1], centre[0])
    spread = np.angle(np.exp(1j * (np.arctan2(corners[:, 1], corners[:, 0]) - centre_angle)))
    window = (centre_angle + spread.min() - 0.003, centre_angle + spread.max() + 0.003)
    nearest = max(np.linalg.norm(centre) - np.linalg.norm(box_high[:2] - centre) * 1.1, 0.5)
    elevations = (
        np.arctan2(box_low[2] - origin[2], nearest) - 0.003,
        np.arctan2(box_high[2] - origin[2], nearest) + 0.003,
    )
    directions, times = sensor.ray_directions(window, frame_index=frame, elevation_window=elevations)
    substeps = config.sweep_substeps
    bins = np.minimum((times * sensor.rate_hz * substeps).astype(int) % substeps, substeps - 1)
    nxt = min(frame + 1, len(movers[0].vertices) - 1)
    scans = []
    for sub in range(substeps):
        alpha = sub / substeps
        # only meshes the window's rays can reach (the subject and the ground always); movers' ids 200 + k
        visible = [
            MeshInstance(
                (1 - alpha) * m.at(frame) + alpha * m.at(nxt), m.faces_at(frame), m.label, 0 if k == 0 else 199 + k
            )
            for k, m in enumerate(movers)
            if k == 0 or in_azimuth_window(*m.bounds_at(frame), origin, window)
        ]
        visible += [m for m, (low, high) in zip(fixed, fixed_bounds, strict=True)
                    if m.label == GROUND or in_azimuth_window(low, high, origin, window)]  # fmt: skip
        scans.append(cast_rays(visible, origin, directions[bins == sub], sensor.max_range_m, sensor.range_noise_m,
                               sensor.dropout, rng))  # fmt: skip
    return Scan(*(np.concatenate([getattr(s, key) for s in scans]) for key in ("points", "clean_points", "labels",
                                                                               "instances", "ranges")))  # fmt: skip


def finish_sequence(config: SynthConfig, motion: MotionClip, joints: np.ndarray, vertices: np.ndarray,
                    frames: dict[str, list], distance: float, origin: np.ndarray,
                    seed_key: tuple[int, ...]) -> dict[str, np.ndarray]:  # fmt: skip
    """Preprocess every frame (FPS 256, Loc) and gather the per-frame record."""
    n = config.n_points
    points256, loc, valid, human256, n_points, n_human = [], [], [], [], [], []
    for raw, human in zip(frames["raw_points"], frames["human_clean"], strict=True):
        centred, frame_loc, ok = normalise_frame(raw.astype(np.float64), n)
        points256.append(centred)
        loc.append(frame_loc)
        valid.append(ok)
        indices = sample_indices(human, n)
        human256.append(human[indices] if len(indices) else np.zeros((n, 3)))
        n_points.append(len(raw))
        n_human.append(len(human))
    n_points, n_human = np.asarray(n_points), np.asarray(n_human)
    sensor_pose = np.eye(4)
    sensor_pose[:3, 3] = origin
    offsets = np.concatenate([[0], np.cumsum(n_points)])
    return {
        "points": np.asarray(points256, dtype=np.float32),
        "loc": fill_missing_loc(np.asarray(loc, dtype=np.float32), np.asarray(valid, dtype=bool)),
        "valid": np.asarray(valid, dtype=bool),
        "human_points": np.asarray(human256, dtype=np.float32),
        "poses": motion.poses.astype(np.float32),
        "trans": motion.trans.astype(np.float32),
        "betas": np.repeat(motion.betas[None].astype(np.float32), motion.n_frames, 0),
        "joints": joints.astype(np.float32),
        "n_points": n_points.astype(np.int32),
        "n_human": n_human.astype(np.int32),
        "noise_ratio": np.where(n_points > 0, 1.0 - n_human / np.maximum(n_points, 1), 0.0).astype(np.float32),
        "distance": np.linalg.norm(joints[:, 0, :2] - origin[:2], axis=1).astype(np.float32),
        "sensor_pose": np.repeat(sensor_pose[None].astype(np.float32), motion.n_frames, 0),
        "raw_points": np.concatenate(frames["raw_points"]).reshape(-1, 3).astype(np.float32),
        "raw_labels": np.concatenate(frames["raw_labels"]).astype(np.int8),
        "raw_instances": np.concatenate(frames["raw_instances"]).astype(np.int32),
        "raw_offsets": offsets.astype(np.int64),
        "fps": np.float32(motion.fps),
        "clip": np.array(motion.name),
        "seed_key": np.array(seed_key, dtype=np.int64),
        "mean_distance": np.float32(distance),
    }
