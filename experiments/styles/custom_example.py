"""An example custom stylization function for style files (``op = "custom"``).

Signature: ``func(beta, ctx, **params) -> beta`` where ``beta`` is (T,n), ``ctx`` a
``smear.StyleContext``. This one makes the smear pulse over time.
"""

import numpy as np


def pulse(beta, ctx, *, period=12.0, depth=0.5):
    t = np.arange(beta.shape[0])[:, None]
    return beta * (1.0 - depth + depth * np.cos(2 * np.pi * t / period) ** 2)
