"""Figure `fig4` of the paper; config: experiments/figures/fig4.toml.

Usage: python experiments/fig4.py [--quick] [--out DIR]
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script("fig4")
