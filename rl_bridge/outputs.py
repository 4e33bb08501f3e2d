"""Output paths checked before any work starts, so a long evaluation never ends in a refusal.

A script names where its results go (a JSON file, a report or GIF directory); each is refused up
front when writing it would fail or would overwrite earlier results: a file where a directory is
meant or the reverse, an existing file, a non-empty directory, or a place that cannot be
created. Nothing existing is ever replaced.
"""

from __future__ import annotations

import os
from pathlib import Path

from rl_bridge.errors import ConfigError


def _creatable(path: Path, flag: str) -> None:
    """Every existing ancestor of ``path`` is a writable directory."""
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{flag}: {path} cannot be created, {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag}: {path} cannot be created, {parent} is not writable")


def new_file(path: str | Path, flag: str) -> Path:
    """A file that does not exist yet and can be written."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag}: {path} is a directory; name a file (e.g. {path}/results.json)")
    if path.exists():
        raise ConfigError(f"{flag}: {path} already exists; choose another path or remove it")
    _creatable(path, flag)
    return path


def new_dir(path: str | Path, flag: str) -> Path:
    """A directory that does not exist yet, or is empty, and can be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag}: {path} is a file; name a directory")
    if path.is_dir() and any(path.iterdir()):
        raise ConfigError(f"{flag}: {path} already holds files; choose another directory")
    _creatable(path, flag)
    return path
