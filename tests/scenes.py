"""Small raw LiDAR scenes for the capture tests, made with the project's own simulator."""

from __future__ import annotations

import numpy as np

from livehps.body import BodyModel
from livehps.lidar.raycast import HUMAN, PERSON, MeshInstance, cast_rays, ground_quad
from livehps.lidar.sensor import load_sensor
from livehps.motion.procedural import locomotion, random_joint_motion
from livehps.synth.compose import place_motion, pose_frames


def two_people_scans(body: BodyModel, n_frames: int = 20, fps: float = 10.0, seed: int = 0):
    """Full 360-degree OS1-64 scans of two people ~5 m apart on flat ground.

    Returns (frames: list of (N, 3) world points, instances: list of (N,) person ids 0/1 or -1,
    joints: (2, T, 24, 3) ground-truth joints of each person).
    """
    rng = np.random.default_rng(seed)
    sensor = load_sensor("os1-64")
    walk = locomotion(seed, body, seconds=n_frames / fps + 1, fps=fps).slice(0, n_frames)
    still = random_joint_motion(seed + 1, body, seconds=n_frames / fps + 1, fps=fps).slice(0, n_frames)
    people = [
        place_motion(walk, body, np.array([7.0, -2.5]), rng),
        place_motion(still, body, np.array([8.0, 3.0]), rng),
    ]
    posed = [pose_frames(p, body) for p in people]
    origin = np.array([0.0, 0.0, sensor.mounting_height_m])
    directions, _ = sensor.ray_directions()
    frames, instances = [], []
    for t in range(n_frames):
        meshes = [ground_quad(np.zeros(2), 30.0)]
        meshes += [MeshInstance(v[t], body.faces.numpy(), HUMAN if k == 0 else PERSON, k)
                   for k, (v, _) in enumerate(posed)]  # fmt: skip
        scan = cast_rays(meshes, origin, directions, sensor.max_range_m, rng=rng)
        frames.append(scan.points.astype(np.float64))
        instances.append(np.where(scan.labels == 0, -1, scan.instances))
    return frames, instances, np.stack([j for _, j in posed])
