"""Figure `stepped` of the paper; config: experiments/figures/stepped.toml.

Usage: python experiments/stepped.py [--quick] [--out DIR]
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script("stepped")
