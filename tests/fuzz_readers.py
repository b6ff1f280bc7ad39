"""Property-based fuzzing of every reader (run by tests/test_fuzz.py in its own process).

Each reader gets a valid file of its format, then Hypothesis truncates it, flips bits in it,
overwrites its header with random bytes, or appends junk. The property: the reader returns data
or raises its named error (``CaptureInputError``, ``MotionFileError``, ``BodyModelFileError``,
``DatasetFormatError``, ``CheckpointError``); it never crashes the process, never takes more
than the per-example deadline, and never takes the process past 2 GiB more address space than
it had after the imports (``RLIMIT_AS``: an allocation beyond that is a ``MemoryError``, which
fails the property).

    python tests/fuzz_readers.py [EXAMPLES_PER_READER]
"""

from __future__ import annotations

import io
import pickle
import resource
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from livehps.body.io import BodyModelFileError, load_body_model_data
from livehps.capture.io import CaptureInputError, read_frame, read_input
from livehps.capture.stream import StreamStats, decode_frame, encode_frame, tcp_messages
from livehps.data.sources import DatasetFormatError, read_pickle
from livehps.models.checkpoint import CheckpointError, load_checkpoint
from livehps.motion.bvh import parse_bvh
from livehps.motion.clip import MotionFileError

FOLDER = Path(tempfile.mkdtemp(prefix="livehps-fuzz-"))
RNG = np.random.default_rng(0)
CLOUD = RNG.normal([6, 0, 0.9], 0.3, (64, 3)).astype(np.float32)


def valid_files() -> dict[str, tuple[bytes, str]]:
    """name -> (bytes of a valid file, suffix)."""
    import laspy
    import trimesh
    from pypcd4 import Encoding, PointCloud

    files = {}
    for encoding in (Encoding.ASCII, Encoding.BINARY, Encoding.BINARY_COMPRESSED):
        path = FOLDER / f"seed_{encoding.value}.pcd"
        PointCloud.from_xyz_points(CLOUD).save(path, encoding=encoding)
        files[f"pcd {encoding.value}"] = (path.read_bytes(), ".pcd")
    path = FOLDER / "seed.ply"
    trimesh.PointCloud(CLOUD).export(path)
    files["ply"] = (path.read_bytes(), ".ply")
    las = laspy.create(point_format=0, file_version="1.2")
    las.header.scales, las.header.offsets = [0.001] * 3, [0, 0, 0]
    las.x, las.y, las.z = CLOUD[:, 0], CLOUD[:, 1], CLOUD[:, 2]
    las.write(FOLDER / "seed.las")
    files["las"] = ((FOLDER / "seed.las").read_bytes(), ".las")
    files["bin"] = (np.concatenate([CLOUD, np.ones((64, 1), np.float32)], 1).tobytes(), ".bin")
    buffer = io.BytesIO()
    np.save(buffer, CLOUD)
    files["npy"] = (buffer.getvalue(), ".npy")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, points=np.stack([CLOUD] * 4), timestamps=np.arange(4) / 10.0)
    files["npz sequence"] = (buffer.getvalue(), ".npz")
    bvh = Path(__file__).with_name("test_broken_inputs.py").read_text().split('BVH = """')[1].split('"""')[0]
    files["bvh"] = (bvh.encode(), ".bvh")
    files["dataset pickle"] = (pickle.dumps({"points": CLOUD, "gt": np.zeros(72), "name": "x"}, protocol=2), ".pkl")
    body = load_body_model_data()
    smpl = {"v_template": body.v_template[:50], "weights": body.weights[:50], "f": body.faces[:20] % 50}
    files["smpl pickle"] = (pickle.dumps(smpl, protocol=2), ".pkl")
    buffer = io.BytesIO()
    torch.save({"model": {"w": torch.zeros(4)}, "model_config": {}, "architecture": "livehps++", "body_digest": "x",
                "body_path": "", "step": 1}, buffer)  # fmt: skip
    files["checkpoint"] = (buffer.getvalue(), ".pt")
    from test_recordings import write_bag, write_mcap

    from livehps.lidar import packets

    clouds = [CLOUD.astype(np.float64)] * 3
    write_bag(FOLDER / "seed.bag", 1, clouds, "float32, intensity, padded")
    files["ros1 bag"] = ((FOLDER / "seed.bag").read_bytes(), ".bag")
    write_mcap(FOLDER / "seed.mcap", clouds, "not dense")
    files["mcap"] = ((FOLDER / "seed.mcap").read_bytes(), ".mcap")
    distances = np.full((12, 32), 5.0)
    payloads = [(k * 0.001, packets.velodyne_packet(np.arange(12) * 40 + 480 * k, distances, np.zeros((12, 32)), k))
                for k in range(80)]  # fmt: skip
    packets.write_pcap(FOLDER / "seed.pcap", payloads)
    files["velodyne pcap"] = ((FOLDER / "seed.pcap").read_bytes(), ".pcap")
    return files


