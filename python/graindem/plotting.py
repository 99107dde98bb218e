"""The one place figures are started: matplotlib's file-only backend, loaded when first drawn
(so that importing graindem does not import matplotlib)."""
from __future__ import annotations

__all__ = ["new_figure"]


def new_figure(ncols=1, nrows=1, size=(5.0, 4.0), **subplots):
    """A figure of ncols x nrows panels, each size (inches), and its axes as a flat array;
    subplots: further matplotlib.pyplot.subplots arguments (sharex, ...)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False, **subplots)
    return fig, axes.ravel()
