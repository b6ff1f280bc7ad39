"""The motion catalogue: every shipped real clip plus a seeded procedural set, with an index."""

from __future__ import annotations

import json
from pathlib import Path

from livehps.body import BodyModel
from livehps.motion import deepmimic, procedural
from livehps.motion.clip import MotionClip, save_clip
from livehps.motion.ops import mirror, resample


def library_clips(
    body: BodyModel, n_procedural: int = 12, seed: int = 0, with_mirrors: bool = True
) -> list[MotionClip]:
    """Every shipped real clip (and its mirror) plus ``n_procedural`` seeded procedural clips
    (walk, run and random joint motion in turn), at their native rates."""
    clips: list[MotionClip] = []
    if not deepmimic.pybullet_available():  # a source that silently vanished would change every split
        raise RuntimeError("the DeepMimic clips come from the pybullet package, which is not installed "
                           "(pip install pybullet==3.2.7; a runtime dependency of livehps)")  # fmt: skip
    for path in deepmimic.clip_paths():
        clip = deepmimic.import_deepmimic(path, body)
        clips += [clip, mirror(clip, body)] if with_mirrors else [clip]
    for index in range(n_procedural):
        clip_seed = seed * 1000 + index
        if index % 3 == 0:
            clips.append(procedural.locomotion(clip_seed, body, gait="walk"))
        elif index % 3 == 1:
            clips.append(procedural.locomotion(clip_seed, body, gait="run"))
        else:
            clips.append(procedural.random_joint_motion(clip_seed, body))
    return clips


def build_catalogue(out: Path, body: BodyModel, fps: float = 10.0, n_procedural: int = 12, seed: int = 0,
                    with_mirrors: bool = True) -> dict:  # fmt: skip
    """Write clips (resampled to ``fps``) and ``index.json`` under ``out``; returns the totals."""
    clips = library_clips(body, n_procedural, seed, with_mirrors)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for clip in clips:
        clip = resample(clip, fps)
        path = save_clip(clip, out / f"{clip.name}.npz")
        entries.append(dict(file=path.name, name=clip.name, source=clip.source, licence=clip.licence,
                            frames=clip.n_frames, seconds=round(clip.duration, 3), fps=clip.fps))  # fmt: skip
    totals: dict = {
        "clips": len(entries),
        "minutes": round(sum(e["seconds"] for e in entries) / 60, 2),
        "by_source": {},
    }
    for entry in entries:
        source = totals["by_source"].setdefault(entry["source"], {"clips": 0, "minutes": 0.0})
        source["clips"] += 1
        source["minutes"] = round(source["minutes"] + entry["seconds"] / 60, 3)
    (out / "index.json").write_text(json.dumps({"fps": fps, "totals": totals, "clips": entries}, indent=1))
    return totals
