"""Simulated scans in the vendors' packet formats, written to PCAP: what a real sensor records.

- Velodyne VLP-16 (user manual, section 9): a 1206-byte UDP payload holds 12 blocks, each a
  0xFFEE flag, the block azimuth (0.01 deg) and two firing sequences of the 16 lasers (distance
  in 2 mm units, reflectivity), then a time stamp (microseconds past the hour) and two factory
  bytes. The laser of slot ``k`` of sequence ``s`` fires ``s * 55.296 + k * 2.304`` microseconds
  after the block's start, at an azimuth interpolated towards the next block's; each laser has an
  elevation and a vertical offset of its optical centre (manual, table 9-1). Points are in the
  frame velodyne-decoder and the ROS driver report: x forward, y left, z up.
- Ouster: frames built and packetised by ``ouster-sdk`` itself (``frame_to_packets``), from ranges
  cast along the rays of the SDK's own lookup table.

PCAP files are written with ``dpkt`` (Ethernet / IPv4 / UDP), one packet per payload.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from livehps.lidar.raycast import MeshInstance, cast_rays

VLP16_ELEVATION_DEG = np.array([-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], dtype=np.float64)
VLP16_VERTICAL_OFFSET_M = 1e-3 * np.array(
    [11.2, -0.7, 9.7, -2.2, 8.1, -3.7, 6.6, -5.1, 5.1, -6.6, 3.7, -8.1, 2.2, -9.7, 0.7, -11.2]
)
VLP16_PRODUCT = 0x22
VELODYNE_PORT = 2368
BLOCKS_PER_PACKET = 12
FIRING_US, SEQUENCE_US = 2.304, 55.296
GAP_CDEG = 40  # 0.4 deg per block: 900 blocks = 75 packets per rotation at 10 Hz


def vlp16_rays(block_azimuths_cdeg: np.ndarray, gap_cdeg: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and unit directions (B, 32, 3) of every return slot of ``B`` blocks (sensor frame, m).

    block_azimuths_cdeg (B,) block start azimuths in 0.01 deg; gap_cdeg the azimuth step per block.
    """
    slot = np.arange(32)
    delay = (slot // 16) * SEQUENCE_US + (slot % 16) * FIRING_US
    azimuth = np.radians((block_azimuths_cdeg[:, None] + gap_cdeg * delay / (2 * SEQUENCE_US)) / 100.0)
    elevation = np.radians(VLP16_ELEVATION_DEG[slot % 16])[None].repeat(len(azimuth), 0)
    # the manual's X = R cos(w) sin(a), Y = R cos(w) cos(a) -> x forward = Y, y left = -X
    directions = np.stack(
        [np.cos(elevation) * np.cos(azimuth), -np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], -1
    )
    origins = np.zeros_like(directions)
    origins[..., 2] = VLP16_VERTICAL_OFFSET_M[slot % 16]
    return origins, directions


def velodyne_packet(azimuths_cdeg: np.ndarray, distances_m: np.ndarray, reflectivity: np.ndarray, stamp_us: int,
                    product: int = VLP16_PRODUCT) -> bytes:  # fmt: skip
    """One single-return (strongest) data packet.

    azimuths_cdeg (12,); distances_m (12, 32), 0 where there is no return; reflectivity (12, 32) 0-255.
    """
    returns = np.zeros((BLOCKS_PER_PACKET, 32), dtype=[("distance", "<u2"), ("reflectivity", "u1")])
    returns["distance"] = np.round(np.asarray(distances_m) / 0.002)
    returns["reflectivity"] = reflectivity
    blocks = [struct.pack("<HH", 0xEEFF, int(azimuths_cdeg[b]) % 36000) + returns[b].tobytes() for b in range(12)]
    return b"".join(blocks) + struct.pack("<IBB", int(stamp_us) % 3_600_000_000, 0x37, product)


def write_pcap(path: str | Path, payloads: Iterable[tuple[float, bytes]], port: int = VELODYNE_PORT) -> int:
    """UDP ``payloads`` ``(capture time s, bytes)`` from 192.168.1.201 to port ``port`` -> a PCAP file."""
    import dpkt

    count = 0
    with Path(path).open("wb") as stream:
        writer = dpkt.pcap.Writer(stream)
        for stamp, payload in payloads:
            udp = dpkt.udp.UDP(sport=port, dport=port, data=payload)
            udp.ulen = len(udp)
            ip = dpkt.ip.IP(src=bytes([192, 168, 1, 201]), dst=bytes([255, 255, 255, 255]), p=dpkt.ip.IP_PROTO_UDP,
                            data=udp)  # fmt: skip
            ip.len = len(ip)
            writer.writepkt(dpkt.ethernet.Ethernet(type=dpkt.ethernet.ETH_TYPE_IP, data=ip), ts=stamp)
            count += 1
    return count


def ouster_info(beams: int = 128, columns: int = 1024, fps: int = 10):
    """An ``ouster-sdk`` ``SensorInfo`` of an OS1 with ``beams`` beams spread over +-22.5 deg (the
    SDK's design values of the gen-1 OS1-64 otherwise: beam offsets, column staggering)."""
    import json

    from ouster.sdk.core import LidarMode, SensorInfo

    meta = json.loads(SensorInfo.from_default(LidarMode(f"{columns}x{fps}")).to_json_string())
    beam = meta["beam_intrinsics"]
    beam["beam_altitude_angles"] = np.linspace(22.5, -22.5, beams).round(3).tolist()
    beam["beam_azimuth_angles"] = [[3.164, 1.055, -1.055, -3.164][k % 4] for k in range(beams)]
    meta["lidar_data_format"]["pixels_per_column"] = beams
    meta["lidar_data_format"]["pixel_shift_by_row"] = [[18, 12, 6, 0][k % 4] for k in range(beams)]
    meta["sensor_info"]["prod_line"] = f"OS-1-{beams}"
    meta["config_params"].update(udp_port_lidar=7502, udp_port_imu=7503)
    return SensorInfo(json.dumps(meta))


def ouster_rays(info) -> tuple[np.ndarray, np.ndarray]:
    """Origins and unit directions (H, W, 3) of every pixel, in the frame ``XYZLut`` reports (m)."""
    from ouster.sdk.core import XYZLut

    lut = XYZLut(info)
    near = lut(np.full((info.format.pixels_per_column, info.format.columns_per_frame), 1000, np.uint32))
    far = lut(np.full((info.format.pixels_per_column, info.format.columns_per_frame), 2000, np.uint32))
    directions = far - near  # 1 m apart
    return near - directions, directions / np.linalg.norm(directions, axis=-1, keepdims=True)


def ouster_packets(info, ranges_mm: np.ndarray, frame_id: int, start_ns: int) -> list:
    """The SDK's lidar packets of one frame of ``ranges_mm`` (H, W) (0: no return)."""
    from ouster.sdk.core import ChanField, LidarFrame, PacketFormat, frame_to_packets

    frame = LidarFrame(info)
    frame.field(ChanField.RANGE)[:] = ranges_mm
    frame.status[:] = 1
    frame.measurement_id[:] = np.arange(frame.w)
    frame.timestamp[:] = start_ns + np.arange(frame.w) * int(1e9 / info.format.fps / frame.w)
    frame.frame_id = frame_id
    return frame_to_packets(frame, PacketFormat(info), info.init_id, int(info.sn))


def vlp16_scans(scenes: Iterable[list[MeshInstance]], sensor: np.ndarray, max_range: float = 100.0,
                rate_hz: float = 10.0) -> tuple[list[tuple[float, bytes]], list[np.ndarray]]:  # fmt: skip
    """A VLP-16 at world position ``sensor`` (3,) scanning one scene per rotation: the data packets
    ``(capture time s, payload)`` and the ray-cast hits of each rotation (M_t, 3) in the world frame.
    Packets are time-stamped mid-packet, so rotations split where they end."""
    per_rotation = 36000 // (GAP_CDEG * BLOCKS_PER_PACKET)
    payloads, hits = [], []
    for rotation, meshes in enumerate(scenes):
        rotation_hits = []
        for index in range(per_rotation):
            azimuths = (np.arange(BLOCKS_PER_PACKET) + BLOCKS_PER_PACKET * index) * GAP_CDEG
            origins, directions = vlp16_rays(azimuths.astype(np.float64), GAP_CDEG)
            scan = cast_rays(meshes, origins.reshape(-1, 3) + sensor, directions.reshape(-1, 3), max_range)
            distances = np.zeros(BLOCKS_PER_PACKET * 32)
            distances[scan.ray_index] = scan.ranges
            rotation_hits.append(scan.points)
            stamp = (rotation + (index + 0.5) / per_rotation) / rate_hz
            reflectivity = np.full((BLOCKS_PER_PACKET, 32), 40)
            payloads.append(
                (stamp, velodyne_packet(azimuths, distances.reshape(-1, 32), reflectivity, int(stamp * 1e6)))
            )
        hits.append(np.concatenate(rotation_hits))
    return payloads, hits


def ouster_scans(info, scenes: Iterable[list[MeshInstance]], sensor: np.ndarray,
                 max_range: float = 120.0) -> tuple[list, list[np.ndarray]]:  # fmt: skip
    """An Ouster sensor (``info``) at world position ``sensor`` (3,) scanning one scene per frame:
    the SDK's lidar packets and the ray-cast hits of each frame (M_t, 3) in the world frame."""
    origins, directions = ouster_rays(info)
    shape = origins.shape[:2]
    all_packets, hits = [], []
    for frame_id, meshes in enumerate(scenes):
        scan = cast_rays(meshes, origins.reshape(-1, 3) + sensor, directions.reshape(-1, 3), max_range)
        ranges = np.zeros(shape[0] * shape[1], dtype=np.uint32)
        ranges[scan.ray_index] = np.round(scan.ranges * 1000)
        hits.append(scan.points)
        start_ns = 10**9 + frame_id * int(1e9 / info.format.fps)
        all_packets += ouster_packets(info, ranges.reshape(shape), frame_id, start_ns)
    return all_packets, hits
