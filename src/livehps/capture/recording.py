"""Recordings as LiDAR users make them: ROS 1/2 bags, MCAP files, Velodyne and Ouster PCAP.

Every reader is a generator of ``(timestamp s, points (N, 3) float64 m, source label)``: a
recording of any length is read one frame at a time, so memory stays bounded (``livehps stream``
replays a recording this way; ``read_recording`` collects the frames for offline capture).

- ROS 1 ``.bag`` and ROS 2 bags (a folder with ``metadata.yaml``, sqlite3 or mcap storage; a
  ``.db3`` file stands for its folder) through ``rosbags``; a bare ``.mcap`` through ``mcap`` and
  ``mcap-ros2-support``. Messages are ``sensor_msgs/PointCloud2`` with any field layout (x, y, z of
  float32 or float64 at any offset, ``point_step`` padding, ``row_step`` > ``width * point_step``,
  either byte order); points that are not finite (``is_dense`` false: NaN = no return) are dropped
  and counted. The frame time is ``header.stamp``; where that is zero, the bag's receive time,
  and the summary says so. A static transform (``/tf_static``) whose child is the cloud's frame
  moves the points into its parent frame (one level; said in the summary).
- Velodyne ``.pcap`` (VLP-16, VLP-32C, HDL-32E, HDL-64E, ...) through ``velodyne-decoder``; the
  model is read from the packets' product byte; one frame per rotation; sensor time stamps.
- Ouster ``.pcap`` through ``ouster-sdk`` with its metadata JSON (``meta``); one frame per
  rotation, the first valid column's sensor time stamp; pixels without a return are dropped.

``sensor_height`` (m) lifts the points by that much: a level sensor's frame becomes a Z-up world
with the ground at z = 0, as in training. Every problem raises ``CaptureInputError`` in one line
that names the file (and message) and what is wrong.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from livehps.capture.points import (
    EAGER_BYTES,
    CaptureInputError,
    LazyFrames,
    PointSequence,
    check_timestamps,
    checked_points,
    nominal_fps,
)

RECORDING_SUFFIXES = (".bag", ".db3", ".mcap", ".pcap")
POINTCLOUD2 = ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2")
TF_STATIC = ("tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage")
# sensor_msgs/PointField datatype -> numpy type
FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
# Velodyne factory byte 2 (product id) -> velodyne_decoder model name (VLP-16 user manual, table 9-1)
VELODYNE_PRODUCTS = {0x21: "HDL32E", 0x22: "VLP16", 0x23: "PuckLite", 0x24: "PuckHiRes", 0x28: "VLP32C",
                     0x31: "VelaDome", 0xA1: "VLS128"}  # fmt: skip
VELODYNE_PAYLOAD = 1206
OUSTER_PORTS = (7502, 7503)

Frame = tuple[float, np.ndarray, str]


def is_recording(path: Path) -> bool:
    """A path that ``recording_frames`` reads: a bag, MCAP or PCAP file, or a ROS 2 bag folder."""
    return path.suffix.lower() in RECORDING_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").exists())


def pointcloud2_xyz(message, source: str) -> tuple[np.ndarray, int]:
    """A ``sensor_msgs/PointCloud2`` (an object with its fields as attributes) -> finite points
    (N, 3) float64 and the number of points dropped for not being finite."""
    fields = {field.name: field for field in message.fields}
    missing = [axis for axis in "xyz" if axis not in fields]
    if missing:
        raise CaptureInputError(f"{source}: PointCloud2 has no {', '.join(missing)} field (fields: {sorted(fields)})")
    order = ">" if message.is_bigendian else "<"
    try:
        formats = [order + FIELD_TYPES[fields[axis].datatype] for axis in "xyz"]
    except KeyError as error:
        raise CaptureInputError(f"{source}: PointCloud2 field datatype {error} is not a PointField type") from None
    dtype = np.dtype({"names": list("xyz"), "formats": formats, "offsets": [fields[a].offset for a in "xyz"],
                      "itemsize": message.point_step})  # fmt: skip
    width, height, row_step = int(message.width), int(message.height), int(message.row_step)
    data = np.frombuffer(message.data, dtype=np.uint8) if not isinstance(message.data, np.ndarray) else message.data
    if width * message.point_step > row_step or len(data) < height * row_step:
        raise CaptureInputError(
            f"{source}: PointCloud2 of {height} x {width} points ({message.point_step} bytes each, rows of "
            f"{row_step}) holds only {len(data)} bytes (truncated?)"
        )
    if height > 1 and row_step != width * message.point_step:  # padded rows: drop each row's tail
        data = np.ascontiguousarray(
            data[: height * row_step].reshape(height, row_step)[:, : width * message.point_step]
        )
    table = np.frombuffer(data, dtype=dtype, count=width * height)
    points = np.empty((len(table), 3))
    for column, axis in enumerate("xyz"):
        points[:, column] = table[axis]
    if np.isfinite(points).all():  # the flat check is ~20x faster than a per-row one
        return points, 0
    finite = np.isfinite(points[:, 0] + points[:, 1] + points[:, 2])
    return np.compress(finite, points, axis=0), int((~finite).sum())


def _stamp(message) -> float:
    stamp = message.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9


def _quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat([x, y, z, w]).as_matrix()


class _Cloud:
    """Shared PointCloud2 handling of the bag and MCAP readers: time stamps, tf, drop counts."""

    def __init__(self, path: Path, notes: list[str]):
        self.path, self.notes = path, notes
        self.transforms: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}  # child -> (parent, R, t)
        self.dropped = self.bag_time = self.frames = 0
        self.applied: set[str] = set()

    def add_tf(self, message) -> None:
        for transform in message.transforms:
            q, t = transform.transform.rotation, transform.transform.translation
            self.transforms[transform.child_frame_id.lstrip("/")] = (
                transform.header.frame_id,
                _quaternion_matrix(q.x, q.y, q.z, q.w),
                np.array([t.x, t.y, t.z]),
            )

    def frame(self, message, receive_time_ns: int, index: int, topic: str) -> Frame:
        source = f"{self.path}[{topic} message {index}]"
        points, dropped = pointcloud2_xyz(message, source)
        self.dropped += dropped
        self.frames += 1
        timestamp = _stamp(message)
        if timestamp == 0.0:
            timestamp = receive_time_ns * 1e-9
            self.bag_time += 1
        frame_id = message.header.frame_id.lstrip("/")
        if frame_id in self.transforms:
            parent, rotation, translation = self.transforms[frame_id]
            points = points @ rotation.T + translation
            self.applied.add(f"{frame_id} -> {parent}")
        return timestamp, checked_points(points, source), source

    def summarise(self) -> None:
        if self.dropped:
            self.notes.append(f"{self.dropped} non-finite point(s) (no return) dropped over {self.frames} frame(s)")
        if self.bag_time:
            self.notes.append(f"{self.bag_time} frame(s) without header.stamp: timed by the bag's receive time")
        else:
            self.notes.append("timestamps from header.stamp")
        for applied in sorted(self.applied):
            self.notes.append(f"static transform {applied} applied (/tf_static)")


def _choose_topic(path: Path, types: dict[str, str], topic: str | None) -> str:
    """The PointCloud2 topic to read; a clear error when it is absent, not a cloud, or ambiguous."""
    listing = ", ".join(f"{name} ({kind})" for name, kind in sorted(types.items())) or "none"
    if topic is not None:
        if topic not in types:
            raise CaptureInputError(f"{path}: no topic {topic!r}; topics: {listing}")
        if types[topic] not in POINTCLOUD2:
            raise CaptureInputError(f"{path}: topic {topic} is {types[topic]}, not sensor_msgs/PointCloud2")
        return topic
    clouds = sorted(name for name, kind in types.items() if kind in POINTCLOUD2)
    if not clouds:
        raise CaptureInputError(f"{path}: no sensor_msgs/PointCloud2 topic; topics: {listing}")
    if len(clouds) > 1:
        raise CaptureInputError(f"{path}: several PointCloud2 topics {clouds}; choose one with --topic")
    return clouds[0]


def bag_frames(path: Path, topic: str | None, notes: list[str]) -> Iterator[Frame]:
    """ROS 1 ``.bag`` or ROS 2 bag folder (``.db3``/``.mcap`` inside: pass the folder or the file)."""
    from rosbags.highlevel import AnyReader

    bag = path.parent if path.suffix.lower() in (".db3", ".mcap") else path
    cloud = _Cloud(path, notes)
    try:
        with AnyReader([bag]) as reader:
            types = {connection.topic: connection.msgtype for connection in reader.connections}
            chosen = _choose_topic(path, types, topic)
            statics = [c for c in reader.connections if c.msgtype in TF_STATIC and c.topic == "/tf_static"]
            for connection, _, raw in reader.messages(connections=statics) if statics else ():  # [] reads all
                cloud.add_tf(reader.deserialize(raw, connection.msgtype))
            wanted = [c for c in reader.connections if c.topic == chosen]
            for index, (connection, receive_ns, raw) in enumerate(reader.messages(connections=wanted)):
                yield cloud.frame(reader.deserialize(raw, connection.msgtype), receive_ns, index, chosen)
    except CaptureInputError:
        raise
    except Exception as error:  # rosbags raises its own errors and struct/zstd/sqlite ones on broken bags
        raise CaptureInputError(f"{path}: unreadable bag ({type(error).__name__}: {error})") from error
    cloud.summarise()


def mcap_frames(path: Path, topic: str | None, notes: list[str]) -> Iterator[Frame]:
    """A bare ``.mcap`` file of ROS 2 (CDR) messages."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    cloud = _Cloud(path, notes)
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None:
                raise CaptureInputError(f"{path}: MCAP without a summary section (truncated?)")
            types = {channel.topic: summary.schemas[channel.schema_id].name for channel in summary.channels.values()}
            chosen = _choose_topic(path, types, topic)
            if "/tf_static" in types and types["/tf_static"] in TF_STATIC:
                for _, _, _, message in reader.iter_decoded_messages(topics=["/tf_static"]):
                    cloud.add_tf(message)
            for index, (_, _, record, message) in enumerate(reader.iter_decoded_messages(topics=[chosen])):
                yield cloud.frame(message, record.log_time, index, chosen)
    except CaptureInputError:
        raise
    except Exception as error:  # mcap raises its own errors on bad records, struct errors on short ones
        raise CaptureInputError(f"{path}: unreadable MCAP ({type(error).__name__}: {error})") from error
    cloud.summarise()


