"""The shipped demo recording and default model: reproducible from our code, and the demo runs."""

from __future__ import annotations

import numpy as np
import torch

from livehps.capture import DEFAULT_CHECKPOINT, load_model
from livehps.demo import DEMO_SEQUENCE, build_demo_sequence, run_demo

# the shipped model scores 88 mm / 67 mm / 13 deg (J Err PST, translation, Ang Err) on the demo
# (docs/results.md), the world-frame default before it 489 mm / 341 mm / 109 deg on the earlier
# recording, an untrained network 700-2,900 mm: these bounds tell them apart
DEMO_J_ERR_PST_MAX_MM = 200.0
DEMO_TRANS_ERR_MAX_MM = 150.0
DEMO_ANG_ERR_MAX_DEG = 40.0


def test_demo_recording_is_what_the_synthesis_makes(tmp_path):
    """Rebuilt bit for bit where it can be: counts, labels and the clip's name exactly, the points
    and the ground truth to 1e-6 (another CPU's vector paths gave two of the 6,912 GT pose
    components 1.9e-16 apart, near zero; a different clip, frame or pose moves them by far more)."""
    rebuilt = build_demo_sequence(tmp_path / "demo.npz")
    with np.load(DEMO_SEQUENCE) as shipped, np.load(rebuilt) as fresh:
        assert sorted(shipped.files) == sorted(fresh.files)
        for key in shipped.files:
            if np.issubdtype(shipped[key].dtype, np.floating):
                assert shipped[key].shape == fresh[key].shape, key
                assert np.allclose(shipped[key], fresh[key], rtol=0.0, atol=1e-6), key
            else:
                assert np.array_equal(shipped[key], fresh[key]), key


def test_shipped_checkpoint_loads_weights_only():
    state = torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    assert state["architecture"] == "livehps++" and "optimizer" not in state
    assert DEFAULT_CHECKPOINT.stat().st_size < 50e6
    model = load_model()
    assert not model.training and model.guidance is None


def test_demo_runs_and_scores(tmp_path):
    written, metrics = run_demo(tmp_path, render_frames=4)
    names = {p.name for p in written}
    assert {"motion.npz", "motion.bvh", "motion.glb", "motion.gif", "bev.png"} <= names
    assert metrics["frames"] == 96
    assert metrics["j_err_pst"] < DEMO_J_ERR_PST_MAX_MM  # the shipped model, not an untrained one
    assert metrics["trans_err"] < DEMO_TRANS_ERR_MAX_MM
    assert metrics["ang_err"] < DEMO_ANG_ERR_MAX_DEG  # the heading is learned
