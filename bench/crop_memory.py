"""Memory of ``livehps capture --crop`` on long full-sweep recordings: peak RSS for a short and a
long ROS 1 bag of the same scene (two people walking, full 360-degree OS1-64 sweeps), so the
growth per frame shows whether memory is bounded. ``LIVEHPS_EAGER_MB=0`` makes both recordings
take the frame-by-frame path that long recordings take (above 256 MB of points).

    .venv/bin/python bench/crop_memory.py [--frames 30,120]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from scenes import two_people_scans  # noqa: E402
from test_recordings import write_bag  # noqa: E402

from livehps.body import BodyModel  # noqa: E402

# runs the command given and prints its peak RSS (KiB, of the child alone: this small wrapper is
# what the child inherits ru_maxrss from over exec)
MEASURE = "import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
MEASURE += "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(r.returncode)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", default="30,120")
    args = parser.parse_args()
    counts = [int(n) for n in args.frames.split(",")]
    folder = Path(tempfile.mkdtemp(prefix="livehps-crop-"))
    scans, _, _ = two_people_scans(BodyModel(), n_frames=max(counts))
    print(f"{'frames':>6} {'points/frame':>12} {'mode':>14} {'peak RSS MB':>11} {'seconds':>8}")
    peaks: dict[str, list[float]] = {"frame by frame": [], "all in memory": []}
    for count in counts:
        bag = folder / f"sweeps_{count}.bag"
        write_bag(bag, 1, scans[:count], "float32, intensity, padded")
        for mode, eager_mb in (("frame by frame", "0"), ("all in memory", "100000")):
            started = time.perf_counter()
            command = [sys.executable, "-m", "livehps.cli", "capture", str(bag), "--crop", "--out",
                       str(folder / f"out_{count}"), "--formats", "npz", "--overwrite"]  # fmt: skip
            done = subprocess.run([sys.executable, "-c", MEASURE, *command], capture_output=True, text=True,
                                  env=os.environ | {"LIVEHPS_EAGER_MB": eager_mb})  # fmt: skip
            if done.returncode:
                raise SystemExit(done.stdout + done.stderr)
            peak = float(done.stdout.strip().splitlines()[-1]) / 1024
            peaks[mode].append(peak)
            print(f"{count:>6} {np.mean([len(s) for s in scans[:count]]):>12.0f} {mode:>14} {peak:>11.0f} "
                  f"{time.perf_counter() - started:>8.1f}")  # fmt: skip
    sweep_mb = np.mean([s.nbytes for s in scans]) / 2**20
    for mode, values in peaks.items():
        growth = (values[-1] - values[0]) / (counts[-1] - counts[0])
        print(f"{mode}: {growth:.2f} MB more per frame (one sweep holds {sweep_mb:.2f} MB as float64)")


if __name__ == "__main__":
    main()
