"""Configs are data: nested dataclasses read from YAML, with unknown keys refused."""

from __future__ import annotations

import dataclasses
import os
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")
CONFIG_ROOT = Path(__file__).resolve().parent / "configs"


def named_yaml(folder: Path, name_or_path: str | os.PathLike, what: str) -> Path:
    """The one name-to-file lookup: a bare name is ``folder/<name>.yaml`` (a shipped config, model,
    schedule or sensor), anything with a suffix is a path; an unknown name lists the shipped ones."""
    path = Path(name_or_path)
    if not path.suffix:
        path = folder / f"{name_or_path}.yaml"
    if not path.exists():
        shipped = sorted(p.stem for p in folder.glob("*.yaml"))
        raise ValueError(f"{name_or_path}: no such {what} (shipped: {shipped}, or a YAML path)")
    return path


def from_dict(cls: type[T], data: dict[str, Any], where: str = "config") -> T:
    """Build dataclass ``cls`` from ``data``; nested dataclasses recurse; unknown keys raise."""
    hints = typing.get_type_hints(cls)
    names = {field.name for field in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(names)}")
    values = {}
    for key, value in data.items():
        kind = hints[key]
        if dataclasses.is_dataclass(kind) and isinstance(value, dict):
            value = from_dict(kind, value, f"{where}.{key}")
        elif typing.get_origin(kind) is list and isinstance(value, list):
            (item,) = typing.get_args(kind) or (None,)
            if dataclasses.is_dataclass(item):
                value = [from_dict(item, v, f"{where}.{key}[{i}]") for i, v in enumerate(value)]
        elif typing.get_origin(kind) is tuple and isinstance(value, list):
            value = tuple(value)
        values[key] = value
    return cls(**values)


def load_config(cls: type[T], path: str | os.PathLike, overrides: dict[str, Any] | None = None) -> T:
    """Read a YAML file into ``cls``; ``overrides`` are merged on top (one level deep per section)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text()) or {}
    for key, value in (overrides or {}).items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return from_dict(cls, data, str(path))


def to_dict(config: Any) -> dict[str, Any]:
    return dataclasses.asdict(config)
