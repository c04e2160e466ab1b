"""Helpers shared by the command modules: site loading with readable errors, logging."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from darkpath.schemas.config import ConfigError, SiteConfig, load_site

EXIT_CONFIG = 2


class CommandError(Exception):
    """A user-facing failure: printed without a traceback, exit code 2."""


def add_site_argument(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--site", required=required, type=Path, help="site YAML file")


def site_or_exit(path: Path, cameras: Collection[str] | None = None) -> SiteConfig:
    """The site file, or a CommandError listing its problems; ``cameras``: the cameras this
    host runs (only their sources must exist; () on the core; None: all)."""
    try:
        return load_site(path, cameras=cameras)
    except ConfigError as exc:
        raise CommandError(f"invalid site configuration:\n{exc}") from None


def setup_logging(verbose: bool = False) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname).1s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )


def jsonable(obj: Any) -> Any:
    """Plain JSON values from models, numpy arrays and bytes."""
    from pydantic import BaseModel

    if isinstance(obj, BaseModel):
        return {k: jsonable(getattr(obj, k)) for k in type(obj).model_fields}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, bytes):
        return {"bytes": len(obj)}
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def print_json(obj: Any) -> None:
    print(json.dumps(jsonable(obj), indent=2))
