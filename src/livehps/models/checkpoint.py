"""Checkpoints: the model's file format, read and written in one place (capture, eval and the
trainer all load through here).

A checkpoint is a ``torch.save`` dict loadable with ``weights_only=True``: ``model`` (state dict),
``model_config``, ``architecture``, ``body_digest``/``body_path`` (the body model it was trained
with), ``code_version``, ``step``; training checkpoints add ``optimizer``, ``rng`` and
``train_config``. Files are written to a temporary name and renamed, with their SHA-256 in
``<file>.sha256`` beside them, checked on load.
"""

from __future__ import annotations

import hashlib
import io
import os
import subprocess
from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

import livehps
from livehps.body import BodyModel
from livehps.config import CONFIG_ROOT, from_dict, load_config, named_yaml
from livehps.models.registry import build_model, config_class


def model_config(name_or_path: str, overrides: dict | None = None, architecture: str = "livehps++"):
    """A model config by name (``configs/model/<name>.yaml``) or path, as ``architecture``'s dataclass."""
    path = named_yaml(CONFIG_ROOT / "model", name_or_path, "model config")
    return load_config(config_class(architecture), path, overrides)


def code_version() -> str:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent, timeout=5).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{livehps.__version__}+{commit}" if commit else livehps.__version__


def unwrap(model: nn.Module) -> nn.Module:
    """The model inside a ``DistributedDataParallel`` wrapper (the model itself otherwise)."""
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def digest_path(path: Path) -> Path:
    """``<checkpoint>.sha256``: the SHA-256 digests a checkpoint file may have (one per line)."""
    return path.with_name(path.name + ".sha256")


def previous_path(path: Path) -> Path:
    """``checkpoint.prev.pt``: the checkpoint before the last one (offered when that is corrupt)."""
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _replace_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_atomic(path: Path, state: dict, keep_previous: bool = False) -> None:
    """``torch.save`` to a temporary name, then rename; the digest file lists the new file's and
    the current file's SHA-256 while the rename happens, so a kill at any instant leaves a file
    whose digest is listed. ``keep_previous``: the current file becomes ``previous_path`` (a hard link)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(state, tmp)
    new = _sha256(tmp)
    old = _sha256(path) if path.exists() else None
    _replace_text(digest_path(path), "\n".join([new] + ([old] if old else [])) + "\n")
    if keep_previous and old:
        previous = previous_path(path)
        link = previous.with_name(f".{previous.name}.tmp")
        link.unlink(missing_ok=True)
        os.link(path, link)
        os.replace(link, previous)
        _replace_text(digest_path(previous), old + "\n")
    os.replace(tmp, path)
    _replace_text(digest_path(path), new + "\n")


def save_model(path: Path, model: nn.Module, architecture: str, body: BodyModel, extra: dict | None = None,
               dtype: torch.dtype | None = None) -> Path:  # fmt: skip
    """A weights-only checkpoint (no optimiser, no guidance network: inference needs neither);
    ``dtype`` stores floating weights as e.g. bfloat16 (loaded back as float32)."""
    core = unwrap(model)
    weights = {k: v for k, v in core.state_dict().items() if not k.startswith("guidance.")}
    if dtype is not None:
        weights = {k: v.to(dtype) if v.is_floating_point() else v for k, v in weights.items()}
    state = {"model": weights, "model_config": asdict(core.config), "architecture": architecture,
             "body_digest": body.digest, "body_path": body.data_path, "code_version": code_version(),
             "step": 0, **(extra or {})}  # fmt: skip
    write_atomic(path, state)
    return path


class CheckpointError(ValueError):
    pass


CHECKPOINT_KEYS = ("model", "model_config", "architecture", "body_digest", "body_path")


def read_checkpoint(path: str | os.PathLike, keys: tuple[str, ...]) -> dict:
    """Read a checkpoint safely (``weights_only``; its SHA-256 checked where one was written);
    refuse one that is truncated, corrupt or lacks one of ``keys``."""
    path = Path(path)
    previous = previous_path(path)
    offer = f"; the previous checkpoint {previous} (step {_step_of(previous)}) is kept" if previous.exists() else ""
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    raw = path.read_bytes()
    if digest_path(path).exists() and hashlib.sha256(raw).hexdigest() not in digest_path(path).read_text().split():
        raise CheckpointError(f"{path}: corrupt (its SHA-256 is not the one in {digest_path(path).name}){offer}")
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as error:  # truncated zip, bad pickle opcodes, refused globals
        reason = str(error).splitlines()[0] if str(error) else "empty or truncated"
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(error).__name__}: {reason}){offer}") from None
    missing = [key for key in keys if not isinstance(state, dict) or key not in state]
    if missing:
        raise CheckpointError(f"{path}: not a livehps checkpoint (missing {missing}){offer}")
    return state


def load_checkpoint(path: str | os.PathLike, body: BodyModel | None = None) -> dict:
    """``read_checkpoint`` of a model checkpoint; refuse one made for another body model."""
    state = read_checkpoint(path, CHECKPOINT_KEYS)
    body = body or BodyModel()
    if state["body_digest"] != body.digest:
        raise CheckpointError(f"{path}: made for body model {state['body_digest']} ({state['body_path']}), "
                              f"but the body model in use is {body.digest} ({body.data_path}); "
                              "pass the same --body-model it was trained with")  # fmt: skip
    return state


def float_weights(state: dict) -> dict[str, torch.Tensor]:
    """A checkpoint's weights with floating tensors as float32 (shipped files may store bf16)."""
    return {k: v.float() if v.is_floating_point() else v for k, v in state["model"].items()}


def model_from_checkpoint(path: str | os.PathLike, body: BodyModel | None = None) -> nn.Module:
    """The trained network of a checkpoint, in eval mode."""
    body = body or BodyModel()
    state = load_checkpoint(path, body)
    model_cfg = from_dict(config_class(state["architecture"]), state["model_config"])
    weights = float_weights(state)
    if hasattr(model_cfg, "use_guidance") and not any(k.startswith("guidance.") for k in weights):
        model_cfg.use_guidance = False  # a slim (inference) checkpoint
    model = build_model(state["architecture"], model_cfg, body=body)
    try:
        model.load_state_dict(weights)
    except RuntimeError as error:  # missing/unexpected keys, wrong shapes
        lines = [line.strip() for line in str(error).splitlines() if line.strip()]
        raise CheckpointError(
            f"{path}: weights do not fit a {state['architecture']} model ({lines[-1][:300]})"
        ) from None
    return model.eval()


def _step_of(path: Path) -> str:
    try:
        return str(int(torch.load(path, map_location="cpu", weights_only=True)["step"]))
    except Exception:  # an unreadable previous checkpoint: say so rather than fail here
        return "unreadable"
