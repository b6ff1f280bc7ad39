"""Live capture: frames arrive one by one, poses leave with bounded latency.

A causal sliding window holds the last L preprocessed frames (a fixed-size ring: memory does not
grow however long the stream runs); every new frame runs the network once on that window and
emits the newest frame's pose. Until L frames have arrived the window is padded with the first.

Sources: a directory being written (new frame files picked up in name order once their size is
stable), a recording (ROS bag, MCAP, PCAP) replayed at its own rate, and point frames over UDP or
TCP on a local port, one message per frame:
``b"LHPS"``, uint32 frame id, float64 timestamp (s), uint32 point count N, then N x 3 float32
(little endian). A UDP datagram holds at most 5,400 points (65,507 bytes); use TCP for more.
"""

from __future__ import annotations

import os
import socket
import struct
import time
from collections import Counter, deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from livehps.capture.io import MAX_POINTS, CaptureInputError, checked_points, frame_suffixes, read_frame
from livehps.models.segmenter import keep_human, motion_from_pairs, pair_distances
from livehps.models.windowing import NO_VERTICES
from livehps.preprocess import normalise_frame

HEADER = struct.Struct("<4sIdI")
MAGIC = b"LHPS"
UDP_MAX_POINTS = (65_507 - HEADER.size) // 12


class BadMessage(CaptureInputError):
    """One message (or file) of a stream that cannot be a frame; ``reason`` is its short kind."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


@dataclass
class StreamStats:
    """What a stream source skipped: reason -> count (reported at the end, never fatal)."""

    dropped: Counter = field(default_factory=Counter)

    def drop(self, reason: str) -> None:
        self.dropped[reason] += 1

    def summary(self) -> str:
        return ", ".join(f"{count} {reason}" for reason, count in self.dropped.most_common()) or "none"


@dataclass
class StreamPose:
    """The pose of one streamed frame: axis-angle (24, 3), SMPL trans (3,), betas (10,), joints
    (24, 3) global, the frame's timestamp (s) and the processing latency (s)."""

    frame_id: int
    timestamp: float
    poses: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    joints: np.ndarray
    latency_s: float


