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

The point feature (``u``, ``v``) is the centroid (``feature="centroid"``, the paper's) or the centre
of the blob's bounding box (``feature="bbox_center"``: the box of columns ``x .. x+w-1`` covers
``[x, x+w)``, its centre is ``x + w/2``, so ``u = x + w/2 - W/2``; likewise ``v``), which a cut or
a shading gradient inside the blob moves less.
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
    """Binary mask (H, W) uint8 in {0, 255} of the pixels of ``rgb`` inside ``hsv``.

    Args:
        rgb: the image, (H, W, 3), RGB.
        hsv: the colour's HSV box.
    """
    return _in_range(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV), hsv)


def blob_from_mask(mask: np.ndarray, min_area: float = 20.0, feature: str = "centroid",
                   origin: tuple[int, int] = (0, 0), image_size: tuple[int, int] | None = None) -> BlobStats:
    """Statistics of the largest 8-connected blob of ``mask``.

    The blob is lost when there is none ("missing"), when it has fewer than ``min_area`` pixels
    ("too small"), or when it touches the image border ("touches border": its centroid would be
    biased by the cut).

    Args:
        mask: the binary mask, (H, W); it may be a window of a larger image.
        min_area: the fewest pixels a blob may have.
        feature: which point ``u``, ``v`` are: "centroid" or "bbox_center" (module docstring).
        origin: the column and row of the window's top-left pixel in the image.
        image_size: the image's (W, H), px (None: the mask's own).
    """
    H, W = mask.shape if image_size is None else (int(image_size[1]), int(image_size[0]))
    # Label only inside the bounding box of all set pixels: every blob lies in it, and the object
    # covers ~1 % of the image, so labelling the whole frame would cost most of the vision stage.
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
    x, y = x + bx + origin[0], y + by + origin[1]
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
    if feature == "bbox_center":
        col, row = x + 0.5 * w - 0.5, y + 0.5 * h - 0.5  # so that u = col + 0.5 - W/2 is x + w/2 - W/2
    return BlobStats(valid=True, u=float(col + 0.5 - W / 2), v=float(row + 0.5 - H / 2), area=float(area),
                     aspect_ratio=aspect, orientation=orientation)


@dataclass(frozen=True)
class BlobDetector:
    """Segment one colour and measure its largest blob: ``detector(rgb) -> BlobStats``.

    Attributes:
        hsv: the colour's HSV box.
        min_area: the fewest pixels a blob may have.
        feature: "centroid" or "bbox_center" (module docstring).
    """

    hsv: HsvRange = OBJECT_HSV
    min_area: float = 20.0
    feature: str = "centroid"  # or "bbox_center"

    def __post_init__(self) -> None:
        if self.feature not in ("centroid", "bbox_center"):
            raise ValueError(f"feature must be centroid or bbox_center, got {self.feature!r}")

    def __call__(self, rgb: np.ndarray) -> BlobStats:
        return blob_from_mask(segment(rgb, self.hsv), self.min_area, self.feature)


def _in_range(hsv_img: np.ndarray, r: HsvRange) -> np.ndarray:
    """The mask of an HSV image (already converted) inside the box ``r`` (wrapping hue for reds)."""
    if r.h_lo <= r.h_hi:
        return cv2.inRange(hsv_img, (r.h_lo, r.s_lo, r.v_lo), (r.h_hi, r.s_hi, r.v_hi))
    return cv2.bitwise_or(cv2.inRange(hsv_img, (r.h_lo, r.s_lo, r.v_lo), (179, r.s_hi, r.v_hi)),
                          cv2.inRange(hsv_img, (0, r.s_lo, r.v_lo), (r.h_hi, r.s_hi, r.v_hi)))


@dataclass(frozen=True)
class MarkerDetector:
    """k colour markers in one image: ``detector(rgb) -> (BlobStats, ...)``, one per marker in
    order, each the largest blob of its colour (lost ones with their reason).

    One pass over the image: a single RGB -> HSV conversion and one mask of the pixels saturated
    and bright enough for any of the ranges; then, inside that mask's bounding box only (the
    markers cover a few percent of the image), one mask per colour range and the blob measure
    (:func:`blob_from_mask`).

    Attributes:
        ranges: the markers' HSV boxes, in order (at least one).
        min_area: the fewest pixels a blob may have.
        feature: "centroid" or "bbox_center" (module docstring).
    """

    ranges: tuple[HsvRange, ...]
    min_area: float = 20.0
    feature: str = "centroid"

    def __post_init__(self) -> None:
        if not self.ranges:
            raise ValueError("a MarkerDetector needs at least one colour range")
        if self.feature not in ("centroid", "bbox_center"):
            raise ValueError(f"feature must be centroid or bbox_center, got {self.feature!r}")

    @classmethod
    def for_target(cls, target, min_area: float = 20.0, feature: str = "centroid") -> MarkerDetector:
        """The detector of a :class:`vslog.target.Target`'s marker colours.

        Args:
            target: the target.
            min_area: the fewest pixels a blob may have.
            feature: "centroid" or "bbox_center".
        """
        return cls(tuple(HsvRange(*m.colour.hsv) for m in target.markers), min_area, feature)

    def __call__(self, rgb: np.ndarray) -> tuple[BlobStats, ...]:
        img = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
        s_lo, v_lo = min(r.s_lo for r in self.ranges), min(r.v_lo for r in self.ranges)
        x, y, w, h = cv2.boundingRect(cv2.inRange(img, (0, s_lo, v_lo), (179, 255, 255)))
        if w == 0 or h == 0:
            return tuple(BlobStats.lost("missing") for _ in self.ranges)
        roi, size = img[y:y + h, x:x + w], (img.shape[1], img.shape[0])
        return tuple(blob_from_mask(_in_range(roi, r), self.min_area, self.feature, (x, y), size) for r in self.ranges)
