"""Traces of no-grad computations, kept beside the module they belong to.

A ``torch.jit.trace`` runs the same kernels on the same inputs as the eager code, so its results
are bit-identical, without Python's cost per op: that cost is most of a plan at batch 1 (a
20-step chain of small ops). A trace holds its module's own parameters and buffers, so in-place
updates (optimiser steps, load_state_dict) reach it; it is traced again when a tensor's storage
changes (``.to()``, or weights a collector's sync swaps in). It stays out of the module's
registry (no state_dict entry) and out of pickles and deep copies, so each process traces its own.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import torch
from torch import Tensor, nn

_PREFIX = "_trace_"


def storage_key(module: nn.Module) -> tuple[int, ...]:
    """Where every parameter's and buffer's storage is, read from the modules' own slots: what a
    weight swap or ``.to()`` changes. A fifth of the cost of walking ``module.parameters()``
    (55 us a call here), which a traced call pays every time."""
    slots = module.__dict__.get("_storage_slots")
    if slots is None:
        slots = [
            (m, table, n)
            for m in module.modules()
            for table in ("_parameters", "_buffers")
            for n, p in getattr(m, table).items()
            if p is not None
        ]
        module.__dict__["_storage_slots"] = slots
    return tuple(getattr(m, table)[n].data_ptr() for m, table, n in slots)


def _cuda_devices(inputs: tuple[Tensor, ...]) -> list[int]:
    return sorted({t.device.index or 0 for t in inputs if t.is_cuda})


class _Call(nn.Module):
    """A function of a module's tensors as a module's forward, which is what a trace records."""

    def __init__(self, owner: nn.Module, fn: Callable[..., Tensor]) -> None:
        super().__init__()
        self.owner = owner
        self.fn = fn

    def forward(self, *inputs: Tensor) -> Any:
        return self.fn(*inputs)


def traced_call(
    owner: nn.Module, name: str, fn: Callable[..., Any], inputs: tuple[Tensor, ...]
) -> Any:
    """``fn(*inputs)`` (a tensor or a tuple of them), through a trace of it made at its first
    call and kept on ``owner`` under ``name``; ``fn`` reads only ``owner``'s tensors and
    ``inputs``. Shapes may vary between calls (a trace records size reads as ops), Python
    branches may not: call it only where each branch is settled (no gradient, no dropout, a
    fixed procedure). Random draws from the default generator are recorded as draws, so a
    traced sampler draws the same numbers as the eager one from the same generator state."""
    key = storage_key(owner)
    cached = owner.__dict__.get(_PREFIX + name)
    if cached is None or cached[0] != key:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            # deprecated in torch 2.13 in favour of compile/export, which cannot take the
            # chain's per-step calls cheaply yet (docs/speed.md); it still works
            warnings.simplefilter("ignore", DeprecationWarning)
            # tracing runs fn once: its draws are put back, so the first call draws as later ones
            with torch.random.fork_rng(devices=_cuda_devices(inputs)):
                traced = torch.jit.trace(_Call(owner, fn), inputs, check_trace=False)
        owner.__dict__[_PREFIX + name] = cached = (key, traced)
    return cached[1](*inputs)


class Traced(nn.Module):
    """A module whose traces (``traced_call``) stay out of its pickles and deep copies."""

    def __getstate__(self) -> dict:
        return {
            k: v
            for k, v in self.__dict__.items()
            if not k.startswith(_PREFIX) and k != "_storage_slots"
        }
