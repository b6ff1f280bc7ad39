"""End-to-end synthesis throughput on one core: posing, ray casting, cropping, FPS (target >= 100 frames/s).

Uses the shipped ``noisemotion`` config (objects, other people, occluders) and ``clean``.
"""

from __future__ import annotations

import time

import torch

from livehps.body import BodyModel
from livehps.lidar.sensor import load_sensor
from livehps.synth.compose import generate_sequence
from livehps.synth.run import config_splits, load_synth_config


def main(n_sequences: int = 6) -> None:
    torch.set_num_threads(1)  # one core, as each synthesis worker
    body = BodyModel()
    for name in ("noisemotion", "clean"):
        config = load_synth_config(name)
        sensor = load_sensor(config.sensor)
        clips = config_splits(config, body)["train"]
        generate_sequence(config, sensor, body, clips, (99, 0, 0))  # warm-up: mesh caches, Open3D
        start = time.perf_counter()
        frames = points = 0
        for index in range(n_sequences):
            sequence = generate_sequence(config, sensor, body, clips, (config.seed, 0, index))
            frames += len(sequence["n_points"])
            points += int(sequence["n_points"].sum())
        seconds = time.perf_counter() - start
        print(
            f"{name:12s} {config.sensor}: {frames} labelled frames in {seconds:.2f} s on 1 core -> "
            f"{frames / seconds:.0f} frames/s (target >= 100); {points / frames:.0f} cropped points/frame"
        )


if __name__ == "__main__":
    main()
