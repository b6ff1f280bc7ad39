"""Models built by name (as torchvision/timm): ``build_model("livehps++", config)``."""

from __future__ import annotations

from collections.abc import Callable

from torch import nn

_REGISTRY: dict[str, Callable[..., nn.Module]] = {}


def register(name: str) -> Callable:
    """Decorator: register a model class or factory under ``name``."""

    def wrap(factory: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
        if name in _REGISTRY:
            raise ValueError(f"model {name!r} registered twice")
        _REGISTRY[name] = factory
        return factory

    return wrap


def _load_all() -> None:
    import livehps.models.livehps_pp  # noqa: F401  (registers itself)


def available_models() -> list[str]:
    _load_all()
    return sorted(_REGISTRY)


def build_model(name: str, config, **kwargs) -> nn.Module:
    _load_all()
    if name not in _REGISTRY:
        raise ValueError(f"unknown model {name!r}; available: {sorted(_REGISTRY)}")
    return _REGISTRY[name](config, **kwargs)
