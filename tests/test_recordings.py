"""Recordings written by the real libraries (rosbags, mcap-ros2-support, pypcd4, dpkt, ouster-sdk)
from our simulated scans read back to the same points, and capture to the same joints as .npy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from livehps.body import BodyModel
from livehps.capture.io import CaptureInputError, read_frame, read_input
from livehps.capture.pipeline import capture_sequence
from livehps.capture.recording import recording_frames
from livehps.cli import app
from livehps.config import from_dict
from livehps.lidar import packets
from livehps.lidar.raycast import HUMAN, MeshInstance
from livehps.lidar.sensor import load_sensor
from livehps.models import build_model
from livehps.models.windowing import MIRROR_BY_DEFAULT
from livehps.motion.procedural import locomotion
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence, place_motion, pose_frames
from livehps.train.loop import model_config, save_model

N_FRAMES = 12
SENSOR_HEIGHT = 1.5


@pytest.fixture(scope="module")
def body_rec() -> BodyModel:
    return BodyModel()


@pytest.fixture(scope="module")
def model(body_rec):
    torch.manual_seed(0)
    return build_model("livehps++", model_config("small", {}), body=body_rec).eval()


@pytest.fixture(scope="module")
def clouds(body_rec) -> list[np.ndarray]:
    """Cropped frames of a synthesised walker (the synthesis output), as float32 like a driver's."""
    config = from_dict(SynthConfig, {"frames_per_sequence": N_FRAMES, "distance_m": [7.0, 8.0],
                                     "static": {"count": [0, 0]}, "dynamic": {"count": [0, 0]}})  # fmt: skip
    record = generate_sequence(config, load_sensor("os1-64"), body_rec, [locomotion(5, body_rec, seconds=3)],
                               (0, 0, 0))  # fmt: skip
    offsets = record["raw_offsets"]
    raw = record["raw_points"].astype(np.float32).astype(np.float64)
    return [raw[offsets[k] : offsets[k + 1]] for k in range(len(offsets) - 1)]


@pytest.fixture(scope="module")
def walker(body_rec):
    """Posed vertices (T, V, 3) of a walker 6-7 m from a sensor at the origin (world frame, m)."""
    rng = np.random.default_rng(1)
    walk = locomotion(2, body_rec, seconds=N_FRAMES / 10 + 1, fps=10.0).slice(0, N_FRAMES)
    vertices, _ = pose_frames(place_motion(walk, body_rec, np.array([6.0, 1.0]), rng), body_rec)
    return vertices


def captured_joints(model, sequence) -> np.ndarray:
    return capture_sequence(model, sequence).joints


def npy_folder(path, frames) -> None:
    path.mkdir()
    for k, points in enumerate(frames):
        np.save(path / f"{k:06d}.npy", points)


# --- PointCloud2 in every layout ------------------------------------------------------------------

LAYOUTS = {  # name: (x/y/z numpy type, offsets, point_step, big endian, rows, NaN rows)
    "float32, intensity, padded": ("f4", (0, 4, 8), 32, False, 1, 0),
    "float64": ("f8", (0, 8, 16), 24, False, 1, 0),
    "not dense": ("f4", (4, 8, 12), 16, False, 1, 5),
    "organised, big endian, padded rows": ("f4", (0, 4, 8), 16, True, 2, 0),
}


