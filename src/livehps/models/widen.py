"""Widen a trained body tracker without changing what it computes (Net2WiderNet, Chen et al. 2016).

A layer grows from n to m units by copying units: new unit j repeats old unit ``source[j]`` (its
incoming weights, bias and BatchNorm statistics), and every layer that reads it takes the old
column times a share; the shares of one old unit's copies sum to 1, so each consumer's sum is
unchanged. The shares are random (not 1/k), so the copies get different gradients and part from
each other once training goes on. Widens the per-point layers (``point_dims``), the max-pooled
frame feature (``global_dim``: a copied unit's max is the same max), the GRU (``tracker_hidden``)
and the joints decoder (``decoder_dims``) of ``tracker`` (and ``guidance``); the rest of the
network is copied as it is.
"""

from __future__ import annotations

import torch

from livehps.models.config import ModelConfig

State = dict[str, torch.Tensor]
WIDENABLE = ("point_dims", "global_dim", "tracker_hidden", "decoder_dims")


def _copies(n_old: int, n_new: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(source (n_new,) old index of each new unit, share (n_new,) of its old unit's outgoing weight)."""
    if n_new < n_old:
        raise ValueError(f"cannot narrow a layer from {n_old} to {n_new} units")
    source = torch.cat([torch.arange(n_old), torch.randint(n_old, (n_new - n_old,), generator=generator)])
    raw = 0.25 + 0.5 * torch.rand(n_new, generator=generator, dtype=torch.float64)
    total = torch.zeros(n_old, dtype=torch.float64).index_add_(0, source, raw)
    return source, (raw / total[source]).float()


def _rows(state: State, keys: list[str], source: torch.Tensor) -> None:
    for key in keys:
        state[key] = state[key][source].clone()


def _columns(state: State, key: str, start: int, n_old: int, source: torch.Tensor, share: torch.Tensor) -> None:
    """Replace columns [start, start + n_old) of ``state[key]`` by their widened copies."""
    weight = state[key]
    block = weight[:, start : start + n_old][:, source] * share
    state[key] = torch.cat([weight[:, :start], block, weight[:, start + n_old :]], dim=1)


def _pointwise_keys(prefix: str) -> list[str]:
    return [f"{prefix}.0.weight", f"{prefix}.0.bias", f"{prefix}.1.weight", f"{prefix}.1.bias",
            f"{prefix}.1.running_mean", f"{prefix}.1.running_var"]  # fmt: skip


def widen_tracker(state: State, prefix: str, old: ModelConfig, new: ModelConfig, generator: torch.Generator,
                  point_consumer: str | None = None) -> None:  # fmt: skip
    """Widen the ``BodyTracker`` weights under ``prefix`` in ``state`` (in place) from ``old``'s
    sizes to ``new``'s; ``point_consumer``: the key of a Linear reading [xyz (3), point feature]."""
    old_points, new_points = tuple(old.point_dims), tuple(new.point_dims)
    if len(old_points) != len(new_points):
        raise ValueError(f"point_dims {old_points} -> {new_points}: only widths can change, not the depth")
    for index, (n_old, n_new) in enumerate(zip(old_points, new_points, strict=True)):
        source, share = _copies(n_old, n_new, generator)
        _rows(state, _pointwise_keys(f"{prefix}.points.point_layers.{index}"), source)
        last = index == len(old_points) - 1
        consumer = f"{prefix}.points." + ("global_layer.0.weight" if last else f"point_layers.{index + 1}.0.weight")
        _columns(state, consumer, 0, n_old, source, share)
        if last and point_consumer is not None:
            _columns(state, point_consumer, 3, n_old, source, share)
    n_old, n_new = old.pooled_dim, new.pooled_dim
    if n_new != n_old:
        source, share = _copies(n_old, n_new, generator)
        _rows(state, _pointwise_keys(f"{prefix}.points.global_layer"), source)
        for suffix in ("l0", "l0_reverse"):
            _columns(state, f"{prefix}.gru.weight_ih_{suffix}", 0, n_old, source, share)
    n_old, n_new = old.gru_units, new.gru_units
    if n_new != n_old:
        if f"{prefix}.fusion.0.weight" not in state:
            raise ValueError("the GRU can only widen where the trajectory fusion reads it")
        for direction, suffix in enumerate(("l0", "l0_reverse")):
            source, share = _copies(n_old, n_new, generator)
            gates = torch.cat([source + gate * n_old for gate in range(3)])  # r, z, n row blocks
            gru_keys = [f"{prefix}.gru.{name}_{suffix}" for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            _rows(state, gru_keys, gates)
            _columns(state, f"{prefix}.gru.weight_hh_{suffix}", 0, n_old, source, share)
            # fusion reads [forward (n), backward (n), trajectory]; the forward block is widened first
            _columns(state, f"{prefix}.fusion.0.weight", direction * n_new, n_old, source, share)
    old_decoder, new_decoder = old.joint_decoder_dims, new.joint_decoder_dims
    if len(old_decoder) != len(new_decoder):
        raise ValueError(f"decoder_dims {old_decoder} -> {new_decoder}: only widths can change, not the depth")
    for index, (n_old, n_new) in enumerate(zip(old_decoder, new_decoder, strict=True)):
        source, share = _copies(n_old, n_new, generator)
        _rows(state, [f"{prefix}.joints.{2 * index}.weight", f"{prefix}.joints.{2 * index}.bias"], source)
        _columns(state, f"{prefix}.joints.{2 * index + 2}.weight", 0, n_old, source, share)


def widened_state(state: State, old: ModelConfig, new: ModelConfig, seed: int = 0) -> State:
    """The weights of a network of ``old``'s config as a network of ``new``'s that computes the same
    (up to float rounding): only ``WIDENABLE`` sizes may differ, and only grow."""
    old_values, new_values = vars(old), vars(new)
    ignored = {*WIDENABLE, "use_guidance", "name"}
    differ = sorted(k for k in old_values if k not in ignored and old_values[k] != new_values[k])
    if differ:
        raise ValueError(f"only {list(WIDENABLE)} can be widened; the configs also differ in {differ}")
    if old.pooled_dim != new.pooled_dim and "imu.0.weight" in state:
        raise ValueError("global_dim cannot widen where an IMU branch adds to the pooled feature (LIP)")
    generator = torch.Generator().manual_seed(seed)
    widened = dict(state)
    for prefix in ("tracker", "guidance"):
        if f"{prefix}.joints.0.weight" in widened:
            consumer = "velocity.key.weight" if prefix == "tracker" and "velocity.key.weight" in widened else None
            widen_tracker(widened, prefix, old, new, generator, consumer)
    return widened
