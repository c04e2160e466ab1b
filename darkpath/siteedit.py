"""Edit one section of a site file in place, keeping its comments and layout (ruamel.yaml
round trip): `darkpath calibrate ground` and `darkpath console --add-user` use it."""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap


def _yaml() -> YAML:
    y = YAML()  # round-trip mode
    y.preserve_quotes = True
    y.width = 4096
    y.indent(mapping=2, sequence=4, offset=2)
    return y


def edit_site(path: Path, change: Callable[[CommentedMap], None]) -> None:
    """Load ``path`` round-trip, apply ``change`` to the top mapping, write it back."""
    y = _yaml()
    data = y.load(path.read_text())
    if not isinstance(data, CommentedMap):
        raise ValueError(f"{path}: expected a mapping of sections at the top")
    change(data)
    buf = io.StringIO()
    y.dump(data, buf)
    path.write_text(buf.getvalue())


def section(data: CommentedMap, *names: str) -> CommentedMap:
    """The mapping at ``names`` (created empty where missing)."""
    node: Any = data
    for name in names:
        if not isinstance(node.get(name), dict):
            node[name] = CommentedMap()
        node = node[name]
    return node
