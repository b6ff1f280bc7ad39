"""Widen a trained body tracker without changing what it computes (Net2WiderNet, Chen et al. 2016).

A layer grows from n to m units by copying units: new unit j repeats old unit ``source[j]`` (its
incoming weights, bias and BatchNorm statistics), and every layer that reads it takes the old
column times a share; the shares of one old unit's copies sum to 1, so each consumer's sum is
unchanged. The shares are random (not 1/k), so under SGD the copies get different gradients and
part from each other. Under Adam they barely do: Adam's step does not scale with the gradient, so a
copy and its source, whose gradients differ only by the share, take nearly the same steps (the
pooled feature's 128 new units of part 11's first run were 1 % of a unit's norm from their sources
after 200 steps, distinct units 112 %): the copies add parameters, not capacity.

``fresh=True`` widens without copies, still computing the same: the new units' incoming weights
and biases are drawn at random (normal, each tensor's own spread), their outgoing weights are zero
and the old units keep theirs; a new unit's outgoing weights get gradients from the first step and
its incoming ones from the second, each unit from its own random start. ``refresh_duplicates``
does the same for units that an earlier copy widening left duplicated.

Widens the per-point layers (``point_dims``), the max-pooled frame feature (``global_dim``: a
copied unit's max is the same max; a fresh unit's is read by zero weights), the GRU
(``tracker_hidden``) and the joints decoder (``decoder_dims``) of ``tracker`` (and ``guidance``);
the rest of the network is copied as it is.
"""

from __future__ import annotations

import torch

from livehps.models.config import ModelConfig

State = dict[str, torch.Tensor]
WIDENABLE = ("point_dims", "global_dim", "tracker_hidden", "decoder_dims")


