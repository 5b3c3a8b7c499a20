"""Comparison baselines (swept volumes)."""
