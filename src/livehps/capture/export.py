"""Write captured motion for other tools: AMASS-style ``.npz``, per-frame meshes, BVH, glTF (``.glb``).

World frames: the ``.npz`` is in our Z-up world (as AMASS). BVH and glTF are Y-up formats: the
motion is rotated by -90 degrees about X on the way out (``Y_UP_TO_Z_UP.T``), so a person standing
up in our world stands up in Blender, Maya or a glTF viewer. Both carry the captured shape's rest
skeleton (joint offsets from the body model at the sequence's betas) in metres.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel, posed
from livehps.body.skeleton import JOINT_NAMES, PARENTS, children
from livehps.capture.pipeline import CaptureResult
from livehps.motion.retarget import Y_UP_TO_Z_UP

Z_UP_TO_Y_UP = Y_UP_TO_Z_UP.T


def save_npz(result: CaptureResult, path: Path, body: BodyModel) -> Path:
    """AMASS-style: poses (T, 72), trans (T, 3), betas (10,), mocap_framerate, gender; plus
    joints (T, 24, 3), timestamps (T,), confidence (T,), flags (T,), source_frame, n_points,
    and the body model's digest (the shape space the betas live in)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path, poses=result.poses.reshape(result.n_frames, -1), trans=result.trans, betas=result.betas,
        mocap_framerate=np.float64(result.fps), gender=np.array("neutral"), joints=result.joints,
        timestamps=result.timestamps, confidence=result.confidence, flags=result.flags,
        source_frame=result.source_frame, n_points=result.n_points, body_model=np.array(body.digest),
        name=np.array(path.stem), source=np.array("livehps capture"), licence=np.array("as the input recording"),
    )  # fmt: skip
    return path


def posed_vertices(result: CaptureResult, body: BodyModel) -> np.ndarray:
    """(T, V, 3) world vertices of the captured motion."""
    return posed(body, result.poses, np.repeat(result.betas[None], result.n_frames, 0), result.trans)["vertices"]


