"""What a written PNG figure holds, read back from the file (not from the Figure object)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgb
from matplotlib.image import imread


def read_png(path) -> np.ndarray:
    """The image's RGB pixels, shape (height, width, 3), values in [0, 1]."""
    img = imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4), f"{path}: not an RGB(A) image"
    return np.asarray(img[:, :, :3], dtype=float)


def color_pixels(img: np.ndarray, color, tol: float = 0.03) -> int:
    """How many pixels are within ``tol`` (each channel) of a matplotlib colour."""
    rgb = np.asarray(to_rgb(color))
    return int((np.abs(img - rgb) <= tol).all(axis=2).sum())


def check_png(path, size_px: tuple[int, int] | None, colors=()) -> np.ndarray:
    """The PNG has ``size_px = (width, height)`` (unless None) and pixels of every colour in
    ``colors``."""
    img = read_png(path)
    if size_px is not None:
        assert (img.shape[1], img.shape[0]) == tuple(size_px), (img.shape, size_px)
    for c in colors:
        assert color_pixels(img, c) > 20, f"{path}: nothing drawn in {c}"
    return img
