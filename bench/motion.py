"""Motion import throughput: DeepMimic parse + retarget + ground + resample to 10 Hz, frames/s."""

from __future__ import annotations

import time

from livehps.body import BodyModel
from livehps.motion import deepmimic
from livehps.motion.ops import resample
from livehps.motion.procedural import locomotion


def main() -> None:
    body = BodyModel()
    if deepmimic.pybullet_available():
        paths = deepmimic.clip_paths()
        start = time.perf_counter()
        frames = 0
        for path in paths:
            clip = deepmimic.import_deepmimic(path, body)
            frames += clip.n_frames
            resample(clip, 10.0)
        seconds = time.perf_counter() - start
        print(f"DeepMimic import+retarget+resample: {len(paths)} clips, {frames} source frames, "
              f"{seconds:.2f} s -> {frames / seconds:.0f} frames/s")  # fmt: skip
    else:
        print("pybullet not installed: DeepMimic figures skipped")
    start = time.perf_counter()
    clip = locomotion(0, body, seconds=60.0)
    seconds = time.perf_counter() - start
    print(f"procedural locomotion: {clip.n_frames} frames in {seconds:.2f} s -> {clip.n_frames / seconds:.0f} frames/s")


if __name__ == "__main__":
    main()
