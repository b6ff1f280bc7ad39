"""Contact sheet of generated everyday activity (``motion/everyday.py``), or with ``--layered``
of layered clips (``motion/ops.layer``: DeepMimic and the CMU takes, one's legs under another's
arms), or with ``--arms`` of arm variants of those captured clips (``motion/ops.vary_arms``): rows
of clips, columns of frames, each body seen three-quarter from the front with the floor (z = 0)
drawn, so that balance and planted feet can be judged by eye.

    .venv/bin/python scripts/everyday_sheet.py [--seeds 0,1,2,3,4,5] [--frames 8] [--out FILE.png]
    .venv/bin/python scripts/everyday_sheet.py --layered [--cmu ../shared/mocap/cmu] --out FILE.png
    .venv/bin/python scripts/everyday_sheet.py --arms [--cmu ../shared/mocap/cmu] --out FILE.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from livehps.body import BodyModel  # noqa: E402
from livehps.motion.catalogue import arm_variants, layered_clips, library_clips  # noqa: E402
from livehps.motion.everyday import everyday_clip  # noqa: E402
from livehps.synth.run import clip_group, layering_parents  # noqa: E402
from livehps.viz.mesh import draw_mesh  # noqa: E402
from livehps.viz.motion import pose_clip  # noqa: E402


def to_view(vertices: np.ndarray, root: np.ndarray, pelvis: np.ndarray) -> np.ndarray:
    """World (V, 3) Z-up -> the mesh drawer's frame (x right, y up, z to the viewer), the body
    turned so that it faces 35 degrees off the viewer, its pelvis at x = 0 and the floor at y = 0."""
    facing = Rotation.from_rotvec(root).apply([0.0, 0.0, 1.0])  # canonical +Z (the face) in the world
    yaw = np.arctan2(facing[1], facing[0])
    turn = Rotation.from_euler("z", -yaw + np.radians(-90 + 35))  # face -Y (towards the viewer), then 35 deg off
    local = turn.apply(vertices - [pelvis[0], pelvis[1], 0.0])
    return np.stack([local[:, 0], local[:, 2], -local[:, 1]], axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3,4,5")
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--out", type=Path, default=Path("docs/results/everyday_sheet.png"))
    parser.add_argument("--layered", action="store_true", help="layered clips (seeded by the first seed)")
    parser.add_argument("--arms", action="store_true", help="arm variants of captured clips (seeded by the first seed)")
    parser.add_argument("--cmu", default="../shared/mocap/cmu", help="captured clips layered beside DeepMimic's")
    args = parser.parse_args()
    body = BodyModel()
    seeds = [int(s) for s in args.seeds.split(",")]
    named = args.layered or args.arms
    if named:
        parents = layering_parents(library_clips(body, 0, clips=[args.cmu]))
        clips = (layered_clips(parents, len(seeds), body, clip_group, seed=seeds[0]) if args.layered
                 else arm_variants(parents, len(seeds), body, seed=seeds[0]))  # fmt: skip
    else:
        clips = [everyday_clip(seed, body) for seed in seeds]
    figure, axes = plt.subplots(len(seeds), args.frames, figsize=(1.6 * args.frames, 2.6 * len(seeds)), squeeze=False)
    for row, clip in enumerate(clips):
        frames = np.linspace(0, clip.n_frames - 1, args.frames).round().astype(int)
        vertices, joints = pose_clip(clip, body, frames)
        for column, frame in enumerate(frames):
            ax = axes[row, column]
            draw_mesh(ax, to_view(vertices[column], clip.poses[frame, 0], joints[column, 0]), body.faces)
            ax.plot([-0.8, 0.8], [0.0, 0.0], color="0.3", linewidth=1.0)
            ax.set_xlim(-0.8, 0.8)
            ax.set_ylim(-0.05, 2.1)
            label = clip.name if named and column == 0 else f"seed {seeds[row]}" if not named else ""
            ax.set_title(f"{label} {frame / clip.fps:.1f} s".strip(), fontsize=5 if named else 7)
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=80)
    print(args.out)


if __name__ == "__main__":
    main()
