"""JPEG/PNG encoding of camera frames, shared by every sink that needs the bytes.

The MCAP log and the live Rerun stream both want JPEG frames; :meth:`Observation.encoded_image`
encodes each frame once per format and setting, whichever sink's worker thread asks first
(OpenCV releases the GIL while it encodes), and hands the same bytes to the other.
"""

from __future__ import annotations

import numpy as np


def encode_image(rgb: np.ndarray, fmt: str, param: int) -> bytes:
    """``rgb`` (H, W, 3) or grey (H, W) uint8 as ``fmt`` "jpeg" (``param`` = quality 1-100) or
    "png" (``param`` = compression 0-9)."""
    import cv2

    img = np.asarray(rgb)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise ValueError(f"image must be uint8 (H, W, 3) RGB or (H, W), got {img.dtype} {img.shape}")
    bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if img.ndim == 3 else img
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(param)])
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, int(param)])
    else:
        raise ValueError(f"fmt must be 'jpeg' or 'png', got {fmt!r}")
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {img.shape} image as {fmt}")
    return buf.tobytes()
