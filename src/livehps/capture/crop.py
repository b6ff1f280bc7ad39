"""People out of raw full LiDAR scans: ground removal, clustering, tracking, box crops.

Follows the Sloper4D toolkit's human crop (REFERENCE section 4): ground removal with a 0.05 m
band around a RANSAC ground plane, DBSCAN clusters (eps 0.3 m), a cluster is a person candidate
when it is 0.6-2.3 m tall and at most 1.5 m wide with enough points. Added for raw scans (the
toolkit crops around a known trajectory): candidates are linked over time into tracks (greedy
nearest-centroid association, gated by a 4 m/s walking-speed bound, 5 missed frames tolerated),
and each track is cropped with a box like our synthesis' detector box (0.7 m half width,
2.3 m tall, from just above the ground), so the network sees what it was trained on.

Scans must be Z up (the ground plane's normal within 30 degrees of +Z), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livehps.capture.io import CaptureInputError, PointSequence


@dataclass
class CropConfig:
    ground_band_m: float = 0.05
    eps_m: float = 0.3
    voxel_m: float = 0.05  # clustering runs on a voxel-downsampled cloud (speed)
    min_points: int = 20  # Sloper4D uses 50 (close range); far people have fewer points
    height_m: tuple[float, float] = (0.6, 2.3)
    max_width_m: float = 1.5
    max_speed_mps: float = 4.0
    max_missed: int = 5
    min_track_frames: int = 8
    box_half_width_m: float = 0.7
    box_height_m: float = 2.3
    box_floor_m: float = 0.02  # box floor above the ground plane: a little ground stays, as in training


@dataclass
class Track:
    """One person over time: the frames where the track exists and its box-cropped points."""

    track_id: int
    frames: np.ndarray  # (T_k,) indices into the input sequence
    centres: np.ndarray  # (T_k, 2) box centre (x, y), metres
    detected: np.ndarray  # (T_k,) bool: a cluster was associated (else the centre is interpolated)
    sequence: PointSequence


def ground_plane(points: np.ndarray, source: str, band: float) -> np.ndarray:
    """(4,) plane (a, b, c, d), a x + b y + c z + d = 0 with c > 0, fitted by RANSAC."""
    import open3d as o3d

    if len(points) < 3:
        raise CaptureInputError(f"{source}: {len(points)} point(s): too few to find the ground")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    plane, _ = cloud.segment_plane(distance_threshold=band, ransac_n=3, num_iterations=200)
    plane = np.asarray(plane, dtype=np.float64)
    plane /= np.linalg.norm(plane[:3])
    if plane[2] < 0:
        plane = -plane
    if plane[2] < np.cos(np.radians(30)):
        raise CaptureInputError(
            f"{source}: the dominant plane's normal {np.round(plane[:3], 2).tolist()} is not near +Z; "
            "--crop needs Z-up scans with the ground in view"
        )
    return plane


def candidates(points: np.ndarray, plane: np.ndarray, config: CropConfig) -> np.ndarray:
    """(K, 2) centroids (x, y) of person-sized clusters above the ground."""
    import open3d as o3d

    height = points @ plane[:3] + plane[3]
    above = points[height > config.ground_band_m]
    if len(above) < config.min_points:
        return np.zeros((0, 2))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above)).voxel_down_sample(config.voxel_m)
    labels = np.asarray(cloud.cluster_dbscan(eps=config.eps_m, min_points=3))
    sparse = np.asarray(cloud.points)
    found = []
    for label in range(labels.max() + 1 if len(labels) else 0):
        cluster = sparse[labels == label]
        # count original points in the cluster's footprint: voxels undercount dense clusters
        low, high = cluster.min(0), cluster.max(0)
        inside = np.all((above >= low - 1e-6) & (above <= high + 1e-6), axis=1)
        cluster_height = float((cluster @ plane[:3] + plane[3]).max())
        width = float(np.max(high[:2] - low[:2]))
        if (inside.sum() >= config.min_points and config.height_m[0] <= cluster_height <= config.height_m[1]
                and width <= config.max_width_m):  # fmt: skip
            found.append(above[inside, :2].mean(0))
    return np.asarray(found).reshape(-1, 2)


def link(detections: list[np.ndarray], timestamps: np.ndarray, config: CropConfig) -> list[dict]:
    """Greedy nearest-centroid tracking; tracks are dicts of frame -> (x, y)."""
    tracks: list[dict] = []
    active: list[int] = []
    for frame, found in enumerate(detections):
        used = set()
        pairs = []
        for t in active:
            last_frame = max(tracks[t])
            gate = config.max_speed_mps * (timestamps[frame] - timestamps[last_frame]) + config.eps_m
            for k, centre in enumerate(found):
                distance = float(np.linalg.norm(centre - tracks[t][last_frame]))
                if distance <= gate:
                    pairs.append((distance, t, k))
        linked = set()
        for _, t, k in sorted(pairs):
            if t not in linked and k not in used:
                tracks[t][frame] = found[k]
                linked.add(t)
                used.add(k)
        for k, centre in enumerate(found):
            if k not in used:
                tracks.append({frame: centre})
                active.append(len(tracks) - 1)
        active = [t for t in active if frame - max(tracks[t]) <= config.max_missed]
    return tracks


def box_crop(points: np.ndarray, plane: np.ndarray, centre: np.ndarray, config: CropConfig) -> np.ndarray:
    """The points of one frame inside the person's box."""
    height = points @ plane[:3] + plane[3]
    inside = (np.abs(points[:, :2] - centre).max(1) <= config.box_half_width_m) & (height > config.box_floor_m)
    return points[inside & (height < config.box_height_m)]


