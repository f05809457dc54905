"""k-marker vision (vslog.vision.MarkerDetector) and the bounding-box feature, on synthetic images."""

from __future__ import annotations

import numpy as np
import pytest

import vslog.vision as vision
from vslog.target import COLOURS, load_target
from vslog.vision import BlobDetector, MarkerDetector, blob_from_mask

from .test_vision import GREY, H, W, canvas, paint_ellipse


def rgb255(name: str) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in COLOURS[name].rgb)


def test_every_marker_is_labelled_by_its_colour_in_one_hsv_conversion(monkeypatch):
    img = canvas()
    centres = {"orange": (200.0, 150.0), "green": (420.0, 160.0), "blue": (410.0, 330.0), "magenta": (190.0, 320.0)}
    for name, (cx, cy) in centres.items():
        paint_ellipse(img, cx, cy, 14.0, 10.0, 0.3, rgb=rgb255(name))
    det = MarkerDetector.for_target(load_target("square"))
    calls = []
    real = vision.cv2.cvtColor
    monkeypatch.setattr(vision.cv2, "cvtColor", lambda *a, **k: calls.append(1) or real(*a, **k))
    blobs = det(img)
    assert len(calls) == 1  # one pass: a single HSV conversion for all four colours
    order = [m.colour.name for m in load_target("square").markers]
    for b, name in zip(blobs, order, strict=True):
        cx, cy = centres[name]
        assert b.valid, (name, b.reason)
        assert b.u == pytest.approx(cx - W / 2, abs=0.3) and b.v == pytest.approx(cy - H / 2, abs=0.3), name


def test_a_missing_colour_is_lost_and_the_others_are_kept():
    img = canvas()
    paint_ellipse(img, 200.0, 150.0, 14.0, 10.0, 0.0, rgb=rgb255("orange"))
    paint_ellipse(img, 5.0, 300.0, 14.0, 10.0, 0.0, rgb=rgb255("blue"))  # cut by the border
    blobs = MarkerDetector.for_target(load_target("triangle"))(img)  # orange, green, blue
    assert blobs[0].valid
    assert (blobs[1].valid, blobs[1].reason) == (False, "missing")
    assert (blobs[2].valid, blobs[2].reason) == (False, "touches border")


def test_one_marker_detector_equals_the_blob_detector():
    img = canvas()
    paint_ellipse(img, 333.3, 201.7, 20.0, 9.0, 0.7, rgb=rgb255("orange"))
    (b,) = MarkerDetector.for_target(load_target("point"))(img)
    assert b == BlobDetector()(img)


def test_bbox_center_is_the_centre_of_the_bounding_box():
    mask = np.zeros((H, W), np.uint8)
    mask[100:110, 200:240] = 255  # a bar: columns 200..239, rows 100..109
    mask[100:140, 200:204] = 255  # and a leg down the left: an L, its centroid off the box centre
    c = blob_from_mask(mask, feature="centroid")
    b = blob_from_mask(mask, feature="bbox_center")
    assert b.u == pytest.approx(200 + 40 / 2 - W / 2) and b.v == pytest.approx(100 + 40 / 2 - H / 2)
    assert c.u < b.u - 3 and c.v < b.v - 5  # the L's mass sits up-left of its box centre
    assert (b.area, b.aspect_ratio) == (c.area, c.aspect_ratio)


def test_bad_feature_names_are_refused():
    with pytest.raises(ValueError, match="feature"):
        BlobDetector(feature="corner")
    with pytest.raises(ValueError, match="feature"):
        MarkerDetector(ranges=(vision.OBJECT_HSV,), feature="corner")
    assert GREY  # the shared canvas colour (imported for the helpers above)
