"""rl-bridge: PPO post-training of a BridgeDrive diffusion-bridge driving planner."""

import os

# OpenMP threads that spin at every barrier turn one other busy process into a 3-10x slowdown of
# a 2-thread stage on a 2-core machine; waiting passively costs nothing measurable on an idle one
# (scripts/bench.py `contention`). libgomp reads this once, when torch loads, so it is set here,
# before any module of the package imports torch; a value the user exported stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
