"""``livehps view RESULT``: an interactive viser web viewer of a capture, with a timeline.

Scene (Z up, metres): the frame's input points, the posed body mesh, its skeleton, and the whole
pelvis trajectory; a frame slider, a play toggle and the frame's confidence in the side panel.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from livehps.body import posed
from livehps.body.skeleton import PARENTS
from livehps.viz.capture import load_result

BONES = np.array([(j, p) for j, p in enumerate(PARENTS) if p >= 0])


class CaptureViewer:
    """A viser server showing one capture result; ``show(frame)`` draws one frame."""

    def __init__(self, result_path: Path, body, host: str = "127.0.0.1", port: int = 8080):
        import viser

        self.result = load_result(result_path)
        poses = self.result["poses"].reshape(-1, 24, 3)
        self.n_frames = len(poses)
        self.body = body
        self.faces = body.faces.numpy()
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.scene.add_grid("/ground", width=20, height=20, position=(*self.result["joints"][0, 0, :2], 0.0))
        pelvis = self.result["joints"][:, 0]
        centre = pelvis.mean(0)
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + np.array([3.5, -3.5, 1.5]))
        segments = np.stack([pelvis[:-1], pelvis[1:]], 1) if self.n_frames > 1 else np.zeros((0, 2, 3))
        self.server.scene.add_line_segments("/trajectory", segments, (240, 120, 40), thickness=0.02)
        self.connections = 0
        self.server.on_client_connect(self._connected)
        self.slider = self.server.gui.add_slider("frame", 0, max(self.n_frames - 1, 1), 1, 0)
        self.playing = self.server.gui.add_checkbox("play", False)
        self.info = self.server.gui.add_text("confidence", "", disabled=True)
        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self._stop = threading.Event()
        self._player = threading.Thread(target=self._play, daemon=True)
        self._player.start()
        self.show(0)

    def _connected(self, client) -> None:
        self.connections += 1

    @property
    def port(self) -> int:
        return self.server.get_port()

    def vertices(self, frame: int) -> np.ndarray:
        poses = self.result["poses"].reshape(-1, 24, 3)[frame : frame + 1]
        return posed(self.body, poses, self.result["betas"][None], self.result["trans"][frame : frame + 1])["vertices"][
            0
        ]

    def show(self, frame: int) -> None:
        frame = int(np.clip(frame, 0, self.n_frames - 1))
        scene = self.server.scene
        frames = self.result.get("frames")
        source = int(self.result["source_frame"][frame])
        points = frames[source] if frames is not None and source >= 0 else np.zeros((0, 3), np.float32)
        scene.add_point_cloud("/points", points.astype(np.float32), (30, 30, 30), point_size=0.02)
        scene.add_mesh_simple("/body", self.vertices(frame), self.faces, color=(120, 170, 230), opacity=0.8)
        joints = self.result["joints"][frame]
        scene.add_line_segments("/skeleton", np.stack([joints[BONES[:, 0]], joints[BONES[:, 1]]], 1),
                                (220, 40, 40), thickness=0.015)  # fmt: skip
        self.info.value = f"{float(self.result['confidence'][frame]):.2f} (flags {int(self.result['flags'][frame])})"

    def _play(self) -> None:
        fps = float(self.result["mocap_framerate"])
        while not self._stop.is_set():
            if self.playing.value:
                self.slider.value = (int(self.slider.value) + 1) % self.n_frames
            time.sleep(1.0 / fps)

    def close(self) -> None:
        self._stop.set()
        self.server.stop()