def _udp_payloads(path: Path, limit: int = 64) -> list[tuple[int, bytes]]:
    """(destination port, payload) of the first UDP packets of a PCAP."""
    import dpkt

    found = []
    try:
        with path.open("rb") as stream:
            for _, buffer in dpkt.pcap.Reader(stream):
                try:
                    packet = dpkt.ethernet.Ethernet(buffer).data.data
                except (dpkt.UnpackError, AttributeError):
                    continue
                if isinstance(packet, dpkt.udp.UDP):
                    found.append((packet.dport, bytes(packet.data)))
                if len(found) >= limit:
                    break
    except (ValueError, dpkt.UnpackError) as error:
        raise CaptureInputError(f"{path}: not a readable PCAP file ({error})") from error
    return found


def velodyne_frames(path: Path, notes: list[str]) -> Iterator[Frame]:
    """One frame per rotation from the 1206-byte Velodyne data packets of a PCAP."""
    import velodyne_decoder as vd

    udp = _udp_payloads(path)
    payloads = [data for _, data in udp if len(data) == VELODYNE_PAYLOAD]
    if not payloads:
        ports = sorted({port for port, _ in udp})
        hint = " (Ouster ports: give its metadata JSON with --meta)" if set(ports) & set(OUSTER_PORTS) else ""
        raise CaptureInputError(
            f"{path}: no Velodyne data packets ({VELODYNE_PAYLOAD}-byte UDP payloads); UDP ports seen: {ports}{hint}"
        )
    product = payloads[0][-1]
    config = vd.Config()
    if product in VELODYNE_PRODUCTS:
        config.model = getattr(vd.Model, VELODYNE_PRODUCTS[product])
    try:
        for index, (stamp, cloud) in enumerate(vd.read_pcap(str(path), config)):
            source = f"{path}[rotation {index}]"
            timestamp = stamp.device if stamp.device > 0 else stamp.host
            yield float(timestamp), checked_points(np.asarray(cloud)[:, :3], source), source
    except CaptureInputError:
        raise
    except Exception as error:  # the decoder raises ValueError/RuntimeError on unknown models and bad packets
        raise CaptureInputError(f"{path}: Velodyne packets not decodable ({type(error).__name__}: {error})") from error
    model = VELODYNE_PRODUCTS.get(product, "HDL-64E (detected from its calibration packets)")
    notes.append(f"Velodyne {model}: one frame per rotation, sensor time stamps")


