"""rl-bridge: PPO post-training of a BridgeDrive diffusion-bridge driving planner."""