def track_people(sequence: PointSequence, config: CropConfig | None = None) -> list[Track]:
    """Every person tracked for at least ``min_track_frames`` frames, cropped frame by frame."""
    config = config or CropConfig()
    planes, detections = [], []
    for frame, points in enumerate(sequence.frames):
        if len(points) < config.min_points:  # an empty or nearly empty sweep: nobody is detected in it
            planes.append(None)
            detections.append(np.zeros((0, 2)))
            continue
        plane = ground_plane(points, sequence.sources[frame], config.ground_band_m)
        planes.append(plane)
        detections.append(candidates(points, plane, config))
    fitted = [k for k, plane in enumerate(planes) if plane is not None]
    if not fitted:
        raise CaptureInputError(f"{sequence.sources[0]}...: no frame holds {config.min_points}+ points for --crop")
    planes = [plane if plane is not None else planes[min(fitted, key=lambda k: abs(k - f))]
              for f, plane in enumerate(planes)]  # fmt: skip
    spans = []  # (frames, seen frames, box centres) per kept track
    for raw in link(detections, sequence.timestamps, config):
        if len(raw) < config.min_track_frames:
            continue
        seen = np.array(sorted(raw))
        frames = np.arange(seen[0], seen[-1] + 1)
        seen_centres = np.array([raw[f] for f in seen])
        spans.append((frames, seen, np.stack([np.interp(frames, seen, seen_centres[:, axis]) for axis in range(2)], 1)))
    crops: list[list[np.ndarray]] = [[] for _ in spans]
    for frame, points in enumerate(sequence.frames):  # one more pass over the frames, every track at once
        for track, (frames, _, centres) in enumerate(spans):
            if frames[0] <= frame <= frames[-1]:
                crops[track].append(box_crop(points, planes[frame], centres[frame - frames[0]], config))
    result = []
    for (frames, seen, centres), track_crops in zip(spans, crops, strict=True):
        track_id = len(result)
        cropped = PointSequence(track_crops, sequence.timestamps[frames],
                                [f"{sequence.sources[f]} (person {track_id})" for f in frames], sequence.fps,
                                sequence.notes + [f"person {track_id}: cropped from raw scans (--crop)"])  # fmt: skip
        result.append(Track(track_id, frames, centres, np.isin(frames, seen), cropped))
    if not result:
        raise CaptureInputError(
            f"{sequence.sources[0]}...: --crop found nobody tracked for {config.min_track_frames}+ frames"
        )
    return result
