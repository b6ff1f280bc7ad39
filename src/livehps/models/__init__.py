"""Networks built by name from a registry (LiveHPS++ and, later, the baselines)."""

from livehps.models.registry import available_models, build_model, register

__all__ = ["available_models", "build_model", "register"]