def save_meshes(result: CaptureResult, folder: Path, body: BodyModel, suffix: str = ".ply") -> list[Path]:
    """One mesh file per frame (``frame_00000.ply`` ...), in the Z-up world."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    faces = body.faces.numpy()
    paths = []
    for frame, vertices in enumerate(posed_vertices(result, body)):
        path = folder / f"frame_{frame:05d}{suffix}"
        trimesh.Trimesh(vertices, faces, process=False).export(path)
        paths.append(path)
    return paths


def _rest_offsets(body: BodyModel, betas: np.ndarray) -> np.ndarray:
    """(24, 3) rest offset of each joint from its parent (the root's: its rest position), metres."""
    with torch.no_grad():
        rest = body.rest_joints(torch.as_tensor(betas, dtype=torch.float32)[None])[0].double().numpy()
    offsets = rest.copy()
    for joint, parent in enumerate(PARENTS):
        if parent >= 0:
            offsets[joint] = rest[joint] - rest[parent]
    return offsets


def _local_rotations_y_up(result: CaptureResult) -> np.ndarray:
    """(T, 24, 3, 3) local rotations in the Y-up export frame (only the root's changes)."""
    local = Rotation.from_rotvec(result.poses.reshape(-1, 3)).as_matrix().reshape(result.n_frames, 24, 3, 3)
    local[:, 0] = Z_UP_TO_Y_UP @ local[:, 0]
    return local


def save_bvh(result: CaptureResult, path: Path, body: BodyModel) -> Path:
    """BVH (Y up, metres): SMPL joint names, root with 6 channels, ZXY Euler angles in degrees."""
    offsets = _rest_offsets(body, result.betas)
    local = _local_rotations_y_up(result)
    root_positions = result.joints[:, 0] @ Z_UP_TO_Y_UP.T
    euler = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler("ZXY", degrees=True).reshape(result.n_frames, 24, 3)
    lines = ["HIERARCHY"]

    def write(joint: int, depth: int) -> None:
        pad = "  " * depth
        offset = np.zeros(3) if joint == 0 else offsets[joint]
        lines.append(f"{pad}{'ROOT' if joint == 0 else 'JOINT'} {JOINT_NAMES[joint]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        position = "Xposition Yposition Zposition " if joint == 0 else ""
        lines.append(f"{pad}  CHANNELS {6 if joint == 0 else 3} {position}Zrotation Xrotation Yrotation")
        kids = children(joint)
        for child in kids:
            write(child, depth + 1)
        if not kids:  # End Site: 5 cm on along the incoming bone
            direction = offsets[joint] / max(np.linalg.norm(offsets[joint]), 1e-9) * 0.05
            lines.extend(
                [
                    f"{pad}  End Site",
                    pad + "  {",
                    f"{pad}    OFFSET {direction[0]:.6f} {direction[1]:.6f} {direction[2]:.6f}",
                    pad + "  }",
                ]
            )
        lines.append(pad + "}")

    write(0, 0)
    order = []

    def visit(joint: int) -> None:
        order.append(joint)
        for child in children(joint):
            visit(child)

    visit(0)
    lines += ["MOTION", f"Frames: {result.n_frames}", f"Frame Time: {1.0 / result.fps:.8f}"]
    for frame in range(result.n_frames):
        values = list(root_positions[frame]) + [v for j in order for v in euler[frame, j]]
        lines.append(" ".join(f"{v:.6f}" for v in values))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _skin_attributes(body: BodyModel, max_influences: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Top-4 joints and renormalised weights of every vertex (glTF's JOINTS_0 / WEIGHTS_0)."""
    weights = body.weights.double().numpy()
    joints = np.argsort(-weights, axis=1)[:, :max_influences]
    top = np.take_along_axis(weights, joints, 1)
    top = top / np.maximum(top.sum(1, keepdims=True), 1e-12)
    return joints.astype(np.uint16), top.astype(np.float32)


class _GlbBuilder:
    """Accumulates binary buffers and their accessors for one glTF file."""

    COMPONENT = {np.float32: 5126, np.uint16: 5123, np.uint32: 5125}
    TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}

    def __init__(self) -> None:
        self.blob = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, target: int | None = None, bounds: bool = False) -> int:
        array = np.ascontiguousarray(array)
        while len(self.blob) % 4:
            self.blob.append(0)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": array.nbytes}
        if target:
            view["target"] = target
        self.blob.extend(array.tobytes())
        self.views.append(view)
        width = int(np.prod(array.shape[1:])) if array.ndim > 1 else 1
        accessor = {"bufferView": len(self.views) - 1, "componentType": self.COMPONENT[array.dtype.type],
                    "count": int(array.shape[0]), "type": self.TYPE[width]}  # fmt: skip
        if bounds:
            flat = array.reshape(len(array), -1)
            accessor.update(min=flat.min(0).tolist(), max=flat.max(0).tolist())
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def save_glb(result: CaptureResult, path: Path, body: BodyModel) -> Path:
    """Animated skinned glTF 2.0 binary: the captured shape's mesh, its 24-joint skin, one
    animation (root translation, every joint's rotation) at the capture's timestamps (Y up, m).
    Linear blend skinning only: the body model's pose correctives are not carried."""
    offsets = _rest_offsets(body, result.betas)
    with torch.no_grad():
        betas = torch.as_tensor(result.betas, dtype=torch.float32)[None]
        rest_vertices = body.shaped_vertices(betas)[0].double().numpy()
        rest_joints = body.rest_joints(betas)[0].double().numpy()
    joint_ids, joint_weights = _skin_attributes(body)
    build = _GlbBuilder()
    position = build.add(rest_vertices.astype(np.float32), target=34962, bounds=True)
    joints_attr = build.add(joint_ids, target=34962)
    weights_attr = build.add(joint_weights, target=34962)
    indices = build.add(body.faces.numpy().astype(np.uint32).reshape(-1), target=34963)
    inverse_bind = np.tile(np.eye(4), (24, 1, 1))
    inverse_bind[:, :3, 3] = -rest_joints
    inverse_bind_acc = build.add(inverse_bind.transpose(0, 2, 1).reshape(24, 16).astype(np.float32))  # column-major
    times = build.add((result.timestamps - result.timestamps[0]).astype(np.float32), bounds=True)
    local = _local_rotations_y_up(result)
    quats = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat().reshape(result.n_frames, 24, 4)
    root_translation = result.joints[:, 0] @ Z_UP_TO_Y_UP.T
    samplers, channels = [], []
    node_of_joint = [j + 1 for j in range(24)]  # node 0 holds the mesh
    translation_acc = build.add(root_translation.astype(np.float32))
    samplers.append({"input": times, "output": translation_acc, "interpolation": "LINEAR"})
    channels.append({"sampler": 0, "target": {"node": node_of_joint[0], "path": "translation"}})
    for joint in range(24):
        samplers.append({"input": times, "output": build.add(quats[:, joint].astype(np.float32)),
                         "interpolation": "LINEAR"})  # fmt: skip
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node_of_joint[joint], "path": "rotation"}})
    nodes = [{"name": "body", "mesh": 0, "skin": 0}]
    for joint in range(24):
        node = {"name": JOINT_NAMES[joint], "translation": offsets[joint].tolist()}
        kids = [node_of_joint[c] for c in children(joint)]
        if kids:
            node["children"] = kids
        nodes.append(node)
    gltf = {
        "asset": {"version": "2.0", "generator": "livehps capture"},
        "scene": 0, "scenes": [{"nodes": [0, node_of_joint[0]]}], "nodes": nodes,
        "meshes": [{"name": "body", "primitives": [{"attributes": {"POSITION": position, "JOINTS_0": joints_attr,
                                                                   "WEIGHTS_0": weights_attr},
                                                    "indices": indices, "mode": 4}]}],
        "skins": [{"joints": node_of_joint, "inverseBindMatrices": inverse_bind_acc, "skeleton": node_of_joint[0]}],
        "animations": [{"name": "capture", "samplers": samplers, "channels": channels}],
        "accessors": build.accessors, "bufferViews": build.views, "buffers": [{"byteLength": len(build.blob)}],
    }  # fmt: skip
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    blob = bytes(build.blob) + b"\0" * (-len(build.blob) % 4)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as handle:
        handle.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(blob)))
        handle.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        handle.write(struct.pack("<II", len(blob), 0x004E4942) + blob)
    return path


