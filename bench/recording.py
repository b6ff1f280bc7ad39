"""Reading long recordings: decoding speed (frames/s) and peak memory of ``recording_frames``.

Writes a recording of ``--frames`` full OS1-128 scans (128 x 1024 = 131,072 pixels, a ground
plane and walls ray-cast from 1.5 m) as an Ouster PCAP (packets made by ouster-sdk) and as a
ROS 1 bag of PointCloud2 messages (x, y, z, intensity float32; rosbags' writer), then reads each
in a fresh process, one frame at a time, and prints frames/s and the process's peak RSS.
Targets (issue 19): >= 100 frames/s, memory bounded (not growing with the recording's length).

    .venv/bin/python bench/recording.py [--frames 2000] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def room_ranges(info) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (H, W) mm of a sensor at 1.5 m in a 20 x 20 m room, and the hit points (M, 3)."""
    from livehps.lidar import packets
    from livehps.lidar.raycast import GROUND, MeshInstance, cast_rays, ground_quad

    origins, directions = packets.ouster_rays(info)
    wall = np.array([[-10, -10, 0], [10, -10, 0], [10, -10, 4], [-10, -10, 4]], dtype=np.float64)
    walls = [MeshInstance(wall @ np.array([[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]]),
                          np.array([[0, 1, 2], [0, 2, 3]]), GROUND, k + 1)
             for k, a in enumerate(np.arange(4) * np.pi / 2)]  # fmt: skip
    scan = cast_rays([ground_quad(np.zeros(2), 10.0)] + walls, origins.reshape(-1, 3) + [0, 0, 1.5],
                     directions.reshape(-1, 3), 120.0)  # fmt: skip
    ranges = np.zeros(origins.shape[0] * origins.shape[1], dtype=np.uint32)
    ranges[scan.ray_index] = np.round(scan.ranges * 1000)
    return ranges.reshape(origins.shape[:2]), scan.points.astype(np.float32)


def write_ouster(path: Path, frames: int) -> Path:
    from ouster.sdk.pcap import record

    from livehps.lidar import packets

    info = packets.ouster_info(beams=128, columns=1024)
    ranges, _ = room_ranges(info)
    stream = (p for k in range(frames) for p in packets.ouster_packets(info, ranges, k, 10**9 + k * 10**8))
    record(stream, str(path))
    meta = path.with_suffix(".json")
    meta.write_text(info.to_json_string())
    return meta


def write_ros1(path: Path, frames: int) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from livehps.lidar import packets

    _, points = room_ranges(packets.ouster_info(beams=128, columns=1024))
    points = np.concatenate([points, np.zeros((131_072 - len(points), 3), np.float32)])  # a full sweep's size
    table = np.zeros((len(points), 4), np.float32)
    table[:, :3] = points
    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    fields = [types["sensor_msgs/msg/PointField"](name=n, offset=4 * k, datatype=7, count=1)
              for k, n in enumerate(("x", "y", "z", "intensity"))]  # fmt: skip
    with Writer(path) as writer:
        connection = writer.add_connection("/ouster/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for k in range(frames):
            stamp = 10**18 + k * 10**8
            header = types["std_msgs/msg/Header"](
                seq=k,
                stamp=types["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                frame_id="os_lidar",
            )
            message = types["sensor_msgs/msg/PointCloud2"](
                header=header, height=1, width=len(table), fields=fields, is_bigendian=False, point_step=16,
                row_step=16 * len(table), data=table.view(np.uint8).reshape(-1), is_dense=True,
            )  # fmt: skip
            writer.write(connection, stamp, store.serialize_ros1(message, "sensor_msgs/msg/PointCloud2"))


READER = r"""
import json, re, sys, time
from livehps.capture.recording import recording_frames
# VmHWM (this process's peak RSS): ru_maxrss would carry the parent's over exec
hwm = lambda: int(re.search(r"VmHWM:\s+(\d+)", open("/proc/self/status").read())[1])
path, meta = sys.argv[1], (sys.argv[2] or None)
started, frames, points = time.perf_counter(), 0, 0
for _, cloud, _ in recording_frames(path, meta=meta):
    frames += 1
    points += len(cloud)
    if frames == 50:
        rss_50 = hwm()
seconds = time.perf_counter() - started
peak = hwm()
print(json.dumps({"frames": frames, "points_per_frame": points / max(frames, 1), "seconds": seconds,
                  "rss_after_50_mb": rss_50 / 1024, "peak_rss_mb": peak / 1024}))
"""


def read(path: Path, meta: Path | None) -> dict:
    """Read ``path`` in a fresh process (its own peak RSS); figures as a dict."""
    done = subprocess.run([sys.executable, "-c", READER, str(path), str(meta or "")], capture_output=True, text=True,
                          check=True)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--keep", type=Path, default=None, help="write the recordings here (default: a temp dir)")
    args = parser.parse_args()
    folder = args.keep or Path(tempfile.mkdtemp(prefix="livehps-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for kind in ("ouster pcap", "ros1 bag"):
        path = folder / ("os1-128.pcap" if kind == "ouster pcap" else "os1-128.bag")
        started = time.perf_counter()
        meta = write_ouster(path, args.frames) if kind == "ouster pcap" else write_ros1(path, args.frames)
        written = time.perf_counter() - started
        figures = read(path, meta)
        rows.append((kind, path.stat().st_size / 2**30, written, figures))
        if args.keep is None:
            path.unlink()
    print(f"{'recording':<12} {'frames':>6} {'GiB':>5} {'pts/frame':>9} {'write s':>8} {'read fps':>8} "
          f"{'RSS@50 MB':>9} {'peak RSS MB':>11}")  # fmt: skip
    for kind, size, written, f in rows:
        print(f"{kind:<12} {f['frames']:>6} {size:>5.2f} {f['points_per_frame']:>9.0f} {written:>8.1f} "
              f"{f['frames'] / f['seconds']:>8.1f} {f['rss_after_50_mb']:>9.0f} {f['peak_rss_mb']:>11.0f}")  # fmt: skip


if __name__ == "__main__":
    main()
