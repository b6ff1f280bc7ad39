"""Pictures of a capture result: input points and fitted mesh side by side, and the bird's-eye view."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from livehps.body import posed  # noqa: E402
from livehps.viz.mesh import draw_mesh  # noqa: E402
from livehps.viz.motion import video_writer  # noqa: E402


def load_result(path: Path) -> dict[str, np.ndarray]:
    """A ``livehps capture`` .npz and, when present, its ``<stem>_points.npz`` (as frame lists);
    ``ValueError`` naming the file when it is unreadable or lacks what a capture result holds."""
    from livehps.files import npz_arrays

    result = npz_arrays(path)
    missing = [key for key in ("poses", "trans", "betas", "joints") if key not in result]
    if missing:
        raise ValueError(f"{path}: not a livehps capture result (no {', '.join(missing)}; found {sorted(result)})")
    points_path = path.with_name(path.stem + "_points.npz")
    if points_path.exists():
        points = npz_arrays(points_path)
        counts = np.asarray(points.get("counts", []), dtype=np.int64)
        if "points" not in points or counts.sum() != len(points["points"]) or (counts < 0).any():
            raise ValueError(f"{points_path}: 'points' and 'counts' do not agree")
        result["frames"] = np.split(points["points"], np.cumsum(counts)[:-1])
        result["frame_times"] = points.get("timestamps", np.arange(len(counts), dtype=np.float64))
    return result


def plot_bev(ax, trajectories: dict[str, np.ndarray], points: np.ndarray | None = None) -> None:
    """Bird's-eye view (x, y metres) of (T, 3) trajectories, optional points underneath."""
    if points is not None and len(points):
        ax.scatter(points[:, 0], points[:, 1], s=0.3, c="0.75", lw=0)
    for name, path in trajectories.items():
        ax.plot(path[:, 0], path[:, 1], lw=1.5, label=name)
        ax.plot(path[:1, 0], path[:1, 1], "o", ms=4, color=ax.lines[-1].get_color())
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7)
    ax.set_title("bird's-eye view")


def save_bev(trajectories: dict[str, np.ndarray], path: Path, points: np.ndarray | None = None) -> Path:
    fig, ax = plt.subplots(figsize=(5, 5), dpi=110)
    plot_bev(ax, trajectories, points)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def render_capture(result_path: Path, out: Path, body, max_frames: int = 300) -> Path:
    """Video (.gif/.mp4): the frame's points, the posed mesh seen from the side that faces the
    sensor's half-space, and the BEV trajectory with the current position."""

    from livehps.motion.retarget import Y_UP_TO_Z_UP

    result = load_result(result_path)
    poses = result["poses"].reshape(len(result["poses"]), 24, 3)[:max_frames]
    n_frames = len(poses)
    vertices = posed(body, poses, np.repeat(result["betas"][None], n_frames, 0), result["trans"][:n_frames])["vertices"]
    faces = body.faces.numpy()
    frames = result.get("frames")
    source = result["source_frame"][:n_frames]
    fps = float(result["mocap_framerate"])
    pelvis = result["joints"][:, 0]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.4), dpi=90)

    def draw(index: int) -> None:
        for ax in axes:
            ax.clear()
        centre = pelvis[index]
        # view from the side: screen = (x, z) around the pelvis; the mesh in model frame Y-up
        if frames is not None and source[index] >= 0:
            pts = frames[source[index]] - centre
            axes[0].scatter(pts[:, 0], pts[:, 2], s=3, c=pts[:, 1], cmap="viridis", lw=0)
        axes[0].set_xlim(-1.2, 1.2)
        axes[0].set_ylim(-1.3, 1.3)
        axes[0].set_aspect("equal")
        axes[0].set_title(f"points, frame {index}")
        draw_mesh(axes[1], (vertices[index] - centre) @ Y_UP_TO_Z_UP, faces, "front")
        axes[1].set_xlim(-1.2, 1.2)
        axes[1].set_ylim(-1.3, 1.3)
        axes[1].set_title(f"mesh, confidence {result['confidence'][index]:.2f}")
        plot_bev(axes[2], {"captured pelvis": pelvis[:n_frames]})
        axes[2].plot(*centre[:2], "rx")

    anim = animation.FuncAnimation(fig, draw, frames=n_frames)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim.save(out, writer=video_writer(out, fps))
    plt.close(fig)
    return out