class _Growth:
    """How one widening draws its new units: copies (Net2WiderNet) or fresh units (``fresh``)."""

    def __init__(self, generator: torch.Generator, fresh: bool):
        self.generator, self.fresh = generator, fresh

    def copies(self, n_old: int, n_new: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(source (n_new,) old index of each new unit, share (n_new,) of its old unit's outgoing
        weight: the copies' shares sum to 1; fresh: 1 for old units, 0 for new ones)."""
        if n_new < n_old:
            raise ValueError(f"cannot narrow a layer from {n_old} to {n_new} units")
        source = torch.cat([torch.arange(n_old), torch.randint(n_old, (n_new - n_old,), generator=self.generator)])
        if self.fresh:
            return source, (torch.arange(n_new) < n_old).float()
        raw = 0.25 + 0.5 * torch.rand(n_new, generator=self.generator, dtype=torch.float64)
        total = torch.zeros(n_old, dtype=torch.float64).index_add_(0, source, raw)
        return source, (raw / total[source]).float()

    def rows(self, state: State, keys: list[str], source: torch.Tensor, incoming: tuple[str, ...] = (),
             new: torch.Tensor | None = None) -> None:  # fmt: skip
        """Widen the units' rows of ``keys``; fresh: the ``new`` rows (default: those past the old
        units, which come first) of the ``incoming`` keys (the weights and biases that feed the
        units) redrawn, normal with the old rows' spread."""
        new = (source != torch.arange(len(source))) if new is None else new
        for key in keys:
            rows = state[key][source].clone()
            if self.fresh and key in incoming and new.any():
                spread = float(rows[~new].std()) if int((~new).sum()) > 1 else 1.0
                drawn = torch.randn(rows[new].shape, generator=self.generator, dtype=torch.float64)
                rows[new] = (drawn * spread).to(rows.dtype)
            state[key] = rows


def _columns(state: State, key: str, start: int, n_old: int, source: torch.Tensor, share: torch.Tensor) -> None:
    """Replace columns [start, start + n_old) of ``state[key]`` by their widened copies."""
    weight = state[key]
    block = weight[:, start : start + n_old][:, source] * share
    state[key] = torch.cat([weight[:, :start], block, weight[:, start + n_old :]], dim=1)


def _pointwise_keys(prefix: str) -> list[str]:
    return [f"{prefix}.0.weight", f"{prefix}.0.bias", f"{prefix}.1.weight", f"{prefix}.1.bias",
            f"{prefix}.1.running_mean", f"{prefix}.1.running_var"]  # fmt: skip


def widen_tracker(state: State, prefix: str, old: ModelConfig, new: ModelConfig, growth: _Growth,
                  point_consumer: str | None = None) -> None:  # fmt: skip
    """Widen the ``BodyTracker`` weights under ``prefix`` in ``state`` (in place) from ``old``'s
    sizes to ``new``'s; ``point_consumer``: the key of a Linear reading [xyz (3), point feature]."""
    old_points, new_points = tuple(old.point_dims), tuple(new.point_dims)
    if len(old_points) != len(new_points):
        raise ValueError(f"point_dims {old_points} -> {new_points}: only widths can change, not the depth")
    for index, (n_old, n_new) in enumerate(zip(old_points, new_points, strict=True)):
        source, share = growth.copies(n_old, n_new)
        layer = f"{prefix}.points.point_layers.{index}"
        growth.rows(state, _pointwise_keys(layer), source, (f"{layer}.0.weight", f"{layer}.0.bias"))
        last = index == len(old_points) - 1
        consumer = f"{prefix}.points." + ("global_layer.0.weight" if last else f"point_layers.{index + 1}.0.weight")
        _columns(state, consumer, 0, n_old, source, share)
        if last and point_consumer is not None:
            _columns(state, point_consumer, 3, n_old, source, share)
    n_old, n_new = old.pooled_dim, new.pooled_dim
    if n_new != n_old:
        source, share = growth.copies(n_old, n_new)
        layer = f"{prefix}.points.global_layer"
        growth.rows(state, _pointwise_keys(layer), source, (f"{layer}.0.weight", f"{layer}.0.bias"))
        for suffix in ("l0", "l0_reverse"):
            _columns(state, f"{prefix}.gru.weight_ih_{suffix}", 0, n_old, source, share)
    n_old, n_new = old.gru_units, new.gru_units
    if n_new != n_old:
        if f"{prefix}.fusion.0.weight" not in state:
            raise ValueError("the GRU can only widen where the trajectory fusion reads it")
        for direction, suffix in enumerate(("l0", "l0_reverse")):
            source, share = growth.copies(n_old, n_new)
            gates = torch.cat([source + gate * n_old for gate in range(3)])  # r, z, n row blocks
            gru_keys = [f"{prefix}.gru.{name}_{suffix}" for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            growth.rows(state, gru_keys, gates, tuple(gru_keys), torch.cat([torch.arange(n_new) >= n_old] * 3))
            _columns(state, f"{prefix}.gru.weight_hh_{suffix}", 0, n_old, source, share)
            # fusion reads [forward (n), backward (n), trajectory]; the forward block is widened first
            _columns(state, f"{prefix}.fusion.0.weight", direction * n_new, n_old, source, share)
    old_decoder, new_decoder = old.joint_decoder_dims, new.joint_decoder_dims
    if len(old_decoder) != len(new_decoder):
        raise ValueError(f"decoder_dims {old_decoder} -> {new_decoder}: only widths can change, not the depth")
    for index, (n_old, n_new) in enumerate(zip(old_decoder, new_decoder, strict=True)):
        source, share = growth.copies(n_old, n_new)
        layer = [f"{prefix}.joints.{2 * index}.weight", f"{prefix}.joints.{2 * index}.bias"]
        growth.rows(state, layer, source, tuple(layer))
        _columns(state, f"{prefix}.joints.{2 * index + 2}.weight", 0, n_old, source, share)


def widened_state(state: State, old: ModelConfig, new: ModelConfig, seed: int = 0, fresh: bool = False) -> State:
    """The weights of a network of ``old``'s config as a network of ``new``'s that computes the same
    (up to float rounding): only ``WIDENABLE`` sizes may differ, and only grow; ``fresh``: new
    units drawn at random with zero outgoing weights instead of copies (the module docstring)."""
    old_values, new_values = vars(old), vars(new)
    ignored = {*WIDENABLE, "use_guidance", "name"}
    differ = sorted(k for k in old_values if k not in ignored and old_values[k] != new_values[k])
    if differ:
        raise ValueError(f"only {list(WIDENABLE)} can be widened; the configs also differ in {differ}")
    if old.pooled_dim != new.pooled_dim and "imu.0.weight" in state:
        raise ValueError("global_dim cannot widen where an IMU branch adds to the pooled feature (LIP)")
    growth = _Growth(torch.Generator().manual_seed(seed), fresh)
    widened = dict(state)
    for prefix in ("tracker", "guidance"):
        if f"{prefix}.joints.0.weight" in widened:
            consumer = "velocity.key.weight" if prefix == "tracker" and "velocity.key.weight" in widened else None
            widen_tracker(widened, prefix, old, new, growth, consumer)
    return widened


def _unit_rows(state: State, layer: dict) -> torch.Tensor:
    """(n units, d) what each unit of ``layer`` computes from its inputs: a Linear + BatchNorm
    unit's effective affine map (eval mode), a GRU unit's rows of its three gates, a Linear's rows."""
    if layer["kind"] == "gru":
        n, suffix = layer["units"], layer["suffix"]
        parts = [state[f"{layer['prefix']}.gru.{name}_{suffix}"] for name in ("weight_ih", "weight_hh")]
        parts += [state[f"{layer['prefix']}.gru.{name}_{suffix}"][:, None] for name in ("bias_ih", "bias_hh")]
        rows = torch.cat(parts, dim=1)  # (3n, d): r, z, n gate blocks
        return torch.cat([rows[gate * n : (gate + 1) * n] for gate in range(3)], dim=1)
    key = layer["linear"]
    weight, bias = state[f"{key}.weight"], state[f"{key}.bias"]
    if layer.get("norm"):
        norm = layer["norm"]
        scale = state[f"{norm}.weight"] / torch.sqrt(state[f"{norm}.running_var"] + 1e-5)
        weight, bias = weight * scale[:, None], (bias - state[f"{norm}.running_mean"]) * scale + state[f"{norm}.bias"]
    return torch.cat([weight, bias[:, None]], dim=1)


def _tracker_layers(state: State, prefix: str, config: ModelConfig, point_consumer: str | None) -> list[dict]:
    """The widenable layers of ``prefix``'s tracker: where a unit's incoming weights are (``_unit_rows``)
    and its consumers (key, column of the layer's first unit)."""
    points = f"{prefix}.points"
    layers = []
    for index in range(len(config.point_dims)):
        last = index == len(config.point_dims) - 1
        consumers = [(f"{points}.global_layer.0.weight" if last else f"{points}.point_layers.{index + 1}.0.weight", 0)]
        if last and point_consumer is not None:
            consumers.append((point_consumer, 3))
        layer = f"{points}.point_layers.{index}"
        layers.append({"kind": "linear", "linear": f"{layer}.0", "norm": f"{layer}.1", "consumers": consumers})
    gru = [(f"{prefix}.gru.weight_ih_{suffix}", 0) for suffix in ("l0", "l0_reverse")]
    layers.append({"kind": "linear", "linear": f"{points}.global_layer.0", "norm": f"{points}.global_layer.1",
                   "consumers": gru})  # fmt: skip
    n = config.gru_units
    if f"{prefix}.fusion.0.weight" in state:
        for direction, suffix in enumerate(("l0", "l0_reverse")):
            consumers = [(f"{prefix}.gru.weight_hh_{suffix}", 0), (f"{prefix}.fusion.0.weight", direction * n)]
            layers.append({"kind": "gru", "prefix": prefix, "suffix": suffix, "units": n, "consumers": consumers})
    for index in range(len(config.joint_decoder_dims)):
        layers.append({"kind": "linear", "linear": f"{prefix}.joints.{2 * index}",
                       "consumers": [(f"{prefix}.joints.{2 * index + 2}.weight", 0)]})  # fmt: skip
    return layers


def duplicate_units(rows: torch.Tensor, threshold: float) -> dict[int, int]:
    """Unit -> the earlier unit it duplicates: ``rows`` (n, d) within ``threshold`` x the mean row
    norm of it (greedy, in index order: a duplicate's representative is never a duplicate)."""
    scale = float(rows.norm(dim=1).mean())
    distance = torch.cdist(rows.double(), rows.double()) / max(scale, 1e-12)
    kept: list[int] = []
    duplicates: dict[int, int] = {}
    for unit in range(len(rows)):
        near = [k for k in kept if distance[unit, k] < threshold]
        if near:
            duplicates[unit] = min(near, key=lambda k: float(distance[unit, k]))
        else:
            kept.append(unit)
    return duplicates


def refresh_duplicates(state: State, config: ModelConfig, threshold: float = 0.1, seed: int = 0) -> dict[str, int]:
    """Units of the tracker (and guidance) that duplicate an earlier unit of their layer (copies of a
    Net2WiderNet widening that Adam never parted, ``duplicate_units``) redrawn as fresh units: their
    outgoing weights are added to their representative's (what the pair computed, the
    representative now computes alone: exact for exact copies) and set to zero, their incoming
    weights drawn at random. Changes ``state`` in place; returns the number redrawn per layer."""
    growth = _Growth(torch.Generator().manual_seed(seed), fresh=True)
    refreshed = {}
    for prefix in ("tracker", "guidance"):
        if f"{prefix}.joints.0.weight" not in state:
            continue
        consumer = "velocity.key.weight" if prefix == "tracker" and "velocity.key.weight" in state else None
        for layer in _tracker_layers(state, prefix, config, consumer):
            rows = _unit_rows(state, layer)
            units, duplicates = len(rows), duplicate_units(rows, threshold)
            name = layer.get("linear") or f"{prefix}.gru_{layer['suffix']}"
            refreshed[name] = len(duplicates)
            if not duplicates:
                continue
            for key, start in layer["consumers"]:
                weight = state[key].clone()
                for unit, representative in duplicates.items():
                    weight[:, start + representative] += weight[:, start + unit]
                    weight[:, start + unit] = 0.0
                state[key] = weight
            new = torch.zeros(units, dtype=torch.bool)
            new[list(duplicates)] = True
            if layer["kind"] == "gru":
                keys = [
                    f"{prefix}.gru.{kind}_{layer['suffix']}"
                    for kind in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")
                ]
                growth.rows(state, keys, torch.arange(3 * units), tuple(keys), torch.cat([new] * 3))
            else:
                keys = [f"{layer['linear']}.weight", f"{layer['linear']}.bias"]
                growth.rows(state, keys, torch.arange(units), tuple(keys), new)
    return refreshed
