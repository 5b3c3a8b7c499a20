"""Figure `generations`: the 2023 and the 2024 weights side by side.

Config: experiments/figures/generations.toml.

Usage: python experiments/generations.py [--quick] [--out DIR]
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script("generations")
