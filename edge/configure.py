"""Site configuration -> the edge pipeline (the boundary between pydantic and the core)."""

from __future__ import annotations

from edge.pipeline import EdgeParams
from schemas.config import CameraConfig


def edge_params(cam: CameraConfig) -> EdgeParams:
    return EdgeParams.from_mapping(cam.model_dump(mode="python"))
