"""Names that become file and folder names: cameras, robots, and the default run folder."""

from __future__ import annotations

import re
import unicodedata

PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
"""A name that is one file name on every system: letters, digits, '_', '.', '-', not first '.'
or '-'."""
RUN_FOLDER_NAME_LENGTH = 64
"""The most characters of a scene name kept in its default run folder's name."""


def is_plain_name(name: str) -> bool:
    """True when `name` is one plain file name (`PLAIN_NAME`), so `folder / name` stays in
    `folder`."""
    return PLAIN_NAME.fullmatch(name) is not None


def run_folder_name(scene_name: str) -> str:
    """One safe path component for a scene's default run folder (`runs/<this>`): letters,
    digits, '_', '.' and '-' of the name, every other run of characters one '-', without
    leading dots or dashes, at most `RUN_FOLDER_NAME_LENGTH` characters; "scene" when nothing
    is left. Never empty, never holds '/' or '\\', never '.' or '..', never starts with '.'."""
    text = unicodedata.normalize("NFKC", scene_name)
    kept = "".join(c if c.isalnum() or c in "_.-" else "-" for c in text)
    name = re.sub(r"-{2,}", "-", kept).lstrip(".-")[:RUN_FOLDER_NAME_LENGTH].rstrip(".-")
    return name or "scene"
