"""Summary figures of a body model."""

from __future__ import annotations

import torch

from livehps.body.model import BodyModel


def height_range(body: BodyModel, sigma: float = 3.0) -> tuple[float, float, float]:
    """(min, at zero, max) standing height in metres over each beta at +-sigma (others zero)."""
    settings = torch.zeros(1 + 2 * body.n_betas, body.n_betas, dtype=body.v_template.dtype)
    for k in range(body.n_betas):
        settings[1 + 2 * k, k] = sigma
        settings[2 + 2 * k, k] = -sigma
    vertices = body.shaped_vertices(settings)
    heights = vertices[..., 1].amax(1) - vertices[..., 1].amin(1)
    return float(heights.min()), float(heights[0]), float(heights.max())
