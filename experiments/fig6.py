"""Figure `fig6` of the paper; config: experiments/figures/fig6.toml.

Usage: python experiments/fig6.py [--quick] [--out DIR]
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script("fig6")
