"""Shared test setup: one torch thread (backward passes run ~4x faster than with two here)."""

import os

import torch

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
torch.set_num_threads(1)
