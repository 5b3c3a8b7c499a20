"""Figure `fig7` of the paper; config: experiments/figures/fig7.toml.

Usage: python experiments/fig7.py [--quick] [--out DIR]
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script("fig7")
