"""Networks built by name from a registry: LiveHPS++ and the baselines (LiveHPS, LiDARCap)."""

from livehps.models import baselines, livehps_pp  # noqa: F401  (each model file registers its models)
from livehps.models.registry import available_models, build_model, config_class, register

__all__ = ["available_models", "build_model", "config_class", "register"]