class StreamCapture:
    """Causal sliding-window capture (see the module docstring)."""

    def __init__(self, model, n_points: int = 256):
        self.model = model
        self.length = model.config.window
        self.n_points = n_points
        self.points: deque[np.ndarray] = deque(maxlen=self.length)
        self.loc: deque[np.ndarray] = deque(maxlen=self.length)
        self.valid: deque[bool] = deque(maxlen=self.length)
        # with a segmenter: each frame's kept points, loc and validity, segmented once, at the first
        # network run after it arrived (from the window up to then: causal); None until then
        self.segmented: deque[tuple[np.ndarray, np.ndarray, bool] | None] = deque(maxlen=self.length)
        # with a motion-feature segmenter: each frame's ``pair_distances`` to the frame before it
        # (None for the first), computed once as it arrives; they do not depend on the window
        self.pairs: deque[tuple[torch.Tensor, torch.Tensor] | None] = deque(maxlen=self.length)
        self.last_loc: np.ndarray | None = None

    def add(self, points: np.ndarray) -> None:
        """Preprocess one frame of world points (N, 3) into the window (no network run)."""
        centred, loc, valid = normalise_frame(points, self.n_points)
        if not valid:  # an empty frame: hold the last known position (Loc interpolation is not causal)
            loc = self.last_loc if self.last_loc is not None else loc
        self.last_loc = loc
        segmenter = self.model.segmenter
        if segmenter is not None and segmenter.config.motion_features:
            self.pairs.append(self.pair(self.points[-1], self.loc[-1], centred, loc) if self.points else None)
        self.points.append(centred.astype(np.float32))
        self.loc.append(loc)
        self.valid.append(valid)
        self.segmented.append(None)

    @staticmethod
    def pair(points_before: np.ndarray, loc_before: np.ndarray, points: np.ndarray,
             loc: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
        """``segmenter.pair_distances`` of two consecutive frames (P, 3) centred, (3,) Loc -> (to the
        frame before, to the frame after), each (1, 1, P), as the window's own run computes them."""
        window = torch.as_tensor(np.stack([points_before, points]).astype(np.float32))[None]
        return pair_distances(window, torch.as_tensor(np.stack([loc_before, loc]), dtype=torch.float32)[None])

    def window_motion(self, pad: int) -> torch.Tensor:
        """The window's ``frame_motion`` (1, L, P, 2) from the frames' cached pair distances: the
        padding's copies of the first frame pair with themselves."""
        pairs = list(self.pairs)[1:]
        if pad:
            pairs = [self.pair(self.points[0], self.loc[0], self.points[0], self.loc[0])] * pad + pairs
        return motion_from_pairs(torch.cat([pair[0] for pair in pairs], 1), torch.cat([pair[1] for pair in pairs], 1))

    @torch.no_grad()
    def segment_new_frames(self, window_points: np.ndarray, window_loc: np.ndarray) -> None:
        """Segment the frames not segmented yet with one segmenter run on the (padded) window; its
        per-point head runs on those frames only (they are the newest)."""
        pad = self.length - len(self.points)
        new = [k for k, done in enumerate(self.segmented) if done is None]
        first = pad + new[0]
        window = (torch.as_tensor(window_points, dtype=torch.float32)[None],
                  torch.as_tensor(window_loc, dtype=torch.float32)[None])  # fmt: skip
        cached = self.model.segmenter.config.motion_features and len(self.pairs) == len(self.points)
        motion = self.window_motion(pad) if cached else None  # None: the segmenter computes it
        logits = self.model.segmenter(*window, slice(first, None), motion=motion)
        probability = torch.sigmoid(logits[0]).double().numpy()
        for index in new:
            frame, row = slice(pad + index, pad + index + 1), slice(index - new[0], index - new[0] + 1)
            points, loc, valid, _ = keep_human(window_points[frame], window_loc[frame], np.array([self.valid[index]]),
                                               probability[row], self.model.segmenter.config.threshold)  # fmt: skip
            if not valid[0] and index > 0:  # nothing kept: hold the previous frame's position
                loc = self.segmented[index - 1][1][None]
            self.segmented[index] = (points[0], loc[0], bool(valid[0]))

    @torch.no_grad()
    def pose(self, timestamp: float, frame_id: int, started: float | None = None) -> StreamPose:
        """Run the network on the window; the pose of its newest frame."""
        started = time.perf_counter() if started is None else started
        pad = self.length - len(self.points)
        window_points = np.stack([self.points[0]] * pad + list(self.points))
        window_loc = np.stack([self.loc[0]] * pad + list(self.loc))
        if self.model.segmenter is not None:
            self.segment_new_frames(window_points, window_loc)
            window_points = np.stack([self.segmented[0][0]] * pad + [kept[0] for kept in self.segmented])
            window_loc = np.stack([self.segmented[0][1]] * pad + [kept[1] for kept in self.segmented])
        window_loc = torch.as_tensor(window_loc, dtype=torch.float32)[None]
        out = self.model.infer(torch.as_tensor(window_points)[None], window_loc, NO_VERTICES, frames=slice(-1, None))
        # copies: a view would keep the whole window's output tensors alive for every posed frame
        return StreamPose(frame_id, timestamp, out["pose_axis_angle"][0, -1].numpy().copy(),
                          out["trans"][0, -1].numpy().copy(), out["betas"][0].numpy().copy(),
                          out["joints"][0, -1].numpy().copy(), time.perf_counter() - started)  # fmt: skip

    def push(self, points: np.ndarray, timestamp: float, frame_id: int) -> StreamPose:
        """Add one frame and return its pose."""
        started = time.perf_counter()
        self.add(points)
        return self.pose(timestamp, frame_id, started)


def latest_frames(frames: Iterator[tuple[int, float, np.ndarray]]) -> Iterator[list[tuple[int, float, np.ndarray]]]:
    """Read ``frames`` on a thread; yield every frame that arrived since the last yield (at least
    one). A consumer that adds them all to its window but runs the network on the newest keeps its
    latency bounded by one network run when it cannot keep up (the older frames get no pose)."""
    import queue
    import threading

    arrived: queue.Queue = queue.Queue()
    done = object()

    def read() -> None:
        try:
            for frame in frames:
                arrived.put(frame)
        except Exception as error:  # handed to the consumer, raised there
            arrived.put(error)
        arrived.put(done)

    threading.Thread(target=read, daemon=True).start()
    while True:
        batch = [arrived.get()]
        while not arrived.empty():
            batch.append(arrived.get())
        finished = any(item is done for item in batch)
        errors = [item for item in batch if isinstance(item, Exception)]
        if errors:
            raise errors[0]
        batch = [item for item in batch if item is not done]
        if batch:
            yield batch
        if finished:
            return


def encode_frame(points: np.ndarray, timestamp: float, frame_id: int) -> bytes:
    """One frame message of the stream protocol."""
    return HEADER.pack(MAGIC, frame_id, timestamp, len(points)) + np.asarray(points, dtype="<f4").tobytes()


def decode_frame(message: bytes, where: str) -> tuple[int, float, np.ndarray]:
    """One protocol message -> (frame id, timestamp s, points (N, 3)); ``BadMessage`` otherwise."""
    if len(message) < HEADER.size:
        raise BadMessage(f"{where}: message of {len(message)} bytes is shorter than the header", "short messages")
    magic, frame_id, timestamp, count = HEADER.unpack_from(message)
    if magic != MAGIC:
        raise BadMessage(f"{where}: message does not start with {MAGIC!r}", "messages without the magic")
    if len(message) != HEADER.size + 12 * count:
        raise BadMessage(f"{where} frame {frame_id}: header says {count} points, message holds "
                         f"{(len(message) - HEADER.size) / 12:g}", "messages of the wrong length")  # fmt: skip
    if not np.isfinite(timestamp):
        raise BadMessage(f"{where} frame {frame_id}: timestamp {timestamp}", "non-finite timestamps")
    points = np.frombuffer(message, "<f4", 3 * count, HEADER.size).reshape(count, 3)
    try:
        return frame_id, timestamp, checked_points(points, f"{where} frame {frame_id}")
    except CaptureInputError as error:
        raise BadMessage(str(error), "frames with bad points") from None


def udp_frames(port: int, host: str = "127.0.0.1", idle_timeout_s: float = 5.0, ready=None,
               stats: StreamStats | None = None) -> Iterator[tuple[int, float, np.ndarray]]:  # fmt: skip
    """Frames from UDP datagrams until nothing arrives for ``idle_timeout_s``; datagrams that are
    not frames are skipped and counted in ``stats``."""
    stats = stats or StreamStats()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        server.bind((host, port))
        server.settimeout(idle_timeout_s)
        if ready is not None:
            ready.set()
        while True:
            try:
                message = server.recv(65_535)
            except TimeoutError:
                return
            try:
                yield decode_frame(message, f"udp://{host}:{port}")
            except BadMessage as error:
                stats.drop(error.reason)


def tcp_messages(chunks: Iterator[bytes], stats: StreamStats, max_points: int = MAX_POINTS) -> Iterator[bytes]:
    """Whole protocol messages out of a byte stream. Bytes before a magic are skipped (a
    corrupted or foreign stream resynchronises on the next ``LHPS``) and a header declaring more
    than ``max_points`` points is dropped before anything is allocated for it; both are counted."""
    buffer = bytearray()
    for chunk in chunks:
        buffer += chunk
        while True:
            start = buffer.find(MAGIC)
            if start < 0:
                if len(buffer) > len(MAGIC):  # keep a magic's worth: it may continue in the next chunk
                    stats.drop("byte runs without the magic")
                    del buffer[: len(buffer) - len(MAGIC) + 1]
                break
            if start > 0:
                stats.drop("byte runs without the magic")
                del buffer[:start]
            if len(buffer) < HEADER.size:
                break
            count = HEADER.unpack_from(buffer)[3]
            if count > max_points:
                stats.drop("headers declaring too many points")
                del buffer[: len(MAGIC)]
                continue
            size = HEADER.size + 12 * count
            if len(buffer) < size:
                break
            yield bytes(buffer[:size])
            del buffer[:size]
    if buffer:
        stats.drop("messages cut off at the end")


def tcp_frames(port: int, host: str = "127.0.0.1", idle_timeout_s: float = 5.0, ready=None,
               stats: StreamStats | None = None) -> Iterator[tuple[int, float, np.ndarray]]:  # fmt: skip
    """Frames from one TCP client until it disconnects or stays silent for ``idle_timeout_s``
    (a pause shorter than that is waited out); bad messages are skipped and counted."""
    stats = stats or StreamStats()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind((host, port))
        server.listen(1)
        server.settimeout(idle_timeout_s)
        if ready is not None:
            ready.set()
        try:
            connection, _ = server.accept()
        except TimeoutError:
            return
        with connection:
            connection.settimeout(idle_timeout_s)

            def chunks() -> Iterator[bytes]:
                while True:
                    try:
                        chunk = connection.recv(1 << 20)
                    except (TimeoutError, ConnectionError):
                        return
                    if not chunk:
                        return
                    yield chunk

            for message in tcp_messages(chunks(), stats):
                try:
                    yield decode_frame(message, f"tcp://{host}:{port}")
                except BadMessage as error:
                    stats.drop(error.reason)


def directory_frames(folder: Path, fps: float, idle_timeout_s: float = 5.0, poll_s: float = 0.01,
                     stats: StreamStats | None = None) -> Iterator[tuple[int, float, np.ndarray]]:  # fmt: skip
    """Frame files appearing in ``folder`` (name order), until none is new for ``idle_timeout_s``.
    A file is read once its size has stopped changing between two polls; an unreadable file is
    skipped and counted in ``stats``."""
    stats = stats or StreamStats()
    seen: set[str] = set()
    sizes: dict[str, int] = {}
    frame_id, last_new = 0, time.monotonic()
    while time.monotonic() - last_new < idle_timeout_s:
        ready = []
        for path in sorted(folder.iterdir()):
            if path.name in seen or path.suffix.lower() not in frame_suffixes() or path.name.startswith("."):
                continue
            size = path.stat().st_size
            if sizes.get(path.name) == size and size > 0:
                ready.append(path)
            sizes[path.name] = size
        for path in ready:
            seen.add(path.name)
            last_new = time.monotonic()
            try:
                points = read_frame(path)
            except CaptureInputError:
                stats.drop("unreadable files")
                continue
            yield frame_id, frame_id / fps, points
            frame_id += 1
        if not ready:
            time.sleep(poll_s)


def send_frames(frames: list[np.ndarray], port: int, protocol: str = "udp", fps: float = 20.0,
                host: str = "127.0.0.1", wall_clock: bool = False) -> None:  # fmt: skip
    """A test/bench client: send ``frames`` at ``fps`` (real time) with the stream protocol;
    ``wall_clock`` stamps each frame with ``time.time()`` (end-to-end latency on one host)."""
    kind = socket.SOCK_DGRAM if protocol == "udp" else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, kind) as client:
        if protocol == "tcp":
            client.connect((host, port))
        start = time.perf_counter()
        for frame_id, points in enumerate(frames):
            delay = start + frame_id / fps - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            message = encode_frame(points, time.time() if wall_clock else frame_id / fps, frame_id)
            if protocol == "udp":
                client.sendto(message, (host, port))
            else:
                client.sendall(message)


