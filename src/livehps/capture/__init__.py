"""Point clouds in, SMPL motion out: read a recording, capture each person, export and show it."""

from __future__ import annotations

from pathlib import Path

from livehps.capture.io import CaptureInputError, PointSequence, read_input
from livehps.capture.pipeline import CaptureResult, capture_sequence, split_at_gaps
from livehps.models.refine import REFINE_BY_DEFAULT
from livehps.models.segmenter import GATE_BY_DEFAULT, SEGMENT_BY_DEFAULT
from livehps.models.windowing import MIRROR_BY_DEFAULT

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "models" / "weights" / "livehps_pp_small.pt"

__all__ = ["CaptureInputError", "CaptureResult", "PointSequence", "capture", "load_model", "people_and_segments",
           "read_input"]  # fmt: skip


def load_model(checkpoint: str | Path | None = None, body=None, refine: bool = REFINE_BY_DEFAULT,
               segment: bool | str | Path = SEGMENT_BY_DEFAULT, mirror: bool = MIRROR_BY_DEFAULT,
               gate: bool = GATE_BY_DEFAULT):  # fmt: skip
    """The network of ``checkpoint`` (default: the shipped LiveHPS++ small model), in eval mode;
    ``refine``: with test-time refinement of each captured sequence (``models/refine.py``; off by
    default, streaming does without it); ``segment``:
    only the points that a human segmenter keeps reach the network (``models/segmenter.py``;
    True: the shipped segmenter, or a segmenter checkpoint's path); ``mirror``: every window also
    runs on the mirrored scene, blended in (``models/windowing.py``; on by default, never for a
    model with IMU inputs; streaming does without it); ``gate``: with a segmenter, the points far
    from the network's own body are dropped too (``models/segmenter.BodyGate``; off by default,
    never for a model with IMU inputs; streaming does without it)."""
    from livehps.body import BodyModel
    from livehps.models.checkpoint import model_from_checkpoint
    from livehps.models.refine import Refinement
    from livehps.models.segmenter import BodyGate, load_segmenter

    path = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINT
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: no such checkpoint" + ("" if checkpoint else " (the shipped default is missing)")
        )
    model = model_from_checkpoint(path, body or BodyModel())
    model.refinement = Refinement() if refine else None
    model.mirror = mirror and not model.uses_imu
    model.use_segmenter(load_segmenter(None if segment is True else segment) if segment else None)
    model.gate = BodyGate() if gate and segment and not model.uses_imu else None
    return model


def capture(source, checkpoint: str | Path | None = None, fps: float = 10.0, crop: bool = False,
            model=None, stride: int | None = None) -> list[CaptureResult]:  # fmt: skip
    """Capture motion from ``source`` (a folder of frames, a sequence file, or a ``PointSequence``).

    ``crop=False``: the points are one person (the paper's setting) -> one result.
    ``crop=True``: raw full scans -> ground removal, clustering, tracking; one result per person.
    """
    model = model or load_model(checkpoint)
    sequence = source if isinstance(source, PointSequence) else read_input(source, fps)
    return [capture_sequence(model, part, stride) for _, part in people_and_segments(sequence, crop)]


def people_and_segments(sequence: PointSequence, crop: bool = False) -> list[tuple[str, PointSequence]]:
    """What one recording captures into: ``(output stem, sequence)`` per person (``crop``: raw
    scans tracked and cropped) and per segment (``split_at_gaps``); ``motion`` when one of each."""
    if crop:
        from livehps.capture.crop import track_people

        people = [track.sequence for track in track_people(sequence)]
    else:
        people = [sequence]
    parts = []
    for index, person in enumerate(people):
        segments = split_at_gaps(person)
        for number, segment in enumerate(segments):
            stem = "motion" if len(people) == 1 else f"person_{index}"
            parts.append((stem if len(segments) == 1 else f"{stem}_segment_{number + 1}", segment))
    return parts