def ouster_frames(path: Path, meta: Path | None, notes: list[str]) -> Iterator[Frame]:
    """One frame per rotation from an Ouster PCAP and its sensor metadata JSON."""
    if meta is None:
        raise CaptureInputError(f"{path}: an Ouster PCAP needs its sensor metadata JSON: --meta metadata.json")
    if not meta.is_file():
        raise CaptureInputError(f"{meta}: no such metadata file (for {path})")
    from ouster.sdk import open_source
    from ouster.sdk.core import ChanField, XYZLut

    try:
        source = open_source(str(path), meta=[str(meta)], collate=False)  # one sensor: collation costs 40 %
        lut = XYZLut(source.sensor_info[0])
    except Exception as error:  # the SDK raises RuntimeError/ValueError/its own on bad metadata
        raise CaptureInputError(f"{path}: Ouster recording not readable with {meta.name} ({error})") from error
    found = 0
    try:
        for index, frames in enumerate(source):
            frame = frames[0]
            valid = frame.timestamp[(frame.status & 1) > 0] if frame is not None else ()
            if not len(valid):  # no frame, or a rotation without one valid column
                continue
            ranges = frame.field(ChanField.RANGE)
            points = np.compress(ranges.reshape(-1) > 0, lut(ranges).reshape(-1, 3), axis=0)
            label = f"{path}[rotation {index}]"
            found += 1
            yield float(valid[0]) * 1e-9, checked_points(points, label), label
    except CaptureInputError:
        raise
    except Exception as error:  # the SDK raises RuntimeError/ValueError on packets it cannot parse
        raise CaptureInputError(f"{path}: Ouster packets not decodable ({type(error).__name__}: {error})") from error
    finally:
        source.close()
    if not found:
        raise CaptureInputError(f"{path}: no Ouster lidar packets that match {meta.name} (another sensor's PCAP?)")
    notes.append("Ouster: one frame per rotation, first valid column's sensor time stamp")


