"""Blob vision on synthetic images: pixel convention, moments, lost cases."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.vision import OBJECT_HSV, BlobDetector, HsvRange, blob_from_mask, segment

W, H = 640, 480
ORANGE = (255, 90, 0)  # RGB, hue ~10.6 (OpenCV units): inside OBJECT_HSV
GREY = (140, 140, 138)
SHIFT = 8  # cv2 drawing with 8 fractional bits: sub-pixel centres and axes


def canvas() -> np.ndarray:
    img = np.empty((H, W, 3), np.uint8)
    img[:] = GREY
    return img


def draw_ellipse(img: np.ndarray, col: float, row: float, a: float, b: float, angle_deg: float,
                 rgb=ORANGE) -> None:
    """Filled ellipse centred on continuous pixel-index coordinates (col, row) (pixel centres at
    integers, as cv2 draws), semi-axes a >= b, major axis at angle_deg from +col toward +row."""
    s = 1 << SHIFT
    cv2.ellipse(img, (round(col * s), round(row * s)), (round(a * s), round(b * s)), angle_deg, 0, 360,
                rgb, -1, lineType=cv2.LINE_8, shift=SHIFT)


def test_single_pixel_follows_the_documented_convention():
    img = canvas()
    mask = np.zeros((H, W), np.uint8)
    mask[10:13, 20:23] = 255  # 3x3 block centred on pixel (col 21, row 11)
    b = blob_from_mask(mask, min_area=1)
    assert b.valid
    assert b.u == pytest.approx(21 + 0.5 - W / 2) and b.v == pytest.approx(11 + 0.5 - H / 2)
    # the four central pixels sit at +-0.5 from the principal point
    mask[:] = 0
    mask[H // 2 - 1:H // 2 + 1, W // 2 - 1:W // 2 + 1] = 255
    b = blob_from_mask(mask, min_area=1)
    assert (b.u, b.v) == (0.0, 0.0)
    assert img.shape == (H, W, 3)


def paint_ellipse(img: np.ndarray, cx: float, cy: float, a: float, b: float, angle: float, rgb=ORANGE) -> None:
    """Colour every pixel whose centre (col + 0.5, row + 0.5) lies inside the exact ellipse of
    centre (cx, cy) in continuous image coordinates, semi-axes a >= b, major axis at ``angle``
    (rad) from +col toward +row. Unlike cv2.ellipse (a polygon), the moments are known."""
    cols, rows = np.meshgrid(np.arange(W) + 0.5 - cx, np.arange(H) + 0.5 - cy)
    c, s = np.cos(angle), np.sin(angle)
    inside = ((c * cols + s * rows) / a) ** 2 + ((-s * cols + c * rows) / b) ** 2 <= 1.0
    img[inside] = rgb


@settings(max_examples=80, deadline=None)
@given(cx=st.floats(60, W - 60), cy=st.floats(60, H - 60), a=st.floats(12, 45), ratio=st.floats(0.25, 1.0),
       angle=st.floats(-np.pi / 2, np.pi / 2))
def test_ellipse_moments(cx, cy, a, ratio, angle):
    b_axis = max(a * ratio, 6.0)  # thinner blobs are too coarsely sampled for these bounds
    img = canvas()
    paint_ellipse(img, cx, cy, a, b_axis, angle)
    blob = BlobDetector()(img)
    assert blob.valid, blob.reason
    # centroid: pixel-sampling noise only, measured from the principal point (W/2, H/2)
    assert blob.u == pytest.approx(cx - W / 2, abs=0.25)
    assert blob.v == pytest.approx(cy - H / 2, abs=0.25)
    assert blob.area == pytest.approx(np.pi * a * b_axis, rel=0.05)
    assert blob.aspect_ratio == pytest.approx(b_axis / a, abs=0.04)
    assert 0 < blob.aspect_ratio <= 1
    assert -np.pi / 2 < blob.orientation <= np.pi / 2
    if b_axis / a < 0.7:  # orientation is only defined for an elongated blob
        d = (blob.orientation - angle + np.pi / 2) % np.pi - np.pi / 2
        assert abs(d) < np.deg2rad(3.0), (blob.orientation, angle)


def test_orientation_sign_is_from_u_toward_v():
    img = canvas()
    draw_ellipse(img, 320, 240, 40, 10, 30)  # major axis down-right on screen
    blob = BlobDetector()(img)
    assert blob.orientation == pytest.approx(np.deg2rad(30), abs=np.deg2rad(2))


def test_largest_blob_wins_and_grey_is_ignored():
    img = canvas()
    draw_ellipse(img, 200, 300, 30, 20, 0)
    draw_ellipse(img, 500, 100, 8, 8, 0)
    cv2.rectangle(img, (10, 10), (100, 100), (90, 90, 90), -1)  # dark grey: S = 0
    blob = BlobDetector()(img)
    assert blob.valid and blob.u == pytest.approx(200.5 - W / 2, abs=0.25)


@pytest.mark.parametrize("draw, reason", [
    (lambda img: None, "missing"),
    (lambda img: draw_ellipse(img, 300, 200, 2, 2, 0), "too small"),
    (lambda img: draw_ellipse(img, 5, 200, 20, 10, 0), "touches border"),
    (lambda img: draw_ellipse(img, 300, H - 3, 20, 10, 0), "touches border"),
])
def test_lost(draw, reason):
    img = canvas()
    draw(img)
    blob = BlobDetector()(img)
    assert not blob.valid and blob.reason == reason
    assert np.isnan(blob.u) and np.isnan(blob.v)


def test_shading_keeps_the_hue():
    img = canvas()
    dark = tuple(int(c * 0.3) for c in ORANGE)  # V ~ 77: a shadowed side
    draw_ellipse(img, 300, 200, 20, 20, 0, rgb=dark)
    assert BlobDetector()(img).valid


def test_wrapping_hue_range_for_reds():
    img = canvas()
    draw_ellipse(img, 300, 200, 20, 10, 0, rgb=(255, 0, 30))  # hue ~176 in OpenCV units
    assert not BlobDetector()(img).valid
    red = BlobDetector(hsv=HsvRange(h_lo=170, h_hi=5))
    assert red(img).valid
    assert segment(img, red.hsv).dtype == np.uint8 and OBJECT_HSV.h_lo <= OBJECT_HSV.h_hi
