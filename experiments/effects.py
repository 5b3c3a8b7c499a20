"""Figure `effects` (the Knight) and `effects_thrown` (the thrown object): original |
elongated | motion lines | multiples | swept volume; configs:
experiments/figures/effects.toml and experiments/figures/effects_thrown.toml.

Usage: python experiments/effects.py [--quick] [--out DIR]
(the Knight's figure is skipped, with a message, without the shared assets)
"""

from harness.workflows.figures import run_figure_script

if __name__ == "__main__":
    run_figure_script(["effects", "effects_thrown"])
