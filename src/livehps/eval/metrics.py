"""The paper's metrics on one sequence at a time (never across a sequence boundary).

Inputs are numpy arrays for one sequence: joints (T, 24, 3) and vertices (T, V, 3) in metres,
global joint rotations (T, 24, 3, 3), translations (T, 3) = pelvis positions, fps in Hz.

Standard definitions (the default):
- J/V Err (PS): mean L2 of root-aligned (pelvis subtracted) joints / vertices, mm; (P) the same
  with the predicted pose on the GT shape (the caller poses that body).
- J/V Err (PST): mean L2 of global joints / vertices (true global error), mm.
- Ang Err: geodesic angle between predicted and GT global joint rotations, degrees, all 24 joints.
- Accel Err: |a_pred - a_gt| with a = x[t-1] - 2 x[t] + x[t+1] of global joints, / dt^2, m/s^2.
- Jitter: |x[t+2] - 3 x[t+1] + 3 x[t] - x[t-1]| / dt^3 of global predicted joints, in 10^2 m/s^3.
- PA-MPJPE (mm, Procrustes-aligned), PCK@0.3 / 0.5 (share of joints within that fraction of a
  0.5127 m torso, root-aligned), translation error (mm), foot skating (m/s).

``paper_compatible=True`` reproduces the LiveHPS test code instead: PST compares
``pred_local + (gt_T - pred_T)`` with the root-centred GT (the translation error enters with the
opposite sign); Ang Err averages | |angle(R_gt)| - |angle(R_pred)| | over 19 joints (10, 11, 15, 22,
23 dropped) of the rotations the LiveHPS code accumulates along its six chains from leaf to root
(``chain_accumulated``); Jitter and Accel Err on root-centred joints.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

TORSO_M = 0.5127
PAPER_ANGLE_JOINTS = [j for j in range(24) if j not in (10, 11, 15, 22, 23)]
FEET = (7, 8, 10, 11)


def root_aligned(points: np.ndarray, root: np.ndarray) -> np.ndarray:
    """(T, N, 3) minus (T, 3) root positions."""
    return points - root[:, None]


def mean_error_mm(prediction: np.ndarray, target: np.ndarray) -> float:
    return float(np.linalg.norm(prediction - target, axis=-1).mean() * 1000)


def pst_error_mm(pred: np.ndarray, gt: np.ndarray, pred_root: np.ndarray, gt_root: np.ndarray,
                 paper_compatible: bool = False) -> float:  # fmt: skip
    """Global error of joints or vertices (T, N, 3) with their own roots (T, 3), mm."""
    if paper_compatible:
        shifted = root_aligned(pred, pred_root) + (gt_root - pred_root)[:, None]
        return mean_error_mm(shifted, root_aligned(gt, gt_root))
    return mean_error_mm(pred, gt)


def geodesic_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of a^T b in degrees, (...)."""
    relative = np.swapaxes(a, -1, -2) @ b
    cos = (np.trace(relative, axis1=-2, axis2=-1) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


# the LiveHPS test code's kinematic chains, each listed from the leaf to the root
PAPER_CHAINS = ((20, 18, 16, 13, 9, 6, 3, 0), (21, 19, 17, 14, 9, 6, 3, 0), (7, 4, 1, 0), (8, 5, 2, 0),
                (12, 9, 6, 3, 0), (0,))  # fmt: skip


def chain_accumulated(local: np.ndarray) -> np.ndarray:
    """(T, 24, 3, 3) local rotations -> the rotations the LiveHPS code compares: along each chain
    of ``PAPER_CHAINS``, from the leaf towards the root, R = L_joint @ R (starting from the
    identity) is stored at each joint; a joint on several chains keeps the last chain's value
    (joints on no chain stay the identity)."""
    out = np.broadcast_to(np.eye(3), local.shape).copy()
    for chain in PAPER_CHAINS:
        product = np.broadcast_to(np.eye(3), local[:, 0].shape)
        for joint in chain:
            product = local[:, joint] @ product
            out[:, joint] = product
    return out


def angle_error_deg(pred_global: np.ndarray, gt_global: np.ndarray, pred_local: np.ndarray | None = None,
                    gt_local: np.ndarray | None = None, paper_compatible: bool = False) -> float:  # fmt: skip
    """Standard: geodesic between global joint rotations (T, 24, 3, 3). Paper-compatible: needs the
    local rotations, accumulated child-first, magnitude differences over 19 joints."""
    if not paper_compatible:
        return float(geodesic_deg(pred_global, gt_global).mean())
    if pred_local is None or gt_local is None:
        raise ValueError("the paper-compatible angle error needs local rotations")

    identity = np.eye(3)
    magnitude = lambda r: geodesic_deg(np.broadcast_to(identity, r.shape), r)  # noqa: E731
    pred, gt = chain_accumulated(pred_local), chain_accumulated(gt_local)
    return float(np.abs(magnitude(gt[:, PAPER_ANGLE_JOINTS]) - magnitude(pred[:, PAPER_ANGLE_JOINTS])).mean())


def acceleration(points: np.ndarray, fps: float) -> np.ndarray:
    """(T, N, 3) -> (T - 2, N, 3) second differences in m/s^2."""
    return (points[:-2] - 2 * points[1:-1] + points[2:]) * fps**2


def runs_of(seen: np.ndarray | None, count: int, span: int) -> np.ndarray | slice:
    """Which of the ``count`` = T - span + 1 finite-difference stencils of ``span`` frames have
    every frame seen (all of them when ``seen`` is None)."""
    if seen is None:
        return slice(None)
    return np.all([seen[k : k + count] for k in range(span)], axis=0)


def accel_error(pred: np.ndarray, gt: np.ndarray, fps: float, seen: np.ndarray | None = None) -> float:
    """Mean |a_pred - a_gt| in m/s^2 over stencils of seen frames (0 when there is none)."""
    if len(pred) < 3:
        return 0.0
    error = np.linalg.norm(acceleration(pred, fps) - acceleration(gt, fps), axis=-1)[runs_of(seen, len(pred) - 2, 3)]
    return float(error.mean()) if error.size else 0.0


def jitter(points: np.ndarray, fps: float, seen: np.ndarray | None = None) -> float:
    """Mean third-difference norm, 10^2 m/s^3, over stencils of seen frames (0 when there is none)."""
    if len(points) < 4:
        return 0.0
    jerk = (points[3:] - 3 * points[2:-1] + 3 * points[1:-2] - points[:-3]) * fps**3
    norms = np.linalg.norm(jerk, axis=-1)[runs_of(seen, len(points) - 3, 4)]
    return float(norms.mean() / 100.0) if norms.size else 0.0


def procrustes_aligned(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per frame similarity (rotation, scale, translation) alignment of (T, N, 3) pred onto gt."""
    aligned = np.empty_like(pred)
    for t in range(len(pred)):
        mu_p, mu_g = pred[t].mean(0), gt[t].mean(0)
        p, g = pred[t] - mu_p, gt[t] - mu_g
        u, s, vt = np.linalg.svd(p.T @ g)
        d = np.sign(np.linalg.det(u @ vt))
        correction = np.diag([1.0, 1.0, d])
        rotation = u @ correction @ vt
        scale = (s * np.diag(correction)).sum() / max((p**2).sum(), 1e-12)
        aligned[t] = scale * p @ rotation + mu_g
    return aligned


def pck(pred_local: np.ndarray, gt_local: np.ndarray, fraction: float) -> float:
    """Share of root-aligned joints within ``fraction`` x 0.5127 m of the GT."""
    return float((np.linalg.norm(pred_local - gt_local, axis=-1) < fraction * TORSO_M).mean())


def foot_skating(joints: np.ndarray, fps: float, contact_height: float = 0.05) -> float:
    """Mean horizontal speed (m/s) of ankle/toe joints within ``contact_height`` of the sequence's lowest."""
    feet = joints[:, FEET]
    contact = feet[..., 2] < feet[..., 2].min() + contact_height
    speed = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1) * fps
    both = contact[1:] & contact[:-1]
    return float(speed[both].mean()) if both.any() else 0.0


@dataclass
class SequenceMetrics:
    j_err_ps: float
    v_err_ps: float
    j_err_pst: float
    v_err_pst: float
    ang_err: float
    accel_err: float
    jitter: float
    pa_mpjpe: float
    pck_03: float
    pck_05: float
    trans_err: float
    foot_skating: float
    frames: int  # frames scored: those with at least one human point (all, when that is unknown)
    gt_jitter: float = 0.0  # the ground truth's own Jitter (same stencils): the floor a smooth prediction is judged by
    unseen_frames: int = 0  # frames without a human point: not in the figures above
    j_err_pst_unseen: float = 0.0  # J Err (PST) on those frames alone (0 when there is none)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def sequence_metrics(pred: dict[str, np.ndarray], gt: dict[str, np.ndarray], fps: float,
                     paper_compatible: bool = False, seen: np.ndarray | None = None) -> SequenceMetrics:  # fmt: skip
    """All metrics of one sequence. ``pred`` and ``gt`` hold joints (T, 24, 3), vertices (T, V, 3),
    rotations (T, 24, 3, 3) global and local_rotations (T, 24, 3, 3); the root is joint 0.

    ``seen`` (T,) bool: frames with at least one human point. Only those are scored (as in the
    paper's datasets, where every frame holds the person); Accel Err and Jitter use the stencils of
    consecutive seen frames; the J Err (PST) of the unseen frames is reported on its own."""
    if seen is not None and not np.all(seen):
        seen = np.asarray(seen, dtype=bool)
        unseen = ~seen
        unseen_error = mean_error_mm(pred["joints"][unseen], gt["joints"][unseen])
        if not seen.any():
            zeros = {key: 0.0 for key in SequenceMetrics.__dataclass_fields__ if key not in ("frames", "unseen_frames")}
            return SequenceMetrics(**zeros | {"frames": 0, "unseen_frames": int(unseen.sum()),
                                              "j_err_pst_unseen": unseen_error})  # fmt: skip
        frames = {key: {k: v[seen] for k, v in side.items()} for key, side in (("pred", pred), ("gt", gt))}
        per_frame = sequence_metrics(frames["pred"], frames["gt"], fps, paper_compatible)
        motion = (lambda j: root_aligned(j, j[:, 0])) if paper_compatible else (lambda j: j)  # noqa: E731
        return SequenceMetrics(**per_frame.as_dict() | {
            "accel_err": accel_error(motion(pred["joints"]), motion(gt["joints"]), fps, seen),
            "jitter": jitter(motion(pred["joints"]), fps, seen), "gt_jitter": jitter(motion(gt["joints"]), fps, seen),
            "foot_skating": foot_skating(pred["joints"], fps),
            "unseen_frames": int(unseen.sum()), "j_err_pst_unseen": unseen_error})  # fmt: skip
    pj, gj = pred["joints"], gt["joints"]
    pv, gv = pred["vertices"], gt["vertices"]
    p_root, g_root = pj[:, 0], gj[:, 0]
    pj_local, gj_local = root_aligned(pj, p_root), root_aligned(gj, g_root)
    motion_pred, motion_gt = (pj_local, gj_local) if paper_compatible else (pj, gj)
    return SequenceMetrics(
        j_err_ps=mean_error_mm(pj_local, gj_local),
        v_err_ps=mean_error_mm(root_aligned(pv, p_root), root_aligned(gv, g_root)),
        j_err_pst=pst_error_mm(pj, gj, p_root, g_root, paper_compatible),
        v_err_pst=pst_error_mm(pv, gv, p_root, g_root, paper_compatible),
        ang_err=angle_error_deg(
            pred["rotations"], gt["rotations"], pred.get("local_rotations"), gt.get("local_rotations"), paper_compatible
        ),  # fmt: skip
        accel_err=accel_error(motion_pred, motion_gt, fps),
        jitter=jitter(motion_pred, fps),
        gt_jitter=jitter(motion_gt, fps),
        pa_mpjpe=mean_error_mm(procrustes_aligned(pj, gj), gj),
        pck_03=pck(pj_local, gj_local, 0.3),
        pck_05=pck(pj_local, gj_local, 0.5),
        trans_err=mean_error_mm(p_root[:, None], g_root[:, None]),
        foot_skating=foot_skating(pj, fps),
        frames=len(pj),
    )


def summarise(per_sequence: list[SequenceMetrics]) -> dict[str, float]:
    """Frame-weighted means over sequences (each metric computed within its sequence)."""
    frames = np.array([m.frames for m in per_sequence], dtype=np.float64)
    unseen = np.array([m.unseen_frames for m in per_sequence], dtype=np.float64)
    out = {}
    for key in SequenceMetrics.__dataclass_fields__:
        if key in ("frames", "unseen_frames"):
            continue
        weights = unseen if key == "j_err_pst_unseen" else frames
        values = np.array([getattr(m, key) for m in per_sequence])
        out[key] = float((values * weights).sum() / weights.sum()) if weights.sum() else 0.0
    out["frames"] = int(frames.sum())
    out["unseen_frames"] = int(unseen.sum())
    out["unseen_share"] = float(unseen.sum() / max(frames.sum() + unseen.sum(), 1))
    return out