READERS = {  # name prefix -> (reader of a path, the errors it may raise)
    "pcd": (read_frame, CaptureInputError),
    "ply": (read_frame, CaptureInputError),
    "las": (read_frame, CaptureInputError),
    "bin": (read_frame, CaptureInputError),
    "npy": (read_frame, CaptureInputError),
    "npz": (read_input, CaptureInputError),
    "bvh": (parse_bvh, MotionFileError),
    "dataset": (read_pickle, DatasetFormatError),
    "smpl": (load_body_model_data, BodyModelFileError),
    "checkpoint": (load_checkpoint, CheckpointError),
    "ros1": (read_input, CaptureInputError),
    "mcap": (read_input, CaptureInputError),
    "velodyne": (read_input, CaptureInputError),
}


mutation = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.lists(st.tuples(st.floats(0, 1), st.integers(1, 255)), min_size=1, max_size=8)),
    st.tuples(st.just("header"), st.binary(min_size=1, max_size=64)),
    st.tuples(st.just("append"), st.binary(min_size=1, max_size=256)),
)


def mutate(data: bytes, how) -> bytes:
    kind, detail = how
    if kind == "truncate":
        return data[: int(detail * len(data))]
    if kind == "flip":
        out = bytearray(data)
        for where, bits in detail:
            out[min(int(where * len(out)), len(out) - 1)] ^= bits
        return bytes(out)
    if kind == "header":
        return detail + data[len(detail) :]
    return data + detail


def check_reader(name: str, seed: bytes, suffix: str, examples: int) -> None:
    reader, allowed = READERS[name.split()[0]]

    @settings(max_examples=examples, deadline=5000, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(how=mutation)
    def property_(how) -> None:
        path = FOLDER / f"case{suffix}"
        path.write_bytes(mutate(seed, how))
        try:
            reader(path)
        except allowed:
            pass

    property_()


def check_stream_frames(examples: int) -> None:
    seed = b"".join(encode_frame(CLOUD, k * 0.1, k) for k in range(3))

    @settings(max_examples=examples, deadline=5000, database=None, derandomize=True)
    @given(how=mutation, cut=st.integers(1, 4096))
    def property_(how, cut) -> None:
        data = mutate(seed, how)
        for message in tcp_messages(iter([data[k : k + cut] for k in range(0, len(data), cut)]), StreamStats()):
            try:
                decode_frame(message, "fuzz")
            except CaptureInputError:
                pass
        try:
            decode_frame(data, "fuzz")  # as one UDP datagram
        except CaptureInputError:
            pass

    property_()


def main() -> None:
    examples = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    files = valid_files()
    with open("/proc/self/status") as status:
        vm_kb = int(status.read().split("VmSize:")[1].split()[0])
    limit = vm_kb * 1024 + (2 << 30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    for name, (seed, suffix) in files.items():
        check_reader(name, seed, suffix, examples)
        print(f"fuzzed {name}: {examples} mutations", flush=True)
    check_stream_frames(examples)
    print(f"fuzzed stream frames: {examples} mutations")
    print("FUZZ OK")


if __name__ == "__main__":
    main()