def replay(
    frames: Iterator[tuple[float, np.ndarray, str]], rate: float = 1.0
) -> Iterator[tuple[int, float, np.ndarray]]:
    """A recording's frames at its own pace (``rate`` times real time; 0: as fast as they decode)."""
    start_wall = first_stamp = None
    for frame_id, (timestamp, points, _) in enumerate(frames):
        if rate > 0:
            if start_wall is None:
                start_wall, first_stamp = time.perf_counter(), timestamp
            delay = start_wall + (timestamp - first_stamp) / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        yield frame_id, timestamp, points


def source_frames(source: str, fps: float, idle_timeout_s: float, ready=None, rate: float = 1.0,
                  recording: dict | None = None,
                  stats: StreamStats | None = None) -> Iterator[tuple[int, float, np.ndarray]]:  # fmt: skip
    """``udp://HOST:PORT``, ``tcp://HOST:PORT``, a folder being written, or a recording (bag, MCAP,
    PCAP: replayed at ``rate``; ``recording`` holds ``recording_frames``' topic/meta/sensor_height/notes)."""
    from livehps.capture.recording import is_recording, recording_frames

    for scheme, reader in (("udp://", udp_frames), ("tcp://", tcp_frames)):
        if source.startswith(scheme):
            host, _, port = source[len(scheme) :].rpartition(":")
            return reader(int(port), host or "127.0.0.1", idle_timeout_s, ready, stats)
    folder = Path(source)
    if folder.exists() and is_recording(folder):
        if ready is not None:
            ready.set()
        return replay(recording_frames(folder, **(recording or {})), rate)
    if not folder.is_dir():
        raise CaptureInputError(f"{source}: not a folder, a recording, udp://HOST:PORT or tcp://HOST:PORT")
    if ready is not None:
        ready.set()
    return directory_frames(folder, fps, idle_timeout_s, stats=stats)


