"""``livehps demo``: capture the shipped demo recording with the shipped model, export it, draw it,
and score it against the recording's ground truth.

The demo recording (``data/samples/demo_sequence.npz``) is made by this project's synthesis
pipeline (``python -m livehps.demo --build``): one ``noisemotion`` test-split sequence (clips that
no training split holds), 96 frames at 10 Hz, the person among objects, cropped as a detector
would. It is stored as a capture input (``points``, ``counts``, ``timestamps``) plus the ground
truth (``gt_poses``, ``gt_trans``, ``gt_betas``) and the point labels.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from livehps.body import BodyModel

DEMO_SEQUENCE = Path(__file__).resolve().parent / "data" / "samples" / "demo_sequence.npz"
DEMO_SYNTH = {"name": "demo", "frames_per_sequence": 96, "sequences": {"train": 0, "val": 0, "test": 1}, "seed": 7}


def build_demo_sequence(path: Path = DEMO_SEQUENCE, body_path: str | None = None) -> Path:
    """Synthesise the demo recording (deterministic) and store it as a capture input + GT."""
    from livehps.synth.run import load_synth_config, run
    from livehps.synth.storage import SynthSplit

    config = load_synth_config("noisemotion", DEMO_SYNTH)
    with tempfile.TemporaryDirectory() as folder:
        run(config, Path(folder), body_path=body_path, progress=False)
        split = SynthSplit(Path(folder) / "test.h5")
        n_frames = split.sequence_length(0)
        raw = [split.raw_frame(0, k) for k in range(n_frames)]
        gt = split.window(0, 0, n_frames, ("poses", "betas", "trans", "noise_ratio", "distance"))
        clip = split.seq_clip[0]
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path, points=np.concatenate([r[0] for r in raw]).astype(np.float32),
            counts=np.array([len(r[0]) for r in raw]), labels=np.concatenate([r[1] for r in raw]).astype(np.int8),
            timestamps=np.arange(n_frames) / float(gt["fps"]), gt_poses=gt["poses"], gt_trans=gt["trans"],
            gt_betas=gt["betas"][0], noise_ratio=gt["noise_ratio"], distance=gt["distance"], clip=np.array(clip),
        )  # fmt: skip
    return path


def demo_metrics(result, truth: dict[str, np.ndarray], body: BodyModel) -> dict[str, float]:
    """The paper's metrics of a capture against the demo's posed ground truth (standard definitions)."""
    from livehps.body import posed
    from livehps.eval.metrics import sequence_metrics

    pred = posed(body, result.poses, np.repeat(result.betas[None], result.n_frames, 0), result.trans)
    return sequence_metrics(pred, truth, result.fps).as_dict()


def run_demo(out: Path, body: BodyModel | None = None, checkpoint: Path | None = None,
             render_frames: int = 24) -> tuple[list[Path], dict[str, float]]:  # fmt: skip
    """Capture -> npz, BVH, glb, a GIF of ``render_frames`` frames, a BEV plot; metrics vs GT."""
    from livehps.capture import capture, load_model, read_input
    from livehps.capture.export import check_outputs, write_outputs
    from livehps.viz.capture import render_capture, save_bev

    check_outputs(out, ("npz", "bvh", "glb"), None, overwrite=True)  # the demo replaces its earlier run
    body = body or BodyModel()
    model = load_model(checkpoint, body)
    sequence = read_input(DEMO_SEQUENCE)
    (result,) = capture(sequence, model=model)
    written = write_outputs(result, sequence.frames, sequence.timestamps, out, "motion", body)
    from livehps.body import posed

    with np.load(DEMO_SEQUENCE, allow_pickle=False) as data:
        gt = {key: data[key] for key in data.files}
    truth = posed(body, gt["gt_poses"], np.repeat(gt["gt_betas"][None], result.n_frames, 0), gt["gt_trans"])
    metrics = demo_metrics(result, truth, body)
    trajectories = {"ground truth": truth["joints"][:, 0], "LiveHPS++ (shipped)": result.joints[:, 0]}
    written.append(save_bev(trajectories, out / "bev.png", np.concatenate(sequence.frames)))
    written.append(render_capture(out / "motion.npz", out / "motion.gif", body, max_frames=render_frames))
    return written, metrics


def main() -> None:
    if "--build" in sys.argv:
        print(f"wrote {build_demo_sequence()}")


if __name__ == "__main__":  # python -m livehps.demo --build
    main()
