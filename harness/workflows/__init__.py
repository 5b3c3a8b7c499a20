"""Orchestration: bake, batch runs, figures, stimuli, regression, benchmarks, demo."""
