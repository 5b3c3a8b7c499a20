"""Figure `naive` of the paper; config: experiments/figures/naive.toml.

Usage: python experiments/naive.py [--quick] [--out DIR]
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script("naive")
