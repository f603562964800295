"""Shared test setup: headless plotting/rendering, one torch thread, slow marker."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

try:  # torch is optional (the [rl] extra)
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass
