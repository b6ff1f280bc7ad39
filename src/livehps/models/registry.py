"""Models built by name (as torchvision/timm): ``build_model("livehps++", config)``.

A leaf module: model files import ``register`` from here, and ``livehps.models`` imports every
model file, so importing anything under ``livehps.models`` fills the registry (no import cycle)."""

from __future__ import annotations

from collections.abc import Callable

from torch import nn

_REGISTRY: dict[str, Callable[..., nn.Module]] = {}
_CONFIGS: dict[str, type] = {}


def register(name: str, config: type | None = None) -> Callable:
    """Decorator: register a model class or factory under ``name`` with its config dataclass
    (default: ``ModelConfig``, LiveHPS++'s)."""

    def wrap(factory: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
        if name in _REGISTRY:
            raise ValueError(f"model {name!r} registered twice")
        from livehps.models.config import ModelConfig

        _REGISTRY[name] = factory
        _CONFIGS[name] = config or ModelConfig
        return factory

    return wrap


def config_class(name: str) -> type:
    """The config dataclass of the registered model ``name``."""
    if name not in _CONFIGS:
        raise ValueError(f"unknown model {name!r}; available: {sorted(_REGISTRY)}")
    return _CONFIGS[name]


def available_models() -> list[str]:
    return sorted(_REGISTRY)


def build_model(name: str, config, **kwargs) -> nn.Module:
    if name not in _REGISTRY:
        raise ValueError(f"unknown model {name!r}; available: {sorted(_REGISTRY)}")
    return _REGISTRY[name](config, **kwargs)


def declared_modules() -> set[str]:
    """Every module name a registered model declares trainable (``BodyModelHead.trainable``)."""
    return {name for factory in _REGISTRY.values() for name in getattr(factory, "trainable", ())}
