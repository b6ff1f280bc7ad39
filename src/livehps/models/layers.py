"""Building blocks: MLPs, PointNet, sinusoidal positional encoding."""

from __future__ import annotations

import math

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
    with torch.no_grad():
        norm.num_batches_tracked.add_(1)
        momentum = norm.momentum if norm.momentum is not None else 1.0 / float(norm.num_batches_tracked)
        n = len(rows)
        norm.running_mean.lerp_(mean, momentum)
        norm.running_var.lerp_(var * (n / max(n - 1, 1)), momentum)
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

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = points
        if self.input_transform is not None:
            x = torch.bmm(x, self.input_transform(x))
        for index, layer in enumerate(self.point_layers):
            x = apply_pointwise(layer, x)
            if index == 0 and self.feature_transform is not None:
                x = torch.bmm(x, self.feature_transform(x))
        return x, pooled_pointwise(self.global_layer, x)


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
        if query is key:  # self-attention: one packed projection
            qkv = F.linear(query, weight, bias).view(batch, n_query, 3, heads, -1).permute(2, 0, 3, 1, 4)
            q, k, v = qkv[0], qkv[1], qkv[2]
        else:
            q_bias, kv_bias = (None, None) if bias is None else (bias[:embed], bias[embed:])
            q = F.linear(query, weight[:embed], q_bias).view(batch, n_query, heads, -1).transpose(1, 2)
            kv = F.linear(key, weight[embed:], kv_bias).view(batch, n_key, 2, heads, -1).permute(2, 0, 3, 1, 4)
            k, v = kv[0], kv[1]
        attended = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0,
                                                  is_causal=is_causal)  # fmt: skip
        return self.out_proj(attended.transpose(1, 2).reshape(batch, n_query, embed)), None


def fast_attention(module: nn.Module) -> nn.Module:
    """Every ``nn.MultiheadAttention`` inside ``module`` becomes a ``FastAttention`` in place (the
    same object, parameters and state-dict keys); returns ``module``."""
    for child in module.modules():
        if type(child) is nn.MultiheadAttention:
            child.__class__ = FastAttention
    return module