def cloud_fields(points: np.ndarray, layout: str, rng) -> dict:
    """The fields of a PointCloud2 holding ``points`` in ``layout`` (data as uint8)."""
    kind, offsets, step, big, rows, nans = LAYOUTS[layout]
    order = ">" if big else "<"
    if nans:
        points = np.insert(points, rng.integers(0, len(points), nans), np.nan, axis=0)
    width = -(-len(points) // rows)
    points = np.concatenate([points, np.full((width * rows - len(points), 3), np.nan)])  # rows filled with NaN
    table = np.zeros(len(points), dtype={"names": list("xyz"), "formats": [order + kind] * 3, "offsets": offsets,
                                         "itemsize": step})  # fmt: skip
    for k, axis in enumerate("xyz"):
        table[axis] = points[:, k]
    row_step = width * step + (8 if rows > 1 else 0)
    data = np.zeros((rows, row_step), dtype=np.uint8)
    data[:, : width * step] = table.view(np.uint8).reshape(rows, width * step)
    datatype = 7 if kind == "f4" else 8
    fields = [{"name": axis, "offset": offsets[k], "datatype": datatype, "count": 1} for k, axis in enumerate("xyz")]
    dense = not nans and width * rows == len(points)
    return {"height": rows, "width": width, "fields": fields, "is_bigendian": big, "point_step": step,
            "row_step": row_step, "data": data.reshape(-1), "is_dense": dense}  # fmt: skip


def ros_header(typestore, stamp_ns: int, frame_id: str):
    types = typestore.types
    header = {"stamp": types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
              "frame_id": frame_id}  # fmt: skip
    if "seq" in typestore.FIELDDEFS["std_msgs/msg/Header"][1][0]:  # ROS 1 headers carry a sequence number
        header["seq"] = 0
    return types["std_msgs/msg/Header"](**header)


def ros_message(typestore, fields: dict, stamp_ns: int, frame_id: str = "lidar"):
    point_fields = [typestore.types["sensor_msgs/msg/PointField"](**f) for f in fields["fields"]]
    return typestore.types["sensor_msgs/msg/PointCloud2"](header=ros_header(typestore, stamp_ns, frame_id),
                                                          **{**fields, "fields": point_fields})  # fmt: skip


def tf_message(typestore, parent: str, child: str, translation, quaternion):
    types = typestore.types
    transform = types["geometry_msgs/msg/Transform"](
        translation=types["geometry_msgs/msg/Vector3"](*translation),
        rotation=types["geometry_msgs/msg/Quaternion"](*quaternion),
    )
    stamped = types["geometry_msgs/msg/TransformStamped"](header=ros_header(typestore, 0, parent), child_frame_id=child,
                                                          transform=transform)  # fmt: skip
    return types["tf2_msgs/msg/TFMessage"](transforms=[stamped])


STAMP0 = 1_700_000_000 * 10**9


def write_bag(path, version: int, clouds, layout: str, stamps: bool = True, tf=None) -> None:
    """A ROS 1 bag or a ROS 2 sqlite3 bag of ``clouds`` on /points, written by rosbags."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    rng = np.random.default_rng(0)
    typestore = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in typestore.types:
        typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    if version == 1:
        from rosbags.rosbag1 import Writer

        serialise = typestore.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        serialise = typestore.serialize_cdr
    cloud_type, tf_type = "sensor_msgs/msg/PointCloud2", "tf2_msgs/msg/TFMessage"
    with Writer(path) as writer:
        connection = writer.add_connection("/points", cloud_type, typestore=typestore)
        if tf is not None:
            tf_connection = writer.add_connection("/tf_static", tf_type, typestore=typestore)
            writer.write(tf_connection, STAMP0, serialise(tf_message(typestore, *tf), tf_type))
        for k, points in enumerate(clouds):
            stamp = STAMP0 + k * 100_000_000
            message = ros_message(typestore, cloud_fields(points, layout, rng), stamp if stamps else 0)
            writer.write(connection, stamp + 5_000_000, serialise(message, cloud_type))


def write_mcap(path, clouds, layout: str) -> None:
    """A bare MCAP of ROS 2 messages, written by mcap-ros2-support."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(0)
    msgdef = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef("sensor_msgs/msg/PointCloud2", ros_version=2)[0]
    with open(path, "wb") as stream:
        writer = Writer(stream)
        schema = writer.register_msgdef("sensor_msgs/msg/PointCloud2", msgdef)
        for k, points in enumerate(clouds):
            stamp = STAMP0 + k * 100_000_000
            fields = cloud_fields(points, layout, rng)
            message = {"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "lidar"},
                       **fields, "data": fields["data"].tobytes()}  # fmt: skip
            writer.write_message("/points", schema, message, log_time=stamp, publish_time=stamp)
        writer.finish()


def write_ros2_mcap_bag(folder, clouds, layout: str, scratch) -> None:
    """A ROS 2 bag with mcap storage: the MCAP by mcap-ros2-support, metadata.yaml as rosbags
    writes it for the same topic (storage identifier and file name switched to mcap)."""
    write_bag(scratch, 2, clouds[:1], layout)
    folder.mkdir()
    write_mcap(folder / f"{folder.name}_0.mcap", clouds, layout)
    metadata = (scratch / "metadata.yaml").read_text().replace("sqlite3", "mcap")
    metadata = metadata.replace(f"{scratch.name}.db3", f"{folder.name}_0.mcap").replace(
        "message_count: 1", f"message_count: {len(clouds)}"
    )
    (folder / "metadata.yaml").write_text(metadata)


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_bags_and_mcap_read_back_every_layout(clouds, tmp_path, layout):
    """ROS 1 bag, ROS 2 sqlite3 bag, ROS 2 mcap bag and a bare MCAP: the same points and stamps."""
    recordings = {"ros1": tmp_path / "a.bag", "ros2 sqlite3": tmp_path / "b", "mcap": tmp_path / "c.mcap",
                  "ros2 mcap": tmp_path / "d"}  # fmt: skip
    write_bag(recordings["ros1"], 1, clouds, layout)
    write_bag(recordings["ros2 sqlite3"], 2, clouds, layout)
    write_mcap(recordings["mcap"], clouds, layout)
    write_ros2_mcap_bag(recordings["ros2 mcap"], clouds, layout, tmp_path / "scratch")
    for kind, path in recordings.items():
        sequence = read_input(path)
        assert len(sequence) == len(clouds), kind
        for read, written in zip(sequence.frames, clouds, strict=True):
            np.testing.assert_array_equal(read, written, err_msg=f"{kind}, {layout}")
        np.testing.assert_allclose(sequence.timestamps - STAMP0 * 1e-9, np.arange(len(clouds)) * 0.1, atol=1e-6)
        assert "timestamps from header.stamp" in sequence.notes
        dropped = [n for n in sequence.notes if "non-finite" in n]
        assert bool(dropped) == (LAYOUTS[layout][5] > 0 or LAYOUTS[layout][4] > 1), (kind, sequence.notes)
    # the .db3 file stands for its bag folder
    assert len(read_input(next(recordings["ros2 sqlite3"].glob("*.db3")))) == len(clouds)


def test_bag_capture_matches_npy_and_cli(model, clouds, tmp_path):
    """Capture from a ROS 2 bag = capture from .npy files of the same scans (within 1 mm); the
    bag-time fallback and a /tf_static transform are applied and said."""
    npy_folder(tmp_path / "npy", clouds)
    write_bag(tmp_path / "bag", 2, clouds, "float32, intensity, padded")
    reference = captured_joints(model, read_input(tmp_path / "npy"))
    np.testing.assert_allclose(captured_joints(model, read_input(tmp_path / "bag")), reference, atol=1e-3)
    # no header stamps -> receive times; a static transform lidar -> base: 90 deg about z, 1.5 m up
    quaternion = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))
    write_bag(tmp_path / "tf.bag", 1, clouds, "float64", stamps=False, tf=("base", "lidar", (0, 0, 1.5), quaternion))
    moved = read_input(tmp_path / "tf.bag")
    expected = np.stack([-clouds[3][:, 1], clouds[3][:, 0], clouds[3][:, 2] + 1.5], 1)
    np.testing.assert_allclose(moved.frames[3], expected, atol=1e-9)
    assert any("receive time" in n for n in moved.notes) and any("lidar -> base" in n for n in moved.notes)
    np.testing.assert_allclose(np.diff(moved.timestamps), 0.1, atol=1e-6)
    # the CLI: summary and outputs
    checkpoint = save_model(tmp_path / "model.pt", model, "livehps++", model.body)
    result = CliRunner().invoke(app, ["capture", str(tmp_path / "bag"), "--out", str(tmp_path / "out"),
                                      "--checkpoint", str(checkpoint), "--formats", "npz"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert f"{len(clouds)} frames" in result.output and "header.stamp" in result.output
    saved = np.load(tmp_path / "out" / "motion.npz")
    model.mirror = MIRROR_BY_DEFAULT  # the CLI runs capture's defaults
    try:
        np.testing.assert_allclose(saved["joints"], captured_joints(model, read_input(tmp_path / "npy")), atol=1e-3)
    finally:
        del model.mirror  # back to the class's (the shared fixture's) setting


def test_pcd_every_encoding_through_pypcd4(clouds, tmp_path):
    from pypcd4 import Encoding, PointCloud

    points = clouds[0].astype(np.float32)
    intensity = np.linspace(0, 1, len(points), dtype=np.float32)[:, None]
    for encoding in (Encoding.ASCII, Encoding.BINARY, Encoding.BINARY_COMPRESSED):
        path = tmp_path / f"{encoding.value}.pcd"
        PointCloud.from_xyzi_points(np.concatenate([points, intensity], 1)).save(path, encoding=encoding)
        np.testing.assert_allclose(read_frame(path), points, atol=1e-6 if encoding == Encoding.ASCII else 0)
    truncated = tmp_path / "cut.pcd"
    truncated.write_bytes((tmp_path / "binary.pcd").read_bytes()[:-50])
    with pytest.raises(CaptureInputError, match=r"cut\.pcd: unreadable PCD, truncated"):
        read_frame(truncated)


# --- vendor packets -------------------------------------------------------------------------------


def walker_scenes(walker, body_rec):
    return [[MeshInstance(vertices, body_rec.faces.numpy(), HUMAN, 0)] for vertices in walker]


def test_velodyne_pcap_round_trip_and_capture(model, walker, body_rec, tmp_path):
    """A simulated VLP-16 scan in the documented packet format, decoded by velodyne-decoder, lies
    within 1 cm of the ray-cast points; capture from the .pcap = capture from .npy of the same scans."""
    payloads, hits = packets.vlp16_scans(walker_scenes(walker, body_rec), np.array([0, 0, SENSOR_HEIGHT]))
    packets.write_pcap(tmp_path / "vlp16.pcap", payloads)
    sequence = read_input(tmp_path / "vlp16.pcap", sensor_height=SENSOR_HEIGHT)
    assert len(sequence) == N_FRAMES and any("VLP16" in n for n in sequence.notes)
    np.testing.assert_allclose(np.diff(sequence.timestamps), 0.1, atol=2e-3)  # the last closes on its last packet
    for decoded, truth in zip(sequence.frames, hits, strict=True):
        assert len(decoded) == len(truth) > 50
        distance, _ = cKDTree(truth).query(decoded)
        assert distance.max() < 0.01, distance.max()
    npy_folder(tmp_path / "npy", sequence.frames)
    np.testing.assert_allclose(captured_joints(model, sequence), captured_joints(model, read_input(tmp_path / "npy")),
                               atol=1e-3)  # fmt: skip


def test_ouster_pcap_round_trip_and_capture(model, walker, tmp_path, body_rec):
    """Ouster packets made by ouster-sdk from ranges cast along the SDK's own rays, read back
    through the SDK with the metadata JSON: within 1 cm of the ray-cast points."""
    from ouster.sdk.pcap import record

    info = packets.ouster_info(beams=64, columns=512)
    all_packets, hits = packets.ouster_scans(info, walker_scenes(walker, body_rec), np.array([0, 0, SENSOR_HEIGHT]))
    record(all_packets, str(tmp_path / "os1.pcap"))
    (tmp_path / "os1.json").write_text(info.to_json_string())
    sequence = read_input(tmp_path / "os1.pcap", meta=tmp_path / "os1.json", sensor_height=SENSOR_HEIGHT)
    assert len(sequence) == N_FRAMES
    np.testing.assert_allclose(np.diff(sequence.timestamps), 0.1, atol=1e-6)
    for decoded, truth in zip(sequence.frames, hits, strict=True):
        assert len(decoded) == len(truth) > 50
        assert cKDTree(truth).query(decoded)[0].max() < 0.01
    npy_folder(tmp_path / "npy", sequence.frames)
    np.testing.assert_allclose(captured_joints(model, sequence), captured_joints(model, read_input(tmp_path / "npy")),
                               atol=1e-3)  # fmt: skip


def test_bad_recordings_fail_in_one_line(clouds, tmp_path):
    write_bag(tmp_path / "good.bag", 1, clouds[:3], "float64", tf=("base", "lidar", (0, 0, 0), (0, 0, 0, 1)))
    truncated = tmp_path / "cut.bag"
    truncated.write_bytes((tmp_path / "good.bag").read_bytes()[:3000])
    cases = [
        (truncated, {}, r"cut\.bag: unreadable bag"),
        (tmp_path / "good.bag", {"topic": "/nope"}, r"good\.bag: no topic '/nope'; topics: /points \(sensor_msgs"),
        (tmp_path / "good.bag", {"topic": "/tf_static"}, r"/tf_static is tf2_msgs/msg/TFMessage, not sensor_msgs"),
    ]
    # an Ouster PCAP read as Velodyne, a Velodyne PCAP read as Ouster, a missing metadata file
    info = packets.ouster_info(beams=16, columns=512)
    from ouster.sdk.pcap import record

    record(packets.ouster_packets(info, np.full((16, 512), 5000, np.uint32), 0, 10**9), str(tmp_path / "os.pcap"))
    (tmp_path / "os.json").write_text(info.to_json_string())
    packets.write_pcap(tmp_path / "vlp.pcap", [(0.0, packets.velodyne_packet(np.arange(12) * 40, np.full((12, 32), 5.0),
                                                                            np.zeros((12, 32)), 0))])  # fmt: skip
    cases += [
        (tmp_path / "os.pcap", {}, r"os\.pcap: no Velodyne data packets.*ports seen: \[7502\].*--meta"),
        (tmp_path / "vlp.pcap", {"meta": tmp_path / "os.json"}, r"vlp\.pcap: no Ouster lidar packets"),
        (tmp_path / "os.pcap", {"meta": tmp_path / "absent.json"}, r"absent\.json: no such metadata file"),
    ]
    for path, options, message in cases:
        with pytest.raises(CaptureInputError, match=message):
            read_input(path, **options)
    result = CliRunner().invoke(app, ["capture", str(tmp_path / "good.bag"), "--out", str(tmp_path / "o"),
                                      "--topic", "/nope"])  # fmt: skip
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert [line for line in result.output.splitlines() if line.strip()] == [
        line for line in result.output.splitlines() if line.startswith("error: ")
    ]


def test_stream_replays_a_recording(model, clouds, tmp_path):
    """``livehps stream BAG``: every frame posed, at the recording's pace when rate = 1."""
    import time

    write_bag(tmp_path / "s.bag", 1, clouds, "float32, intensity, padded")
    started = time.perf_counter()
    frames = list(recording_frames(tmp_path / "s.bag"))
    assert len(frames) == len(clouds)
    from livehps.capture.stream import source_frames

    started = time.perf_counter()
    replayed = list(source_frames(str(tmp_path / "s.bag"), 10.0, 1.0, rate=2.0))
    elapsed = time.perf_counter() - started
    assert [f[0] for f in replayed] == list(range(len(clouds)))
    assert (len(clouds) - 1) * 0.05 * 0.9 <= elapsed < (len(clouds) - 1) * 0.05 + 1.0
    checkpoint = save_model(tmp_path / "model.pt", model, "livehps++", model.body)
    result = CliRunner().invoke(app, ["stream", str(tmp_path / "s.bag"), "--out", str(tmp_path / "o"), "--checkpoint",
                                      str(checkpoint), "--rate", "0", "--every-frame"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert np.load(tmp_path / "o" / "stream.npz")["poses"].shape == (len(clouds), 72)
