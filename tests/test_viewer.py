"""The viser viewer: its page, loaded in headless Chromium, receives and draws the scene."""

from __future__ import annotations

import shutil
import subprocess
import time

import numpy as np
import pytest
import torch

from livehps.body import BodyModel
from livehps.capture.export import save_npz, save_points
from livehps.capture.io import PointSequence
from livehps.capture.pipeline import capture_sequence
from livehps.models import build_model
from livehps.train.loop import model_config

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (make test installs it)")
def test_viewer_page_receives_the_scene(tmp_path):
    import imageio.v3 as iio

    from livehps.viz.viewer import CaptureViewer

    body = BodyModel()
    torch.manual_seed(0)
    model = build_model("livehps++", model_config("small"), body=body).eval()
    rng = np.random.default_rng(0)
    frames = [rng.normal([10.0, 2.0, 0.9], [0.2, 0.2, 0.5], (200, 3)) for _ in range(8)]
    result = capture_sequence(model, PointSequence(frames, np.arange(8) / 10.0, [str(k) for k in range(8)], 10.0))
    save_npz(result, tmp_path / "motion.npz", body)
    save_points(frames, result.timestamps, tmp_path / "motion_points.npz")
    viewer = CaptureViewer(tmp_path / "motion.npz", body, port=0)
    try:
        screenshot = tmp_path / "view.png"
        flags = ["--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--window-size=900,700", "--virtual-time-budget=5000"]  # fmt: skip
        url = f"http://127.0.0.1:{viewer.port}"
        browser = subprocess.run(
            [CHROMIUM, *flags, f"--screenshot={screenshot}", url], capture_output=True, timeout=300
        )
        assert browser.returncode == 0, browser.stderr.decode()[-2000:]
        deadline = time.time() + 5
        while viewer.connections == 0 and time.time() < deadline:
            time.sleep(0.1)
        assert viewer.connections >= 1  # the page opened the websocket and got the scene
        image = iio.imread(screenshot)[..., :3].astype(int)[160:, :560]  # away from the side panel
        body_pixels = (image[..., 2] > image[..., 0] + 30) & (image[..., 2] > 150)  # the blue body mesh
        assert body_pixels.sum() > 100
    finally:
        viewer.close()