def recording_frames(path: str | Path, topic: str | None = None, meta: str | Path | None = None,
                     sensor_height: float | None = None,
                     notes: list[str] | None = None) -> Iterator[Frame]:  # fmt: skip
    """Frames of a recording, one at a time (see the module docstring); ``notes`` collects what
    the user should know (time source, dropped points, transforms) once the recording is read."""
    path = Path(path)
    notes = [] if notes is None else notes
    if not path.exists():
        raise CaptureInputError(f"{path}: no such file or folder")
    suffix = path.suffix.lower()
    if suffix == ".pcap":
        frames = ouster_frames(path, Path(meta) if meta else None, notes) if meta else velodyne_frames(path, notes)
    elif suffix == ".mcap" and not (path.parent / "metadata.yaml").exists():
        frames = mcap_frames(path, topic, notes)
    else:
        frames = bag_frames(path, topic, notes)
    if sensor_height is not None:
        notes.append(f"points lifted by the sensor height {sensor_height:g} m (ground at z = 0)")
    lift = np.array([0.0, 0.0, sensor_height or 0.0])
    for timestamp, points, source in frames:
        yield timestamp, points + lift if sensor_height else points, source


def read_recording(path: str | Path, topic: str | None = None, meta: str | Path | None = None,
                   sensor_height: float | None = None, fps: float = 10.0) -> PointSequence:  # fmt: skip
    """A whole recording as a ``PointSequence`` (offline capture)."""
    notes: list[str] = []
    times, frames, sources, held = [], [], [], 0
    for timestamp, points, source in recording_frames(path, topic, meta, sensor_height, notes):
        times.append(timestamp)
        sources.append(source)
        held += points.nbytes
        if held <= EAGER_BYTES:
            frames.append(points)
    if not sources:
        raise CaptureInputError(f"{path}: the recording holds no frame on the chosen topic")
    timestamps = np.asarray(times, dtype=np.float64)
    check_timestamps(timestamps, sources)
    if held > EAGER_BYTES:  # full sweeps: decoded again as capture goes, one frame in memory at a time
        frames = LazyFrames(len(sources), lambda: (p for _, p, _ in recording_frames(path, topic, meta, sensor_height)))
        notes.append(f"{held / 2**30:.1f} GiB of points: frames are decoded as capture needs them")
    return PointSequence(frames, timestamps, sources, nominal_fps(timestamps, fps), notes)
