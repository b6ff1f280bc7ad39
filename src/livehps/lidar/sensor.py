"""Sensor models as data: rotating multi-beam sensors and a Livox-like rosette.

Sensor frame: x forward, y left, z up, origin at the optical centre; azimuth is measured from
+x towards +y, elevation from the horizontal plane. Units: metres, radians, Hz.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from livehps.config import named_yaml

SENSOR_DIR = Path(__file__).parent / "sensors"


@dataclass(frozen=True)
class Sensor:
    """A LiDAR's scan pattern and imperfections.

    elevations (B,) radians for spinning sensors; columns per revolution; rate_hz revolutions
    (frames) per second; range_noise_m Gaussian sigma; dropout probability per return;
    max_range_m; mounting_height_m above the ground; for rosettes, fov and rosette frequencies.
    """

    name: str
    kind: str
    rate_hz: float
    range_noise_m: float
    dropout: float
    max_range_m: float
    mounting_height_m: float
    elevations: np.ndarray | None = None
    columns: int = 0
    fov_deg: tuple[float, float] = (0.0, 0.0)
    points_per_second: float = 0.0
    rosette_hz: tuple[float, float] = (0.0, 0.0)

    def ray_directions(
        self,
        azimuth_window: tuple[float, float] | None = None,
        frame_index: int = 0,
        elevation_window: tuple[float, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Unit ray directions (N, 3) in the sensor frame and each ray's time within the frame (N,) s.

        ``azimuth_window`` (low, high) radians keeps only rays whose azimuth lies inside (the window
        may wrap past pi), ``elevation_window`` (low, high) radians likewise. Rosette patterns
        depend on ``frame_index`` (non-repetitive).
        """
        if self.kind == "spinning":
            azimuths = 2 * np.pi * np.arange(self.columns) / self.columns
            times = np.arange(self.columns) / self.columns / self.rate_hz
            azimuths = np.where(azimuths > np.pi, azimuths - 2 * np.pi, azimuths)
            if azimuth_window is not None:
                keep = _in_window(azimuths, azimuth_window)
                azimuths, times = azimuths[keep], times[keep]
            elevations = self.elevations
            if elevation_window is not None:
                elevations = elevations[(elevations >= elevation_window[0]) & (elevations <= elevation_window[1])]
            elevation, azimuth = np.meshgrid(elevations, azimuths, indexing="ij")
            times = np.broadcast_to(times, elevation.shape)
        else:
            n_points = int(self.points_per_second / self.rate_hz)
            times = (frame_index + np.arange(n_points) / n_points) / self.rate_hz
            fast, slow = self.rosette_hz
            # two counter-rotating unit circles: a rosette that fills the disc over time
            u = 0.5 * (np.cos(2 * np.pi * fast * times) + np.cos(2 * np.pi * slow * times))
            v = 0.5 * (np.sin(2 * np.pi * fast * times) - np.sin(2 * np.pi * slow * times))
            azimuth = u * np.radians(self.fov_deg[0]) / 2
            elevation = v * np.radians(self.fov_deg[1]) / 2
            keep = np.ones(len(azimuth), dtype=bool)
            if azimuth_window is not None:
                keep &= _in_window(azimuth, azimuth_window)
            if elevation_window is not None:
                keep &= (elevation >= elevation_window[0]) & (elevation <= elevation_window[1])
            azimuth, elevation, times = azimuth[keep], elevation[keep], times[keep]
        azimuth, elevation, times = azimuth.ravel(), elevation.ravel(), np.asarray(times).ravel()
        directions = np.stack(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=1
        )
        return directions, times


def _in_window(azimuths: np.ndarray, window: tuple[float, float]) -> np.ndarray:
    low, high = window
    offset = np.mod(azimuths - low, 2 * np.pi)
    return offset <= np.mod(high - low, 2 * np.pi)


def available_sensors() -> list[str]:
    return sorted(path.stem for path in SENSOR_DIR.glob("*.yaml"))


def load_sensor(name_or_path: str | os.PathLike) -> Sensor:
    """A shipped sensor by name (``os1-128``, ``vlp-16``, ...) or a YAML file of the same layout."""
    path = named_yaml(SENSOR_DIR, name_or_path, "sensor")
    spec = yaml.safe_load(path.read_text())
    common = dict(
        name=spec["name"],
        kind=spec["kind"],
        rate_hz=float(spec["rate_hz"]),
        range_noise_m=float(spec["range_noise_m"]),
        dropout=float(spec["dropout"]),
        max_range_m=float(spec["max_range_m"]),
        mounting_height_m=float(spec["mounting_height_m"]),
    )
    if spec["kind"] == "spinning":
        beams = spec["beams"]
        if "angles_deg" in beams:
            elevations = np.radians(np.sort(np.asarray(beams["angles_deg"], dtype=np.float64)))
        else:
            elevations = np.radians(np.linspace(beams["down_deg"], beams["up_deg"], int(beams["count"])))
        return Sensor(**common, elevations=elevations, columns=int(spec["columns"]))
    if spec["kind"] == "rosette":
        return Sensor(**common, fov_deg=(float(spec["fov_deg"]["horizontal"]), float(spec["fov_deg"]["vertical"])),
                      points_per_second=float(spec["points_per_second"]),
                      rosette_hz=(float(spec["rosette"]["fast_hz"]), float(spec["rosette"]["slow_hz"])))  # fmt: skip
    raise ValueError(f"{path}: unknown sensor kind {spec['kind']!r} (spinning or rosette)")
