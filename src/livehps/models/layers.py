"""Building blocks: MLPs, PointNet, sinusoidal positional encoding."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import torch
import torch.nn.functional as F
from torch import nn


def mlp(dims: list[int] | tuple[int, ...], final_activation: bool = False) -> nn.Sequential:
    """Linear layers with ReLU between them (and after the last one if asked)."""
    layers: list[nn.Module] = []
    for index, (a, b) in enumerate(zip(dims[:-1], dims[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if index < len(dims) - 2 or final_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def sinusoidal_encoding(length: int, dim: int, device=None, dtype=None) -> torch.Tensor:
    """(length, dim) transformer positional encoding."""
    position = torch.arange(length, device=device, dtype=torch.float32)[:, None]
    frequency = torch.exp(torch.arange(0, dim, 2, device=device, dtype=torch.float32) * (-math.log(10000.0) / dim))
    encoding = torch.zeros(length, dim, device=device)
    encoding[:, 0::2] = torch.sin(position * frequency)
    encoding[:, 1::2] = torch.cos(position * frequency[: dim // 2])
    return encoding.to(dtype) if dtype is not None else encoding


def pointwise(in_dim: int, out_dim: int, activation: bool = True) -> nn.Sequential:
    """A shared per-point layer (PointNet's 1x1 convolution) on channels-last (M, C) rows:
    Linear + BatchNorm (+ ReLU). A matmul on (M, C) runs ~1.3x faster on CPU than Conv1d on (N, C, P)."""
    layers: list[nn.Module] = [nn.Linear(in_dim, out_dim), nn.BatchNorm1d(out_dim)]
    return nn.Sequential(*layers, nn.ReLU()) if activation else nn.Sequential(*layers)


def apply_pointwise(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """(N, P, C_in) -> (N, P, C_out): BatchNorm statistics over all N x P points. In eval mode each
    BatchNorm is folded into the Linear before it (one matmul instead of a matmul and a normalisation
    pass: ~8 ms of a paper-sized bf16 window), the same numbers up to rounding, and a ReLU after it
    joins the matmul (``linear``)."""
    rows = x.reshape(-1, x.shape[-1])
    if layers.training:
        return layers(rows).view(*x.shape[:-1], -1)
    modules = list(layers)
    index = 0
    while index < len(modules):
        module = modules[index]
        index += 1
        if not isinstance(module, nn.Linear):
            rows = module(rows)
            continue
        weight, bias = module.weight, module.bias
        if index < len(modules) and isinstance(modules[index], nn.BatchNorm1d):
            weight, bias = folded_batch_norm(module, modules[index])
            index += 1
        relu = index < len(modules) and isinstance(modules[index], nn.ReLU)
        index += relu
        rows = linear(rows, weight, bias, relu)
    return rows.view(*x.shape[:-1], -1)


FUSED_LINEAR = torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_linear_pointwise")


def linear(rows: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, relu: bool = False) -> torch.Tensor:
    """(M, C_in) rows -> (M, C_out), ``F.linear`` (then ReLU). Without a gradient, on float32 CPU
    tensors, oneDNN's linear with the bias and the ReLU as post-ops: the output is written once,
    where ``F.linear`` first copies the bias into it and the ReLU reads and writes it again (2-5x
    faster on (131072, 48-96) rows here, docs/model.md; the same numbers up to rounding)."""
    needs_grad = torch.is_grad_enabled() and (rows.requires_grad or weight.requires_grad)
    if FUSED_LINEAR and not needs_grad and len(rows) and rows.device.type == "cpu" \
            and rows.dtype == weight.dtype == torch.float32:  # fmt: skip
        post_op = "relu" if relu else "none"
        return torch.ops.mkldnn._linear_pointwise(rows.contiguous(), weight.contiguous(), bias, post_op, [], "")
    out = F.linear(rows, weight, bias)
    return out.relu_() if relu else out


def folded_batch_norm(linear: nn.Linear, norm: nn.BatchNorm1d) -> tuple[torch.Tensor, torch.Tensor]:
    """Weight (out, in) and bias (out,) of ``norm(linear(x))`` with the running statistics, computed
    in float32 and returned in the layer's dtype."""
    scale = norm.weight.float() * torch.rsqrt(norm.running_var.float() + norm.eps)
    bias = linear.bias.float() if linear.bias is not None else torch.zeros_like(scale)
    weight = linear.weight.float() * scale[:, None]
    shift = (bias - norm.running_mean.float()) * scale + norm.bias.float()
    return weight.to(linear.weight.dtype), shift.to(linear.weight.dtype)


def max_pool(x: torch.Tensor) -> torch.Tensor:
    """(N, P, C) -> (N, C), max over the points. With a gradient: ``max``, which keeps the arg-max,
    so its backward is a scatter (~2.6x faster on CPU than ``amax``'s, which compares every point
    with the maximum). Without: ``amax``, whose forward is ~3-8x faster (no indices)."""
    if torch.is_grad_enabled() and x.requires_grad:
        return x.max(dim=1).values
    return x.amax(dim=1)


def batch_statistics(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(M, C) -> per-channel mean and biased variance (C,), (C,). On CPU by BatchNorm's own
    statistics kernel (``batch_norm_update_stats``, which returns the variance there; 13 vs 188 ms
    for ``var_mean`` over the rows of (131072, 128), one thread; tested)."""
    if rows.device.type == "cpu":
        return torch.batch_norm_update_stats(rows, None, None, 0.0)
    var, mean = torch.var_mean(rows, dim=0, correction=0)
    return mean, var


class _PooledBatchNorm(torch.autograd.Function):
    """(N, P, C) pre-normalisation features z -> (N, C) max over the points of BatchNorm(z) with the
    batch's statistics (over all N x P points), and the statistics (mean, biased variance) for the
    running averages. BatchNorm is a per-channel affine map, increasing where its scale is >= 0,
    so the max of the normalised points is the normalised max (the min where the scale is < 0): the
    normalised (N, P, C) tensor, its max-pool and their backward passes are never materialised.
    Backward: BatchNorm's gradient with the upstream gradient non-zero only at each channel's
    selected point, dz = scale (dy - mean(dy) - xhat mean(dy xhat)), a per-channel affine map of z
    plus a scatter."""

    @staticmethod
    def forward(ctx, z, weight, bias, eps):  # noqa: ANN001, ANN205
        mean, var = batch_statistics(z.reshape(-1, z.shape[-1]))
        rstd = torch.rsqrt(var + eps)
        scale = weight * rstd
        extreme, index = z.max(dim=1)
        if bool((scale < 0).any()):
            low, low_index = z.min(dim=1)
            up = scale >= 0
            extreme, index = torch.where(up, extreme, low), torch.where(up, index, low_index)
        ctx.save_for_backward(z, weight, mean, rstd, extreme, index)
        ctx.mark_non_differentiable(mean, var)
        return (extreme - mean) * scale + bias, mean, var

    @staticmethod
    def backward(ctx, grad, _grad_mean, _grad_var):  # noqa: ANN001, ANN205
        z, weight, mean, rstd, extreme, index = ctx.saved_tensors
        rows = z.shape[0] * z.shape[1]
        grad_bias = grad.sum(0)
        grad_weight = (grad * (extreme - mean) * rstd).sum(0)
        grad_z = None
        if ctx.needs_input_grad[0]:
            scale = weight * rstd
            per_row, per_xhat = grad_bias / rows, grad_weight / rows
            coefficient = -scale * per_xhat * rstd
            grad_z = torch.addcmul(-scale * (per_row - per_xhat * rstd * mean), z, coefficient)
            grad_z.scatter_add_(1, index[:, None], (grad * scale)[:, None])
        return grad_z, grad_weight, grad_bias, None


def pooled_pointwise(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``max_pool(apply_pointwise(layers, x))``, (N, P, C_in) -> (N, C_out). A training-mode Linear +
    BatchNorm takes ``_PooledBatchNorm`` (the same numbers up to rounding, the running statistics
    updated as BatchNorm updates them; tested): the PointNet's widest per-point tensor is then
    written once, by the Linear, and read twice (statistics, max)."""
    linear_layer, norm = layers[0], layers[-1]
    batch_norm = isinstance(norm, nn.BatchNorm1d) and norm.affine and norm.track_running_stats
    if not (layers.training and len(layers) == 2 and isinstance(linear_layer, nn.Linear) and batch_norm
            and x.dim() == 3):  # fmt: skip
        return max_pool(apply_pointwise(layers, x))
    rows = x.reshape(-1, x.shape[-1])
    z = F.linear(rows, linear_layer.weight, linear_layer.bias).view(*x.shape[:-1], -1)
    pooled, mean, var = _PooledBatchNorm.apply(z, norm.weight, norm.bias, norm.eps)
    update_running_statistics(norm, mean, var, len(rows))
    return pooled


@dataclass(frozen=True)
class DistinctPoints:
    """The distinct points of each frame of an (N, P, C) batch, packed frame by frame: a frame
    with fewer points than P is tiled to P by the preprocessing, and every copy of a point gives
    the same per-point features, so a PointNet computes them once per distinct point.
    ``index`` (M,): the flat row (of N x P) of each distinct point's first copy; ``frame`` (M,):
    its frame; ``counts`` (M,): its copies (float, the rows' weights in the batch statistics);
    ``inverse`` (N x P,): the packed row of every point."""

    index: torch.Tensor
    frame: torch.Tensor
    counts: torch.Tensor
    inverse: torch.Tensor
    n_frames: int

    @cached_property
    def buckets(self) -> list[FrameBucket]:
        """The frames grouped by their distinct count rounded up to ``FRAME_BUCKET``, each group's
        rows padded to that width (a frame's rows are contiguous, frame by frame)."""
        per_frame = torch.bincount(self.frame, minlength=self.n_frames)
        start = torch.cumsum(per_frame, 0) - per_frame
        width = (per_frame + FRAME_BUCKET - 1) // FRAME_BUCKET * FRAME_BUCKET
        buckets = []
        for bucket in torch.unique(width).tolist():
            frames = torch.nonzero(width == bucket).squeeze(1)
            slot = torch.arange(bucket, device=self.frame.device)
            valid = slot < per_frame[frames, None]
            rows = torch.where(valid, start[frames, None] + slot, start[frames, None])
            buckets.append(FrameBucket(frames, rows, valid))
        return buckets


# frames are batched by distinct count in steps of this many rows (``DistinctPoints.buckets``)
FRAME_BUCKET = 32


@dataclass(frozen=True)
class FrameBucket:
    """Frames of about one distinct count: ``frames`` (G,), ``rows`` (G, W) the packed row in each
    slot (a padding slot repeats the frame's first row), ``valid`` (G, W) the slots that are not
    padding."""

    frames: torch.Tensor
    rows: torch.Tensor
    valid: torch.Tensor


@dataclass(frozen=True)
class PackedRows:
    """Per-point features of the distinct points only: ``rows`` (M, C) of ``distinct``, standing
    for a (*shape, C) tensor (``full``); reshape them with ``view`` before unpacking."""

    rows: torch.Tensor
    distinct: DistinctPoints
    shape: tuple[int, ...]

    def view(self, *shape: int) -> PackedRows:
        """The same rows standing for a (*shape[:-1], C) tensor (the last entry: -1 or C)."""
        return PackedRows(self.rows, self.distinct, tuple(shape[:-1]))

    def full(self) -> torch.Tensor:
        """(*shape, C): every point's row (a copy per point)."""
        return self.rows.index_select(0, self.distinct.inverse).view(*self.shape, -1)


def _signed64(value: int) -> int:
    """``value`` modulo 2^64 as a signed 64-bit integer (what torch's int64 arithmetic wraps to)."""
    value %= 2**64
    return value - 2**64 if value >= 2**63 else value


# odd 64-bit multipliers (odd multiples of 2^64 / golden ratio) mixing a point's channel words into one key
_KEY_MULTIPLIERS = tuple(_signed64(0x9E3779B97F4A7C15 * (2 * k + 1)) for k in range(8))


def _point_keys(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
    """(bits (N, P, C) integer words of ``x``, keys (N, P) int64 mixing them), or None for a dtype
    without a 32- or 64-bit word or more than 8 channels."""
    if x.dtype == torch.float32:
        bits = x.detach().contiguous().view(torch.int32)
        words = bits.to(torch.int64) & 0xFFFFFFFF
    elif x.dtype == torch.float64:
        bits = words = x.detach().contiguous().view(torch.int64)
    else:
        return None
    if x.shape[-1] > len(_KEY_MULTIPLIERS):
        return None
    key = torch.zeros(x.shape[:-1], dtype=torch.int64, device=x.device)
    for channel in range(x.shape[-1]):
        key = (key ^ (key >> 29)) + words[..., channel] * _KEY_MULTIPLIERS[channel]  # wraps around
    return bits, key


@torch.no_grad()
def distinct_points(x: torch.Tensor) -> DistinctPoints:
    """(N, P, C) -> its ``DistinctPoints``: equal means equal in every channel, bit for bit.

    Each frame's points are sorted once, stably, by a 64-bit key mixed from their bits, and a
    point joins the row before it where every channel's bits agree. Equal points have equal keys,
    so they sit together unless another point with the same key falls between them; then a copy
    gets its own row, which computes the same features and keeps the counts (a packed PointNet is
    exact either way, tested with every key equal). One sort instead of one per channel (the
    lexsort below, kept for other dtypes): 12.8 -> 8.8 ms for 512 frames of 256 points here."""
    n, p, c = x.shape
    keyed = _point_keys(x)
    if keyed is not None:
        bits, key = keyed
        order = torch.sort(key, dim=1, stable=True).indices
    else:
        bits = x.detach()
        order = torch.arange(p, device=x.device).expand(n, p)
        for channel in reversed(range(c)):  # least significant key first: stable sorts make a lexsort
            keys = torch.gather(bits[..., channel], 1, order)
            order = torch.gather(order, 1, torch.sort(keys, dim=1, stable=True).indices)
    ordered = torch.gather(bits, 1, order[..., None].expand(-1, -1, c))
    first = torch.ones(n, p, dtype=torch.bool, device=x.device)
    first[:, 1:] = (ordered[:, 1:] != ordered[:, :-1]).any(-1)
    packed_of_ordered = torch.cumsum(first.reshape(-1), 0) - 1  # (N P,) in the sorted order
    flat_order = (order + torch.arange(n, device=x.device)[:, None] * p).reshape(-1)
    inverse = torch.empty_like(packed_of_ordered)
    inverse[flat_order] = packed_of_ordered
    first_flat = first.reshape(-1)
    index = flat_order[first_flat]
    counts = torch.bincount(inverse, minlength=len(index)).to(x.dtype)
    return DistinctPoints(index, index // p, counts, inverse, n)


def counted_statistics(z: torch.Tensor, counts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel mean and biased variance (C,) of (M, C) rows where row j stands for ``counts[j]``
    equal rows (two GEMVs; the variance of the centred rows, not E[z^2] - mean^2, which cancels
    in float32 where the mean is large against the spread)."""
    total = counts.sum()
    mean = (counts @ z) / total
    centred = z - mean
    return mean, (counts @ (centred * centred)) / total


def counted_norm_gradient(z: torch.Tensor, counts: torch.Tensor, grad: torch.Tensor | None, scale: torch.Tensor,
                          mean: torch.Tensor, rstd: torch.Tensor, grad_bias: torch.Tensor,
                          grad_weight: torch.Tensor) -> torch.Tensor:  # fmt: skip
    """BatchNorm's input gradient on packed rows (``_CountedBatchNorm``): scale G_j plus counts_j
    (alpha + beta z_j) per channel, alpha and beta from the summed gradients (``grad`` None: G is
    zero but at rows the caller scatters to)."""
    total = counts.sum()
    beta = -scale * rstd * grad_weight / total
    alpha = -scale * grad_bias / total - beta * mean
    shared = torch.addcmul(alpha, z, beta).mul_(counts[:, None])
    return shared if grad is None else shared.addcmul_(grad, scale)


class _CountedBatchNorm(torch.autograd.Function):
    """Training-mode BatchNorm of (M, C) packed rows ``z`` where row j stands for ``counts[j]``
    equal rows: the statistics and the gradient are those of BatchNorm over the unpacked rows.
    Backward (G_j: the summed gradient of row j's copies, W = sum of counts, xhat = (z - mean) rstd):
    dz_j = scale (G_j - counts_j sum(G) / W - counts_j xhat_j sum(G xhat) / W)."""

    @staticmethod
    def forward(ctx, z, counts, weight, bias, eps):  # noqa: ANN001, ANN205
        mean, var = counted_statistics(z, counts)
        rstd = torch.rsqrt(var + eps)
        scale = weight * rstd
        ctx.save_for_backward(z, counts, weight, mean, rstd)
        ctx.mark_non_differentiable(mean, var)
        return torch.addcmul(bias - mean * scale, z, scale), mean, var

    @staticmethod
    def backward(ctx, grad, _grad_mean, _grad_var):  # noqa: ANN001, ANN205
        z, counts, weight, mean, rstd = ctx.saved_tensors
        grad_bias = grad.sum(0)
        grad_weight = ((grad * z).sum(0) - mean * grad_bias) * rstd
        grad_z = None
        if ctx.needs_input_grad[0]:
            grad_z = counted_norm_gradient(z, counts, grad, weight * rstd, mean, rstd, grad_bias, grad_weight)
        return grad_z, None, grad_weight, grad_bias, None


def update_running_statistics(norm: nn.BatchNorm1d, mean: torch.Tensor, var: torch.Tensor, n: int) -> None:
    """``norm``'s running averages after a batch of ``n`` rows with these statistics, as BatchNorm
    updates them (the variance unbiased)."""
    with torch.no_grad():
        norm.num_batches_tracked.add_(1)
        momentum = norm.momentum if norm.momentum is not None else 1.0 / float(norm.num_batches_tracked)
        norm.running_mean.lerp_(mean, momentum)
        norm.running_var.lerp_(var * (n / max(n - 1, 1)), momentum)


def counted_pointwise(layers: nn.Sequential, rows: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """``apply_pointwise`` on packed (M, C_in) rows, each standing for ``counts`` equal points:
    the same outputs as on the unpacked points up to rounding (batch statistics included)."""
    if not layers.training:
        return apply_pointwise(layers, rows)
    for module in layers:
        if isinstance(module, nn.BatchNorm1d) and module.affine and module.track_running_stats:
            rows, mean, var = _CountedBatchNorm.apply(rows, counts, module.weight, module.bias, module.eps)
            update_running_statistics(module, mean, var, int(counts.sum().round()))
        else:
            rows = module(rows)
    return rows


def segment_extremes(rows: torch.Tensor, distinct: DistinctPoints,
                     upward: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """(M, C) packed rows of ``distinct`` -> each frame's max per channel (n_frames, C) (the min in
    the channels where ``upward`` is False) and the row it was taken from (the first of equal ones,
    as ``max`` picks). One ``max`` over each bucket of frames padded with their own first row
    (``DistinctPoints.buckets``): 1.7x faster on CPU than scattering into the frames."""
    with torch.no_grad():
        sign = None if upward is None or bool(upward.all()) else torch.where(upward, 1.0, -1.0).to(rows.dtype)
        extremes = rows.new_empty(distinct.n_frames, rows.shape[1])
        selected = torch.empty(extremes.shape, dtype=torch.long, device=rows.device)
        for bucket in distinct.buckets:
            block = rows.index_select(0, bucket.rows.reshape(-1)).view(*bucket.rows.shape, -1)
            if sign is not None:  # the min as minus the max of minus: exact
                block.mul_(sign)
            values, slot = block.max(dim=1)
            extremes[bucket.frames] = values if sign is None else values * sign
            selected[bucket.frames] = torch.gather(bucket.rows, 1, slot)
    return extremes, selected


class _CountedPooledBatchNorm(torch.autograd.Function):
    """``_PooledBatchNorm`` on packed rows (``_CountedBatchNorm``): (M, C) pre-normalisation rows
    z of ``frame`` -> (n_frames, C) each frame's max of BatchNorm(z), the statistics over the
    unpacked points; the normalised rows are never written."""

    @staticmethod
    def forward(ctx, z, distinct, weight, bias, eps):  # noqa: ANN001, ANN205
        counts = distinct.counts
        mean, var = counted_statistics(z, counts)
        rstd = torch.rsqrt(var + eps)
        scale = weight * rstd
        extremes, selected = segment_extremes(z, distinct, scale >= 0)
        ctx.save_for_backward(z, counts, weight, mean, rstd, extremes, selected)
        ctx.mark_non_differentiable(mean, var)
        return (extremes - mean) * scale + bias, mean, var

    @staticmethod
    def backward(ctx, grad, _grad_mean, _grad_var):  # noqa: ANN001, ANN205
        z, counts, weight, mean, rstd, extremes, selected = ctx.saved_tensors
        grad_bias = grad.sum(0)
        grad_weight = (grad * (extremes - mean) * rstd).sum(0)
        grad_z = None
        if ctx.needs_input_grad[0]:
            scale = weight * rstd
            grad_z = counted_norm_gradient(z, counts, None, scale, mean, rstd, grad_bias, grad_weight)
            grad_z.scatter_add_(0, selected, grad * scale)
        return grad_z, None, grad_weight, grad_bias, None


def selected_rows(values: torch.Tensor, selected: torch.Tensor, n_rows: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The sparse (n_rows, C) matrix that holds ``values[f, c]`` (n_frames, C) at row
    ``selected[f, c]`` of column c, as its nonzero rows: (U, C) and their indices (U,), ascending.
    Each (row, channel) pair occurs once (a row is one frame's), so no sums are needed; the frames'
    maxima share rows (~17,700 of 65,536 at 512 frames x 128 channels)."""
    flat = selected.reshape(-1)
    touched = torch.zeros(n_rows, dtype=torch.bool, device=flat.device)
    touched[flat] = True
    hit = torch.nonzero(touched).squeeze(1)
    position = torch.cumsum(touched, 0).sub_(1)[flat].view(selected.shape)
    dense = values.new_zeros(len(hit), values.shape[1])
    dense[position, torch.arange(values.shape[1], device=flat.device)] = values
    return dense, hit


class _CountedPooledLinearNorm(torch.autograd.Function):
    """``_CountedPooledBatchNorm`` of ``F.linear(rows, W, b)`` with the Linear inside: (M, K) packed
    rows -> (n_frames, C) each frame's max of BatchNorm(rows W^T + b), without a pass over the
    (M, C) output beyond the max. z's statistics are the Linear's image of the rows' own:
    mean W m + b, variance diag(W Sigma W^T) with Sigma the rows' (K, K) count-weighted covariance
    (one GEMM over the centred rows; the quadratic form in float64). Backward: with the BatchNorm
    gradient dz_j = c_j (a + beta' * (W (r_j - m))) + S_j (S: the pooled gradient at each frame's
    selected rows; N the copies in all), dW = N (a m^T + beta' * (W Sigma)) + S^T R and
    dr_j = c_j (r_j - m) (W^T diag(beta') W) + c_j W^T a + W^T S_j: (K, K) GEMMs and gathers of the
    selected rows replace the (M, C) gradient and the Linear's two (M, C, K) GEMMs."""

    @staticmethod
    def forward(ctx, rows, distinct, weight, bias, norm_weight, norm_bias, eps):  # noqa: ANN001, ANN205
        counts = distinct.counts
        total = counts.sum()
        row_mean = (counts @ rows) / total
        centred_rows = rows - row_mean
        weighted = centred_rows * counts[:, None]
        covariance = (weighted.T @ centred_rows) / total
        var = ((weight.double() @ covariance.double()) * weight.double()).sum(1).to(rows.dtype)
        projected_mean = weight @ row_mean  # the mean of rows W^T, without the bias
        rstd = torch.rsqrt(var + eps)
        scale = norm_weight * rstd
        extremes, selected = segment_extremes(F.linear(rows, weight), distinct, scale >= 0)
        centred = extremes - projected_mean  # = the max of z minus z's mean
        ctx.save_for_backward(rows, counts, weighted, covariance, row_mean, weight, norm_weight, rstd, centred,
                              selected)  # fmt: skip
        mean = projected_mean + bias
        ctx.mark_non_differentiable(mean, var)
        return centred * scale + norm_bias, mean, var

    @staticmethod
    def backward(ctx, grad, _grad_mean, _grad_var):  # noqa: ANN001, ANN205
        rows, counts, weighted, covariance, row_mean, weight, norm_weight, rstd, centred, selected = ctx.saved_tensors
        total = counts.sum()
        grad_norm_bias = grad.sum(0)
        grad_norm_weight = (grad * centred * rstd).sum(0)
        scale = norm_weight * rstd
        slope = -scale * rstd * grad_norm_weight / total  # beta': dz_j's share of (z_j - mean)
        shift = -scale * grad_norm_bias / total  # a: dz_j's share per copy
        at_selected, hit = selected_rows(grad * scale, selected, len(rows))  # S on the rows it touches
        grad_rows = grad_weight = grad_bias = None
        if ctx.needs_input_grad[0]:
            grad_rows = weighted @ (weight.T @ (slope[:, None] * weight))
            grad_rows.addr_(counts, weight.T @ shift)
            grad_rows.index_add_(0, hit, at_selected @ weight)
        if ctx.needs_input_grad[2]:
            grad_weight = at_selected.T @ rows.index_select(0, hit)
            grad_weight += total * (torch.outer(shift, row_mean) + slope[:, None] * (weight @ covariance))
        if ctx.needs_input_grad[3]:
            grad_bias = total * shift + grad.mul(scale).sum(0)
        return grad_rows, None, grad_weight, grad_bias, grad_norm_weight, grad_norm_bias, None


# The PointNet's pooled layer on packed rows in training from the rows' covariance
# (``_CountedPooledLinearNorm``); False: the Linear's output and ``_CountedPooledBatchNorm`` (the
# same numbers up to rounding).
POOLED_FROM_COVARIANCE = True


def counted_pooled(layers: nn.Sequential, rows: torch.Tensor, distinct: DistinctPoints) -> torch.Tensor:
    """``pooled_pointwise`` on packed rows: (M, C_in) -> (n_frames, C_out), each frame's max."""
    linear_layer, norm = layers[0], layers[-1]
    batch_norm = isinstance(norm, nn.BatchNorm1d) and norm.affine and norm.track_running_stats
    if not (layers.training and len(layers) == 2 and isinstance(linear_layer, nn.Linear) and batch_norm):
        out = apply_pointwise(layers, rows)
        if torch.is_grad_enabled() and out.requires_grad:  # the gradient to the selected rows, as max gives it
            return torch.gather(out, 0, segment_extremes(out, distinct)[1])
        return segment_extremes(out, distinct)[0]
    if POOLED_FROM_COVARIANCE and linear_layer.bias is not None:
        pooled, mean, var = _CountedPooledLinearNorm.apply(rows, distinct, linear_layer.weight, linear_layer.bias,
                                                           norm.weight, norm.bias, norm.eps)  # fmt: skip
    else:
        z = F.linear(rows, linear_layer.weight, linear_layer.bias)
        pooled, mean, var = _CountedPooledBatchNorm.apply(z, distinct, norm.weight, norm.bias, norm.eps)
    update_running_statistics(norm, mean, var, int(distinct.counts.sum().round()))
    return pooled


def squeeze_conv_weights(state_dict: dict, prefix: str, *args) -> None:
    """Load-state-dict pre-hook: checkpoints from before the channels-last layers stored the
    per-point layers as Conv1d weights (out, in, 1); those are the same numbers as Linear's."""
    for key, value in list(state_dict.items()):
        if key.startswith(prefix) and key.endswith(".weight") and value.dim() == 3 and value.shape[-1] == 1:
            state_dict[key] = value[..., 0]


class TNet(nn.Module):
    """PointNet's learned k x k transform, initialised to the identity."""

    def __init__(self, k: int):
        super().__init__()
        self.k = k
        self.features = nn.Sequential(*pointwise(k, 64), *pointwise(64, 128), *pointwise(128, 512))
        self.head = mlp([512, 256, k * k])
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, P, k) -> (N, k, k)."""
        transform = self.head(max_pool(apply_pointwise(self.features, x))).view(-1, self.k, self.k)
        return transform + torch.eye(self.k, device=x.device, dtype=transform.dtype)

    def forward_distinct(self, rows: torch.Tensor, distinct: DistinctPoints) -> torch.Tensor:
        """``forward`` on packed (M, k) rows -> (n_frames, k, k)."""
        features = counted_pointwise(self.features, rows, distinct.counts)
        pooled = torch.gather(features, 0, segment_extremes(features, distinct)[1])
        transform = self.head(pooled).view(-1, self.k, self.k)
        return transform + torch.eye(self.k, device=rows.device, dtype=transform.dtype)


def transform_rows(rows: torch.Tensor, transforms: torch.Tensor, distinct: DistinctPoints) -> torch.Tensor:
    """Packed (M, k) rows, each right-multiplied by its frame's (k, k) of ``transforms``
    (n_frames, k, k): ``bmm(points, transform)`` on the packed rows (their frames are contiguous)."""
    lengths = torch.bincount(distinct.frame, minlength=distinct.n_frames).tolist()
    return torch.cat([chunk @ transform for chunk, transform in zip(rows.split(lengths), transforms, strict=True)])


# PointNets compute each frame's distinct points once (``PointNet.forward_distinct``; not where
# the points themselves need a gradient, which would reach one copy only); False: every point,
# as the paper's code (the same numbers).
PACK_DISTINCT = True
# Fewer points than this (one window of 32 x 256: streaming) run unpacked: the sorting and
# scattering cost about what packing saves there (the segmenter's window 10.6 vs 9.7 ms, 1 thread).
PACK_MIN_ROWS = 16_384


class PointNet(nn.Module):
    """Per-frame PointNet: (N, P, in_dim) points (xyz, then any per-point features) -> per-point
    features (N, P, C) and a global (N, F) one."""

    def __init__(self, point_dims: tuple[int, ...], feature_dim: int, input_transforms: bool = False,
                 in_dim: int = 3):  # fmt: skip
        super().__init__()
        self.input_transform = TNet(in_dim) if input_transforms else None
        self.feature_transform = TNet(point_dims[0]) if input_transforms else None
        dims = [in_dim, *point_dims]
        self.point_layers = nn.ModuleList(pointwise(a, b) for a, b in zip(dims[:-1], dims[1:], strict=True))
        self.global_layer = pointwise(dims[-1], feature_dim, activation=False)
        self.point_dim = dims[-1]
        self._register_load_state_dict_pre_hook(squeeze_conv_weights)

    def forward(self, points: torch.Tensor, packed: bool = False) -> tuple[torch.Tensor | PackedRows, torch.Tensor]:
        """-> per-point features (N, P, C) (``packed``: as ``PackedRows`` where the PointNet packs
        its points, which the caller unpacks where it needs them) and the pooled (N, F)."""
        if PACK_DISTINCT and not points.requires_grad and points.shape[0] * points.shape[1] >= PACK_MIN_ROWS:
            features, pooled = self.forward_distinct(points)
            return (features if packed else features.full()), pooled
        x = points
        if self.input_transform is not None:
            x = torch.bmm(x, self.input_transform(x))
        for index, layer in enumerate(self.point_layers):
            x = apply_pointwise(layer, x)
            if index == 0 and self.feature_transform is not None:
                x = torch.bmm(x, self.feature_transform(x))
        return x, pooled_pointwise(self.global_layer, x)

    def forward_distinct(self, points: torch.Tensor) -> tuple[PackedRows, torch.Tensor]:
        """``forward`` with each frame's per-point layers run once per distinct point
        (``distinct_points``): the same outputs up to rounding, batch statistics and gradients
        included (tested), in ~1/3 of the per-point work on the tiled frames of our splits."""
        n, p, c = points.shape
        distinct = distinct_points(points)
        rows = points.reshape(n * p, c).index_select(0, distinct.index)
        if self.input_transform is not None:
            rows = transform_rows(rows, self.input_transform.forward_distinct(rows, distinct), distinct)
        for index, layer in enumerate(self.point_layers):
            rows = counted_pointwise(layer, rows, distinct.counts)
            if index == 0 and self.feature_transform is not None:
                rows = transform_rows(rows, self.feature_transform.forward_distinct(rows, distinct), distinct)
        return PackedRows(rows, distinct, (n, p)), counted_pooled(self.global_layer, rows, distinct)


class FastAttention(nn.MultiheadAttention):
    """``nn.MultiheadAttention`` (batch_first, the same parameters, initialisation and numbers)
    with a forward that projects in the (N, L, E) layout and calls ``scaled_dot_product_attention``
    on views: PyTorch's own forward transposes to (L, N, E) and copies each projection, which made
    the NVP's cross-attention over 256 points 1.8x slower on CPU in training (``bench/train.py``).
    Masks and attention weights go to PyTorch's forward."""

    def forward(self, query, key, value, key_padding_mask=None, need_weights=True, attn_mask=None,
                average_attn_weights=True, is_causal=False):  # fmt: skip
        if need_weights or key_padding_mask is not None or attn_mask is not None or not self.batch_first \
                or not self._qkv_same_embed_dim or self.bias_k is not None or key is not value:  # fmt: skip
            return super().forward(query, key, value, key_padding_mask, need_weights, attn_mask,
                                   average_attn_weights, is_causal)  # fmt: skip
        embed, heads = self.embed_dim, self.num_heads
        weight, bias = self.in_proj_weight, self.in_proj_bias
        batch, n_query, n_key = query.shape[0], query.shape[1], key.shape[1]
        # unbind, not indexing, splits the packed projections: its backward stacks the gradients
        # where indexing's zero-fills the whole projection once per part (NVP cross-attention
        # forward + backward 256 -> 202 ms at 512 frames, docs/model.md)
        if query is key:  # self-attention: one packed projection
            q, k, v = F.linear(query, weight, bias).view(batch, n_query, 3, heads, -1).unbind(2)
            q, k, v = q.transpose(1, 2), k.transpose(1, 2), v.transpose(1, 2)
        else:
            q_bias, kv_bias = (None, None) if bias is None else (bias[:embed], bias[embed:])
            q = F.linear(query, weight[:embed], q_bias).view(batch, n_query, heads, -1).transpose(1, 2)
            k, v = F.linear(key, weight[embed:], kv_bias).view(batch, n_key, 2, heads, -1).unbind(2)
            k, v = k.transpose(1, 2), v.transpose(1, 2)
        attended = attend(q, k, v, self.dropout if self.training else 0.0, is_causal)
        return self.out_proj(attended.transpose(1, 2).reshape(batch, n_query, embed)), None

    def forward_distinct(self, query: torch.Tensor, key_rows: torch.Tensor, distinct: DistinctPoints) -> torch.Tensor:
        """Cross-attention of (N, Lq, E) queries, one set per frame, over that frame's keys given once
        per distinct point: ``key_rows`` (M, E) are the keys (and values) of ``distinct``'s rows.
        The same as ``forward(query, keys, keys)`` over every copy: a point's c copies are one key
        with log c added to its logits. Frames are batched by their distinct count
        (``DistinctPoints.buckets``, padding masked): a frame of 40 distinct points costs 64 keys.
        Returns (N, Lq, E)."""
        if self.dropout > 0.0 and self.training:
            raise ValueError("forward_distinct: attention dropout would drop one key for all its copies")
        embed, heads, n_query = self.embed_dim, self.num_heads, query.shape[1]
        weight, bias = self.in_proj_weight, self.in_proj_bias
        q_bias, kv_bias = (None, None) if bias is None else (bias[:embed], bias[embed:])
        q = F.linear(query, weight[:embed], q_bias)
        kv = F.linear(key_rows, weight[embed:], kv_bias)  # once per distinct point
        log_counts, buckets = distinct.counts.log(), distinct.buckets
        order = torch.cat([bucket.frames for bucket in buckets])
        # one gather each for all buckets: a gather's backward zero-fills its whole source
        kv_slots = kv.index_select(0, torch.cat([bucket.rows.reshape(-1) for bucket in buckets]))
        kv_slots = kv_slots.split([bucket.rows.numel() for bucket in buckets])
        q_slots = q.index_select(0, order).split([len(bucket.frames) for bucket in buckets])
        attended = []
        for bucket, kv_bucket, q_bucket in zip(buckets, kv_slots, q_slots, strict=True):
            n_group, width = bucket.rows.shape
            k, v = kv_bucket.view(n_group, width, 2, heads, -1).unbind(2)
            logit_bias = torch.where(bucket.valid, log_counts[bucket.rows], float("-inf"))[:, None, None, :]
            q_frames = q_bucket.view(n_group, n_query, heads, -1).transpose(1, 2)
            scores = (q_frames * q_frames.shape[-1] ** -0.5) @ k.permute(0, 2, 3, 1) + logit_bias
            out = torch.softmax(scores, dim=-1) @ v.transpose(1, 2)  # (G, H, Lq, E / H)
            attended.append(out.transpose(1, 2).reshape(n_group, n_query, embed))
        back = torch.empty_like(order)
        back[order] = torch.arange(len(order), device=order.device)
        return self.out_proj(torch.cat(attended).index_select(0, back))


# At most this many keys, attention runs as two matmuls and a softmax: on CPU, PyTorch's flash
# kernel tiles for long sequences and is 2-4x slower on the solver's 24 joints and 32 frames
# (forward + backward, measured in docs/model.md "Training speed"); the NVP's 256 points keep it.
SHORT_KEYS = 64


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, dropout_p: float = 0.0,
           is_causal: bool = False) -> torch.Tensor:  # fmt: skip
    """Scaled dot-product attention of (N, H, Lq, d) queries over (N, H, Lk, d) keys and values,
    by the faster kernel for the shape on this device (``SHORT_KEYS``)."""
    if k.shape[-2] > SHORT_KEYS or is_causal or q.device.type != "cpu":
        return F.scaled_dot_product_attention(q, k, v, dropout_p=dropout_p, is_causal=is_causal)
    weights = torch.softmax((q * q.shape[-1] ** -0.5) @ k.transpose(-1, -2), dim=-1)
    if dropout_p > 0.0:
        weights = F.dropout(weights, dropout_p)
    return weights @ v


def fast_attention(module: nn.Module) -> nn.Module:
    """Every ``nn.MultiheadAttention`` inside ``module`` becomes a ``FastAttention`` in place (the
    same object, parameters and state-dict keys); returns ``module``."""
    for child in module.modules():
        if type(child) is nn.MultiheadAttention:
            child.__class__ = FastAttention
    return module