def save_points(frames: list[np.ndarray], timestamps: np.ndarray, path: Path) -> Path:
    """The (cropped) input points as a sequence file ``points`` (M, 3), ``counts`` (T,),
    ``timestamps`` (T,): readable again by ``livehps capture``."""
    counts = np.array([len(f) for f in frames], dtype=np.int64)
    points = np.concatenate(frames).reshape(-1, 3).astype(np.float32) if frames else np.zeros((0, 3), np.float32)
    np.savez(path, points=points, counts=counts, timestamps=np.asarray(timestamps, dtype=np.float64))
    return path


EXPORTERS = {"npz": (save_npz, ".npz"), "bvh": (save_bvh, ".bvh"), "glb": (save_glb, ".glb")}


MESH_FORMATS = ("ply", "obj")
MANIFEST = "outputs.txt"  # what the last run wrote into the folder, one name per line
STAGING = ".livehps-partial"


def writable_folder(out: Path) -> Path:
    """``out`` created if needed; a clear error when it is a file or cannot be written."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: --out is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".livehps-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise ValueError(f"{out}: cannot write into this folder ({error.strerror or error})") from None
    return out


def check_outputs(out: Path, formats: tuple[str, ...], meshes: str | None, overwrite: bool) -> None:
    """Everything about ``out`` that can fail, checked before the work starts: a known format,
    a folder (not a file) that can be written, and no earlier run's outputs unless ``overwrite``
    (then they are removed: the files the earlier run listed in ``outputs.txt``)."""
    unknown = [f for f in formats if f not in EXPORTERS]
    if unknown:
        raise ValueError(f"unknown output format(s) {unknown}; known: {sorted(EXPORTERS)}")
    if meshes is not None and meshes.lstrip(".") not in MESH_FORMATS:
        raise ValueError(f"--meshes {meshes!r}: known mesh formats {list(MESH_FORMATS)}")
    writable_folder(out)
    manifest = out / MANIFEST
    names = manifest.read_text().split("\n") if manifest.exists() else []
    # only plain names in this folder: an edited manifest cannot point --overwrite elsewhere
    earlier = [out / name for name in names if name and Path(name).name == name and name not in (".", "..")]
    earlier = [path for path in earlier if path.exists()]
    if earlier and not overwrite:
        names = ", ".join(p.name for p in earlier[:3]) + (", ..." if len(earlier) > 3 else "")
        raise ValueError(f"{out}: holds an earlier run's outputs ({names}); pass --overwrite or choose another --out")
    for path in earlier:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    manifest.unlink(missing_ok=True)
    shutil.rmtree(out / STAGING, ignore_errors=True)  # an interrupted run's half-written files


def write_outputs(result: CaptureResult, frames: list[np.ndarray] | None, timestamps: np.ndarray | None, out: Path,
                  stem: str, body: BodyModel, formats: tuple[str, ...] = ("npz", "bvh", "glb"),
                  meshes: str | None = None) -> list[Path]:  # fmt: skip
    """Every requested export of one person into ``out``: ``<stem>.npz`` / ``.bvh`` / ``.glb``,
    ``<stem>_points.npz`` (the input points, for render/view; not when ``frames`` is None: a
    stream keeps no points) and ``<stem>_meshes/`` on request.

    Files are written into ``out/.livehps-partial/`` and moved into ``out`` once all of them are
    complete, so an interrupted run leaves no half-written output; their names join ``outputs.txt``."""
    unknown = [f for f in formats if f not in EXPORTERS]
    if unknown:
        raise ValueError(f"unknown output format(s) {unknown}; known: {sorted(EXPORTERS)}")
    staging = out / STAGING
    staging.mkdir(parents=True, exist_ok=True)
    try:
        written = [EXPORTERS[f][0](result, staging / f"{stem}{EXPORTERS[f][1]}", body) for f in formats]
        if frames is not None:
            written.append(save_points(frames, timestamps, staging / f"{stem}_points.npz"))
        if meshes:
            written.append(staging / f"{stem}_meshes")
            save_meshes(result, written[-1], body, "." + meshes.lstrip("."))
    except BaseException:  # interrupted or failed: nothing half-written stays behind
        shutil.rmtree(staging, ignore_errors=True)
        raise
    final = [out / path.name for path in written]
    for path, target in zip(written, final, strict=True):
        if target.is_dir():
            shutil.rmtree(target)
        os.replace(path, target)
    staging.rmdir()
    with open(out / MANIFEST, "a") as manifest:
        manifest.write("".join(f"{path.name}\n" for path in final))
    if meshes:
        final[-1:] = sorted(final[-1].iterdir())
    return final
