"""Adversary: estimates the radar's plan and transition logic from observed trajectories (DESIGN §6)."""
