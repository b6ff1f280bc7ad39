"""Animated pictures of motion clips: skeleton or mesh, GIF (Pillow) or MP4 (imageio-ffmpeg's ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib import animation  # noqa: E402

from livehps.body import PARENTS, BodyModel  # noqa: E402
from livehps.motion.clip import MotionClip  # noqa: E402
from livehps.viz.mesh import draw_mesh  # noqa: E402


def pose_clip(clip: MotionClip, body: BodyModel, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World vertices (F, V, 3) and joints (F, 24, 3) of the chosen frames."""
    dtype = body.v_template.dtype
    with torch.no_grad():
        out = body(
            torch.as_tensor(clip.poses[frames], dtype=dtype),
            torch.as_tensor(clip.betas[None], dtype=dtype).expand(len(frames), -1),
            torch.as_tensor(clip.trans[frames], dtype=dtype),
        )
    return out.vertices.double().numpy(), out.joints.double().numpy()


def video_writer(path: Path, fps: float):
    """A matplotlib animation writer for ``.gif`` (Pillow) or ``.mp4`` (imageio-ffmpeg's ffmpeg)."""
    if path.suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if path.suffix == ".mp4":
        import imageio_ffmpeg  # ships its own ffmpeg binary: no system package needed

        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        # x264 needs even frame sizes: pad by one pixel where needed
        padding = ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p"]
        return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=padding)
    raise ValueError(f"{path}: unsupported video format {path.suffix!r} (use .gif or .mp4)")


def render_clip(clip: MotionClip, body: BodyModel, out: str | Path, mode: str = "skeleton", fps: float = 10.0,
                max_frames: int = 80) -> Path:  # fmt: skip
    """Render a clip (resampled for display to ``fps``, at most ``max_frames``) to GIF/MP4.

    Skeleton mode draws the 24 joints in 3D; mesh mode draws the shaded body seen from -Y.
    """
    out = Path(out)
    writer = video_writer(out, fps)
    step = max(1, round(clip.fps / fps))
    frames = np.arange(0, clip.n_frames, step)[:max_frames]
    vertices, joints = pose_clip(clip, body, frames)
    low, high = vertices.reshape(-1, 3).min(0), vertices.reshape(-1, 3).max(0)
    centre, radius = (low + high) / 2, (high - low).max() / 2 + 0.1
    fig = plt.figure(figsize=(5, 5), dpi=90)
    ax = fig.add_subplot(projection="3d") if mode == "skeleton" else fig.add_subplot()
    faces = body.faces.numpy()

    def draw(index: int):
        ax.clear()
        if mode == "skeleton":
            for joint, parent in enumerate(PARENTS[1:], start=1):
                segment = joints[index, [parent, joint]]
                ax.plot(*segment.T, color="tab:red" if joint % 3 == 1 else "tab:blue", lw=2)
            ax.set_xlim(centre[0] - radius, centre[0] + radius)
            ax.set_ylim(centre[1] - radius, centre[1] + radius)
            ax.set_zlim(0, 2 * radius)
            ax.set_xlabel("x")
            ax.set_ylabel("y")
        else:  # world (Z up) -> the mesh painter's frame (Y up, +Z towards the viewer at -Y)
            view = vertices[index][:, [0, 2, 1]] * np.array([1.0, 1.0, -1.0])
            draw_mesh(ax, view, faces, "front")
            ax.set_xlim(centre[0] - radius, centre[0] + radius)
            ax.set_ylim(low[2] - 0.05, low[2] + 2 * radius)
        ax.set_title(f"{clip.name}  t={frames[index] / clip.fps:.2f} s")

    movie = animation.FuncAnimation(fig, draw, frames=len(frames))
    out.parent.mkdir(parents=True, exist_ok=True)
    movie.save(out, writer=writer)
    plt.close(fig)
    return out
