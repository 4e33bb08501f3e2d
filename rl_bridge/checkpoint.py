"""Versioned, atomic checkpoints that never execute code on load.

One file holds everything to resume or evaluate a run::

    {"format_version": int, "kind": str, "model": state_dict, "optimizer": state_dict | None,
     "counters": {name: int}, "rng": {"torch", "numpy", "python"}, "config": plain dict,
     "extra": dict}

It is written to a temporary file in the same directory, fsynced and renamed over the target, so a
kill mid-write leaves the previous checkpoint intact; a write that fails (a full disk) raises
`CheckpointError` and leaves it intact too. It is read with
``torch.load(weights_only=True)``, which refuses pickled classes and functions.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import random
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rl_bridge.errors import CheckpointError

FORMAT_VERSION = 1
ZIP_MAGIC = b"PK\x03\x04"
_REQUIRED = ("format_version", "kind", "model", "counters", "config")


@dataclass
class Checkpoint:
    """The content of one checkpoint file; `config` is a plain dict (see `config.to_dict`)."""

    kind: str
    model: dict[str, Any]
    config: dict[str, Any]
    counters: dict[str, int] = field(default_factory=dict)
    optimizer: dict[str, Any] | None = None
    rng: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def capture_rng() -> dict[str, Any]:
    """RNG states of torch, numpy's global generator and `random`, as weights_only-safe values."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "gauss": float(gauss),
        },
        "python": random.getstate(),
    }


def restore_rng(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np_state = state["numpy"]
    np.random.set_state(
        (
            np_state["kind"],
            np_state["keys"].numpy().astype(np.uint32),
            np_state["pos"],
            np_state["has_gauss"],
            np_state["gauss"],
        )
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


class _ErrorKeepingFile:
    """A file's ``write`` that keeps the OS error, which torch.save reports only as a
    RuntimeError about stream positions."""

    def __init__(self, fh: Any) -> None:
        self.fh = fh
        self.error: OSError | None = None

    def write(self, data: bytes) -> int:
        try:
            return self.fh.write(data)
        except OSError as exc:
            self.error = exc
            raise

    def flush(self) -> None:
        self.fh.flush()


def _on_cpu(value: Any) -> Any:
    """Every tensor of a nested dict / list / tuple moved to the CPU."""
    if isinstance(value, torch.Tensor):
        return value.cpu()
    if isinstance(value, dict):
        return {k: _on_cpu(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_on_cpu(v) for v in value)
    return value


def save_checkpoint(path: str | Path, ckpt: Checkpoint) -> Path:
    """Write atomically: temp file in the target's directory, fsync, rename, fsync the directory.

    Tensors are written from the CPU, so a checkpoint of a GPU learner loads anywhere."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in path.parent.glob(f".{path.name}.*.tmp"):
        stale.unlink(missing_ok=True)  # left by a writer that was killed
    payload = {
        "format_version": FORMAT_VERSION,
        "kind": ckpt.kind,
        "model": _on_cpu(ckpt.model),
        "optimizer": _on_cpu(ckpt.optimizer),
        "counters": dict(ckpt.counters),
        "rng": ckpt.rng,
        "config": ckpt.config,
        "extra": ckpt.extra,
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            out = _ErrorKeepingFile(fh)
            try:
                torch.save(payload, out)
            except RuntimeError:
                if out.error is None:
                    raise
                raise out.error from None
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise CheckpointError(
            f"cannot write checkpoint {path} ({exc.strerror or exc}); the previous one, if any, "
            "is intact"
        ) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def load_checkpoint(path: str | Path, kind: str | None = None) -> Checkpoint:
    """Load safely; every failure names the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    with path.open("rb") as fh:
        if fh.read(4) != ZIP_MAGIC:  # torch.save writes a zip archive; anything else is not ours
            raise CheckpointError(
                f"checkpoint {path} is not an rl-bridge checkpoint (not a torch.save archive)"
            )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else "unpickling error"
        if "weights only" in str(exc).lower() or "weights_only" in str(exc).lower():
            raise CheckpointError(
                f"checkpoint {path} was refused: it carries pickled code or objects that a "
                "weights-only load does not allow (only tensors and plain data are accepted)"
            ) from None
        raise CheckpointError(f"checkpoint {path} is corrupt: {reason}") from None
    except Exception as exc:  # a damaged archive fails anywhere inside torch's reader
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(f"checkpoint {path} is truncated or corrupt: {reason}") from None
    if not isinstance(payload, dict) or any(k not in payload for k in _REQUIRED):
        raise CheckpointError(
            f"checkpoint {path} is not an rl-bridge checkpoint (expected keys {list(_REQUIRED)})"
        )
    version = payload["format_version"]
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {version}; this rl-bridge reads version "
            f"{FORMAT_VERSION}"
        )
    if kind is not None and payload["kind"] != kind:
        raise CheckpointError(
            f"checkpoint {path} is a '{payload['kind']}' checkpoint; expected '{kind}'"
        )
    return Checkpoint(
        kind=payload["kind"],
        model=payload["model"],
        config=payload["config"],
        counters=payload["counters"],
        optimizer=payload.get("optimizer"),
        rng=payload.get("rng"),
        extra=payload.get("extra") or {},
    )


def config_differences(saved: Any, current: Any, prefix: str = "") -> list[str]:
    """The dotted keys at which two nested config dicts differ (a resume's saved and given)."""
    if isinstance(saved, dict) and isinstance(current, dict):
        keys = dict.fromkeys([*saved, *current])
        return [
            d
            for k in keys
            for d in config_differences(saved.get(k), current.get(k), f"{prefix}{k}.")
        ]
    if saved == current:
        return []
    return [f"{prefix.rstrip('.')} (saved {saved!r}, given {current!r})"]


@contextmanager
def same_architecture(ckpt: Checkpoint, key: str, current: dict) -> Iterator[None]:
    """Around a resume's ``load_state_dict``: a network of another shape is refused, naming
    the config keys under ``key`` that differ from the checkpoint's (not torch's size table)."""
    try:
        yield
    except RuntimeError:
        differ = config_differences(ckpt.config.get(key), current, f"{key}.")
        raise CheckpointError(
            "--resume: the checkpoint's network differs from this config's: "
            + ("; ".join(differ) or "its parameters do not match")
        ) from None


def file_digest(path: str | Path) -> str:
    """sha256 of a checkpoint file: which planner an evaluation read, where a stage's key says
    only which config made it."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def finished(last: str | Path, counter: str, target: int) -> bool:
    """Whether a run's last checkpoint already reached its target (so the stage is done)."""
    last = Path(last)
    return last.exists() and load_checkpoint(last).counters.get(counter, 0) >= target
