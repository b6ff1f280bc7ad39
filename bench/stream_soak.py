"""Soak test of ``livehps stream``: UDP frames at 20 Hz for ``--minutes``, 5 % of the messages
malformed (cut short, no magic, wrong length, NaN or out-of-range points, random bytes).

Prints the frames sent, received, posed and skipped (every good frame must be received, every
malformed one counted; frames that arrive while the network runs join its window unposed), the
stream process's memory over time (VmRSS sampled every 10 s: flat means bounded) and its latency.

    .venv/bin/python bench/stream_soak.py [--minutes 10] [--rate 20] [--bad 0.05]
"""

from __future__ import annotations

import argparse
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from livehps.capture.stream import encode_frame


def malformed(rng: np.random.Generator, good: bytes) -> bytes:
    kind = rng.integers(6)
    if kind == 0:
        return good[: rng.integers(1, 20)]  # shorter than the header
    if kind == 1:
        return b"XXXX" + good[4:]  # no magic
    if kind == 2:
        return good[:-24]  # the header's count does not match
    if kind == 3:
        return encode_frame(np.full((50, 3), np.nan, np.float32), 0.0, 0)
    if kind == 4:
        return encode_frame(np.full((50, 3), 3e38, np.float32), 0.0, 0)
    return rng.bytes(int(rng.integers(1, 2000)))


def rss_mb(pid: int) -> float:
    try:
        return int(re.search(r"VmRSS:\s+(\d+)", Path(f"/proc/{pid}/status").read_text()).group(1)) / 1024
    except (OSError, AttributeError):
        return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=20.0)
    parser.add_argument("--bad", type=float, default=0.05)
    parser.add_argument("--port", type=int, default=47_990)
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="livehps-soak-"))
    process = subprocess.Popen([sys.executable, "-m", "livehps.cli", "stream", f"udp://127.0.0.1:{args.port}",
                                "--out", str(out), "--idle-timeout", "5"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    deadline = time.time() + 120  # frames sent before the port is bound would be lost, not counted
    while time.time() < deadline and f":{args.port:04X} " not in Path("/proc/net/udp").read_text():
        time.sleep(0.2)
    rng = np.random.default_rng(0)
    walk = np.linspace(0, 1, 200)
    sent_good = sent_bad = 0
    samples = []
    started = time.perf_counter()
    next_sample = started
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        frame = 0
        while time.perf_counter() - started < args.minutes * 60:
            points = rng.normal([6 + walk[frame % 200], 0, 0.9], [0.15, 0.15, 0.45], (400, 3))
            good = encode_frame(points, frame / args.rate, frame)
            if rng.random() < args.bad:
                client.sendto(malformed(rng, good), ("127.0.0.1", args.port))
                sent_bad += 1
            client.sendto(good, ("127.0.0.1", args.port))
            sent_good += 1
            frame += 1
            if time.perf_counter() >= next_sample:
                samples.append((time.perf_counter() - started, rss_mb(process.pid)))
                next_sample += 10.0
            delay = started + frame / args.rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    output, _ = process.communicate(timeout=300)
    saved = np.load(out / "stream.npz")
    posed = len(saved["poses"])
    received = int(re.search(r"posed of (\d+) received", output).group(1))
    skipped = sum(int(n) for n in re.findall(r"(\d+) [a-z]", output.split("skipped (not frames):")[-1].splitlines()[0]))
    latency = np.asarray(saved["latency_s"]) * 1000
    print(f"soak: {args.minutes:g} min at {args.rate:g} Hz, {sent_good} good + {sent_bad} malformed messages")
    print(f"received {received} of {sent_good} good frames ({sent_good - received} lost in transit), posed {posed} "
          f"(the others joined the window while the network ran: bounded latency), skipped and counted {skipped} "
          f"of {sent_bad} malformed; stream exit code {process.returncode}")  # fmt: skip
    print(f"latency median {np.median(latency):.1f} ms, p99 {np.percentile(latency, 99):.1f} ms")
    rss = np.array([r for _, r in samples])
    print(
        "RSS MB over time: " + ", ".join(f"{t / 60:.1f} min {r:.0f}" for t, r in samples[:: max(1, len(samples) // 10)])
    )
    print(f"RSS first minute {rss[:6].mean():.0f} MB, last minute {rss[-6:].mean():.0f} MB, max {rss.max():.0f} MB")
    print(output.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
