"""docs/results/recordings.png: what a Velodyne and an Ouster recording look like after capture.

A walker and a box on flat ground, scanned by a VLP-16 (packets in the vendor's format) and an
OS1-128 (packets made by ouster-sdk) at 1.5 m, written to PCAP, read back with ``livehps``'s
recording readers and captured with ``--crop`` by the shipped model. Per sensor: the decoded
scan from above (grey) with the cropped person (blue), and a side view of the person's points
with the captured skeleton.

    .venv/bin/python scripts/recording_figure.py [--out docs/results/recordings.png]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from livehps.body import BodyModel  # noqa: E402
from livehps.body.skeleton import PARENTS  # noqa: E402
from livehps.capture import capture, load_model  # noqa: E402
from livehps.capture.io import read_input  # noqa: E402
from livehps.lidar import packets  # noqa: E402
from livehps.lidar.raycast import GROUND, HUMAN, STATIC, MeshInstance, ground_quad  # noqa: E402
from livehps.motion.procedural import locomotion  # noqa: E402
from livehps.synth.compose import place_motion, pose_frames  # noqa: E402

FRAMES, HEIGHT = 16, 1.5


def scenes(body: BodyModel) -> list[list[MeshInstance]]:
    walk = locomotion(4, body, seconds=FRAMES / 10 + 1, fps=10.0).slice(0, FRAMES)
    vertices, _ = pose_frames(place_motion(walk, body, np.array([5.0, -1.0]), np.random.default_rng(0)), body)
    box = trimesh.creation.box((2.0, 0.6, 0.8))  # wider than a person: --crop leaves it out
    box.apply_translation((6.5, 2.0, 0.4))
    ground = ground_quad(np.zeros(2), 20.0)
    ground = MeshInstance(ground.vertices, ground.faces, GROUND, 0)
    return [[ground, MeshInstance(np.asarray(box.vertices), np.asarray(box.faces), STATIC, 1),
             MeshInstance(v, body.faces.numpy(), HUMAN, 2)] for v in vertices]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/results/recordings.png"))
    args = parser.parse_args()
    body = BodyModel()
    model = load_model(body=body)
    scene_list = scenes(body)
    sensor = np.array([0.0, 0.0, HEIGHT])
    folder = Path(tempfile.mkdtemp(prefix="livehps-recordings-"))
    payloads, _ = packets.vlp16_scans(scene_list, sensor)
    packets.write_pcap(folder / "vlp16.pcap", payloads)
    info = packets.ouster_info(beams=128, columns=1024)
    from ouster.sdk.pcap import record

    ouster_packets, _ = packets.ouster_scans(info, scene_list, sensor)
    record(ouster_packets, str(folder / "os1-128.pcap"))
    (folder / "os1-128.json").write_text(info.to_json_string())
    recordings = {"Velodyne VLP-16 (.pcap)": (folder / "vlp16.pcap", None),
                  "Ouster OS1-128 (.pcap + .json)": (folder / "os1-128.pcap", folder / "os1-128.json")}  # fmt: skip
    figure, axes = plt.subplots(2, 2, figsize=(11, 9))
    for row, (title, (path, meta)) in enumerate(recordings.items()):
        sequence = read_input(path, meta=meta, sensor_height=HEIGHT)
        (result,) = capture(sequence, model=model, crop=True)
        frame = FRAMES // 2
        scan = sequence.frames[frame]
        from livehps.capture.crop import track_people

        person = track_people(sequence)[0].sequence.frames[frame]
        top = axes[row, 0]
        top.scatter(scan[:, 0], scan[:, 1], s=0.3, c="0.6", linewidths=0)
        top.scatter(person[:, 0], person[:, 1], s=2, c="tab:blue", linewidths=0)
        top.plot(0, 0, "k^")
        top.set(xlim=(-2, 10), ylim=(-6, 6), aspect="equal", title=f"{title}: frame {frame}, {len(scan):,} points",
                xlabel="x (m)", ylabel="y (m)")  # fmt: skip
        side = axes[row, 1]
        joints = result.joints[frame]
        side.scatter(person[:, 0], person[:, 2], s=4, c="tab:blue", linewidths=0, label=f"{len(person)} person points")
        for joint, parent in enumerate(PARENTS):
            if parent >= 0:
                side.plot(joints[[joint, parent], 0], joints[[joint, parent], 2], "r-", lw=2)
        side.plot([], [], "r-", label="captured skeleton (shipped model)")
        side.set(aspect="equal", ylim=(0.0, 2.3), title="side view after capture --crop", xlabel="x (m)",
                 ylabel="z (m)")  # fmt: skip
        side.legend(loc="upper right", fontsize=7)
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
