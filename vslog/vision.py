"""Colour-blob vision: HSV segmentation, the largest blob, its moments (OpenCV).

Pixel coordinates (docs/theory.md, section 1): ``u`` right, ``v`` down, measured from the principal point
at the image centre. In continuous image coordinates the pixel of column ``col`` and row
``row`` covers ``[col, col+1) x [row, row+1)``, its centre is ``(col + 0.5, row + 0.5)``, and
the principal point is ``(W/2, H/2)``. Hence, for a pixel centre,

    u = col + 0.5 - W/2,    v = row + 0.5 - H/2

(for 640x480: the four central pixels are at u, v = +-0.5). A blob's centroid is the mean of its
pixel centres. This matches MuJoCo's (OpenGL's) rasterisation, which samples pixel centres
(checked in ``tests/test_robosuite_backend.py``).

Blob statistics, from the moments of the blob's binary mask with ``mu_pq`` the central moments
divided by the area ``m00`` (the covariance of the pixel centres): eigenvalues
``l1 >= l2`` of ``[[mu20, mu11], [mu11, mu02]]``; aspect ratio ``sqrt(l2 / l1)`` (minor/major
axis, 1 for a disc); orientation of the major axis ``0.5 atan2(2 mu11, mu20 - mu02)`` in
``(-pi/2, pi/2]``, from the +u axis toward +v (clockwise on screen, since v points down).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vslog.step import BlobStats


@dataclass(frozen=True)
class HsvRange:
    """An OpenCV HSV box (H in [0, 180), S and V in [0, 255]); ``h_lo > h_hi`` wraps through 0
    (for reds)."""

    h_lo: int
    h_hi: int
    s_lo: int = 120
    s_hi: int = 255
    v_lo: int = 40
    v_hi: int = 255


#: The scene's object (``assets/scene.xml``: RGB (1.0, 0.35, 0.0), hue 21 deg = 10.5 in OpenCV),
#: shaded down to V = 40 by the lights; grey floor, walls and stand have S near 0.
OBJECT_HSV = HsvRange(h_lo=3, h_hi=20)


def segment(rgb: np.ndarray, hsv: HsvRange = OBJECT_HSV) -> np.ndarray:
    """Binary mask (H, W) uint8 in {0, 255} of the pixels of ``rgb`` (H, W, 3, RGB) inside ``hsv``."""
    img = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    if hsv.h_lo <= hsv.h_hi:
        return cv2.inRange(img, (hsv.h_lo, hsv.s_lo, hsv.v_lo), (hsv.h_hi, hsv.s_hi, hsv.v_hi))
    return cv2.bitwise_or(cv2.inRange(img, (hsv.h_lo, hsv.s_lo, hsv.v_lo), (179, hsv.s_hi, hsv.v_hi)),
                          cv2.inRange(img, (0, hsv.s_lo, hsv.v_lo), (hsv.h_hi, hsv.s_hi, hsv.v_hi)))


def blob_from_mask(mask: np.ndarray, min_area: float = 20.0) -> BlobStats:
    """Statistics of the largest 8-connected blob of ``mask`` (H, W); lost when there is none
    ("missing"), when it has fewer than ``min_area`` pixels ("too small"), or when it touches the
    image border ("touches border": its centroid would be biased by the cut)."""
    H, W = mask.shape
    # Label only inside the bounding box of all set pixels: every blob lies in it, and labelling
    # the whole frame costs ~1 ms, 10x the rest (the object covers ~1 % of the image).
    bx, by, bw, bh = cv2.boundingRect(mask)
    if bw == 0 or bh == 0:
        return BlobStats.lost("missing")
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask[by:by + bh, bx:bx + bw], connectivity=8)
    if n <= 1:
        return BlobStats.lost("missing")
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h, area = (int(stats[k, i]) for i in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                     cv2.CC_STAT_HEIGHT, cv2.CC_STAT_AREA))
    labels = labels[y:y + h, x:x + w]
    x, y = x + bx, y + by
    if area < min_area:
        return BlobStats.lost("too small")
    if x == 0 or y == 0 or x + w == W or y + h == H:
        return BlobStats.lost("touches border")
    roi = (labels == k).astype(np.uint8)
    m = cv2.moments(roi, binaryImage=True)
    col, row = x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]
    mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
    half_tr, det = 0.5 * (mu20 + mu02), mu20 * mu02 - mu11**2
    disc = np.sqrt(max(half_tr**2 - det, 0.0))
    l1, l2 = half_tr + disc, max(half_tr - disc, 0.0)
    aspect = float(np.sqrt(l2 / l1)) if l1 > 0 else 1.0
    orientation = float(0.5 * np.arctan2(2.0 * mu11, mu20 - mu02))
    if orientation <= -np.pi / 2:
        orientation += np.pi
    return BlobStats(valid=True, u=float(col + 0.5 - W / 2), v=float(row + 0.5 - H / 2), area=float(area),
                     aspect_ratio=aspect, orientation=orientation)


@dataclass(frozen=True)
class BlobDetector:
    """Segment one colour and measure its largest blob: ``detector(rgb) -> BlobStats``."""

    hsv: HsvRange = OBJECT_HSV
    min_area: float = 20.0

    def __call__(self, rgb: np.ndarray) -> BlobStats:
        return blob_from_mask(segment(rgb, self.hsv), self.min_area)
