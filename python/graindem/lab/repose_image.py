"""Angle of repose from a photograph of a pile: threshold, free surface, line fit."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["FlankFit", "ReposeAngle", "angle_of_repose", "render_pile"]


@dataclass(frozen=True)
class FlankFit:
    side: str
    angle_deg: float
    stderr_deg: float       # from the line fit's slope SE; surface roughness is correlated, so optimistic
    n_columns: int
    slope: float            # rise per pixel column (image up = positive)
    intercept: float
    columns: np.ndarray     # the surface points used, for plotting
    heights: np.ndarray


@dataclass(frozen=True)
class ReposeAngle:
    angle_deg: float        # mean of the fitted flanks
    stderr_deg: float       # sqrt(sum SE^2) / n_flanks
    side_spread_deg: float  # half the difference between the flanks (0 for one flank)
    threshold: float
    flanks: tuple[FlankFit, ...]
    mask: np.ndarray


def _gray(image) -> np.ndarray:
    img = np.asarray(image, dtype=float)
    if img.ndim == 3:
        img = img[..., :3] @ np.array([0.2125, 0.7154, 0.0721])  # ITU-R 709 luma, as skimage
    if img.ndim != 2 or min(img.shape) < 10:
        raise ValueError(f"expected a 2-D gray or RGB image at least 10x10 pixels, got shape {np.shape(image)}")
    return img


def _pile_mask(gray: np.ndarray, threshold: float | None) -> tuple[np.ndarray, float]:
    from scipy.ndimage import binary_closing
    from skimage import filters, measure, morphology

    t = float(filters.threshold_otsu(gray)) if threshold is None else float(threshold)
    dark = gray < t
    # the pile is the class that covers most of the bottom row (it rests on the floor)
    mask = dark if dark[-1].mean() >= 0.5 else ~dark
    # closing bridges single-pixel gaps in the surface; pad so the image border survives it
    mask = binary_closing(np.pad(mask, 3, mode="edge"), structure=morphology.disk(2))[3:-3, 3:-3]
    labels = measure.label(mask)
    bottom = labels[-1][labels[-1] > 0]
    if bottom.size == 0:
        raise ValueError("no pile found touching the bottom of the image")
    keep = np.bincount(bottom).argmax()
    return labels == keep, t


def _fit_flank(side, cols, heights) -> FlankFit:
    if cols.size < 5:
        raise ValueError(f"{side} flank: only {cols.size} surface columns in the fit band; "
                         "widen the band or use a larger image")
    fit = stats.linregress(cols, heights)
    s, se = abs(fit.slope), fit.stderr
    return FlankFit(side, float(np.degrees(np.arctan(s))), float(np.degrees(se / (1.0 + s * s))),
                    int(cols.size), float(fit.slope), float(fit.intercept), cols, heights)


def angle_of_repose(image, side: str = "both", threshold: float | None = None,
                    band: tuple[float, float] = (0.15, 0.85), pixel_aspect: float = 1.0) -> ReposeAngle:
    """Angle of repose (degrees) of the pile in image.

    The surface height of each pixel column is the top of the pile mask (Otsu threshold
    unless given). Each flank is fitted by a straight line between band[0] and band[1] of
    the pile height, which leaves out the rounded apex and the toe. pixel_aspect is the
    pixel height over its width (1 for square pixels).
    """
    if side not in ("left", "right", "both"):
        raise ValueError(f"side must be 'left', 'right' or 'both', got {side!r}")
    lo, hi = band
    if not 0 <= lo < hi <= 1:
        raise ValueError(f"band must satisfy 0 <= low < high <= 1, got {band!r}")
    gray = _gray(image)
    mask, t = _pile_mask(gray, threshold)
    has = mask.any(axis=0)
    cols = np.nonzero(has)[0]
    heights = (gray.shape[0] - np.argmax(mask[:, has], axis=0)) * pixel_aspect
    top = heights.max()
    apex = int(np.median(cols[heights >= top - max(2.0, 0.02 * top)]))
    in_band = (heights >= lo * top) & (heights <= hi * top)
    flanks = []
    for name in ("left", "right") if side == "both" else (side,):
        sel = in_band & ((cols < apex) if name == "left" else (cols > apex))
        flanks.append(_fit_flank(name, cols[sel].astype(float), heights[sel]))
    angles = np.array([f.angle_deg for f in flanks])
    se = np.sqrt(np.sum([f.stderr_deg**2 for f in flanks])) / len(flanks)
    return ReposeAngle(float(angles.mean()), float(se), float(np.ptp(angles) / 2.0), t, tuple(flanks), mask)


def render_pile(angle_deg: float, width: int = 800, height: int = 500, grain_px: float = 6.0,
                seed: int = 0) -> np.ndarray:
    """A synthetic photograph (gray, 0..1) of a symmetric pile with flanks at angle_deg.

    Dark textured grains on a light background, a surface roughened by grain-sized bumps,
    blur and sensor noise: a test image of known slope for angle_of_repose.
    """
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(float)
    apex_x, base_y = width / 2.0, height - 1.0
    slope = np.tan(np.radians(angle_deg))
    peak = min(0.8 * height, slope * 0.45 * width)
    surface = base_y - np.minimum(peak, slope * (width / 2.0 - np.abs(xx - apex_x)))
    # grain-sized bumps along the surface, both up and down
    bumps = gaussian_filter(rng.normal(0.0, grain_px, width), grain_px / 2.0)
    pile = yy >= surface + bumps[None, :] * 0.5
    img = np.full((height, width), 0.85)
    texture = gaussian_filter(rng.normal(0.0, 1.0, (height, width)), grain_px / 3.0)
    img[pile] = 0.30 + 0.08 * texture[pile] / texture.std()
    img = gaussian_filter(img, 1.0) + rng.normal(0.0, 0.02, img.shape)
    return np.clip(img, 0.0, 1.0)