@dataclass
class StreamRecord:
    """What a stream has produced so far (a few hundred bytes per frame); ``save`` writes it."""

    poses: list[np.ndarray] = field(default_factory=list)  # (24, 3) axis-angle per posed frame
    trans: list[np.ndarray] = field(default_factory=list)
    joints: list[np.ndarray] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)
    frame_ids: list[int] = field(default_factory=list)
    betas: np.ndarray | None = None
    received: int = 0  # frames received (posed or not)

    def add(self, pose: StreamPose) -> None:
        self.poses.append(pose.poses)
        self.trans.append(pose.trans)
        self.joints.append(pose.joints)
        self.times.append(pose.timestamp)
        self.latencies.append(pose.latency_s)
        self.frame_ids.append(pose.frame_id)
        self.betas = pose.betas

    def frame_rate(self, fallback: float) -> float:
        """The median rate of the increasing time steps (Hz); ``fallback`` without any."""
        steps = np.diff(self.times)
        steps = steps[steps > 0]
        return float(1.0 / np.median(steps)) if len(steps) else fallback

    def result(self, fallback_fps: float):
        """The posed frames as a ``CaptureResult`` (for the exporters: BVH, glb): the frames as
        posed (one per pose, at the stream's median rate), confidence 1, no flags."""
        from livehps.capture.pipeline import CaptureResult

        count = len(self.poses)
        return CaptureResult(poses=np.asarray(self.poses), trans=np.asarray(self.trans), betas=self.betas,
                             joints=np.asarray(self.joints), timestamps=np.asarray(self.times),
                             fps=self.frame_rate(fallback_fps), confidence=np.ones(count),
                             flags=np.zeros(count, dtype=np.int64), source_frame=np.asarray(self.frame_ids),
                             n_points=np.zeros(count, dtype=np.int64))  # fmt: skip

    def save(self, path: Path, fallback_fps: float) -> Path:
        """AMASS-style ``stream.npz`` written to a temporary name and renamed."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.tmp.npz")
        np.savez(tmp, poses=np.reshape(self.poses, (len(self.poses), -1)), trans=np.asarray(self.trans),
                 betas=self.betas, joints=np.asarray(self.joints), timestamps=np.asarray(self.times),
                 mocap_framerate=np.float64(self.frame_rate(fallback_fps)), gender=np.array("neutral"),
                 latency_s=np.asarray(self.latencies), frame_id=np.asarray(self.frame_ids))  # fmt: skip
        os.replace(tmp, path)
        return path


def run_stream(capture: StreamCapture, frames: Iterator[tuple[int, float, np.ndarray]], path: Path, fps: float,
               every_frame: bool = False, max_frames: int = 0, save_every_s: float = 5.0) -> StreamRecord:  # fmt: skip
    """Pose ``frames`` as they arrive (the newest of every batch, or all with ``every_frame``),
    rewriting ``path`` every ``save_every_s`` seconds and once more however the loop ends (the
    end of the stream, ``max_frames``, an interrupt or an error): nothing posed is lost."""
    record = StreamRecord()
    saved_at = time.monotonic()
    batches = ([frame] for frame in frames) if every_frame else latest_frames(frames)
    try:
        for batch in batches:
            for _, _, points in batch[:-1]:
                capture.add(points)
            frame_id, timestamp, points = batch[-1]
            record.add(capture.push(points, timestamp, frame_id))
            record.received += len(batch)
            if time.monotonic() - saved_at > save_every_s:
                record.save(path, fps)
                saved_at = time.monotonic()
            if max_frames and record.received >= max_frames:
                break
    finally:
        if record.poses:
            record.save(path, fps)
    return record


def latency_summary(latencies: list[float]) -> dict[str, float]:
    values = np.asarray(latencies) * 1000
    return {"frames": len(values), "median_ms": float(np.median(values)), "p99_ms": float(np.percentile(values, 99)),
            "max_ms": float(values.max())}  # fmt: skip
