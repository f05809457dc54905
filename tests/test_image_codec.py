"""``encoded_size``: the size of a PNG or JPEG read from its header, checked against OpenCV's own
encoder and decoder (an independent implementation of both formats)."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.image_codec import encode_image, encoded_size

from .rosbag_fixtures import png_of_zeros

FORMATS = {"png": [], "jpeg": [], "jpeg-progressive": [cv2.IMWRITE_JPEG_PROGRESSIVE, 1],
           "jpeg-restarts": [cv2.IMWRITE_JPEG_RST_INTERVAL, 4]}


def _encode(img: np.ndarray, fmt: str) -> bytes:
    ok, buf = cv2.imencode(".png" if fmt == "png" else ".jpg", img, FORMATS[fmt])
    assert ok
    return buf.tobytes()


@settings(max_examples=60, deadline=None)
@given(w=st.integers(1, 700), h=st.integers(1, 500), grey=st.booleans(), fmt=st.sampled_from(sorted(FORMATS)),
       seed=st.integers(0, 2**32 - 1))
def test_the_header_size_is_the_decoded_size(w: int, h: int, grey: bool, fmt: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w) if grey else (h, w, 3), dtype=np.uint8)
    data = _encode(img, fmt)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert encoded_size(data) == (decoded.shape[1], decoded.shape[0]) == (w, h)
    assert encoded_size(np.frombuffer(data, np.uint8)) == (w, h)  # a message's uint8 array as well


def test_vslogs_own_encoder_and_a_header_alone() -> None:
    img = np.zeros((48, 64, 3), np.uint8)
    assert encoded_size(encode_image(img, "jpeg", 90)) == encoded_size(encode_image(img, "png", 3)) == (64, 48)
    assert encoded_size(png_of_zeros(100_000, 100_000, rows=1)) == (100_000, 100_000)  # no pixel needed


@settings(max_examples=200, deadline=None)
@given(fmt=st.sampled_from(sorted(FORMATS)), cut=st.integers(0, 400), flip=st.integers(0, 400),
       seed=st.integers(0, 2**32 - 1))
def test_cut_or_damaged_headers_never_raise(fmt: str, cut: int, flip: int, seed: int) -> None:
    """A header cut anywhere, or with a byte changed, gives a size or None: never an exception,
    never a size that decoding would contradict (when the damaged frame still decodes)."""
    rng = np.random.default_rng(seed)
    data = bytearray(_encode(rng.integers(0, 256, (30, 40, 3), dtype=np.uint8), fmt))
    if flip < len(data):
        data[flip] ^= int(rng.integers(1, 256))
    data = data[: max(cut, 1)] if cut < len(data) else data
    size = encoded_size(bytes(data))
    assert size is None or (isinstance(size, tuple) and len(size) == 2)
    if size is not None and 0 not in size and size[0] * size[1] <= 4096 * 4096:
        decoded = cv2.imdecode(np.frombuffer(bytes(data), np.uint8), cv2.IMREAD_UNCHANGED)
        assert decoded is None or (decoded.shape[1], decoded.shape[0]) == size


def test_not_an_image() -> None:
    for data in (b"", b"\x89PNG\r\n\x1a\n", b"\xff\xd8", b"\xff\xd8\xff\xda\x00\x08", b"GIF89a" + bytes(20),
                 b"\xff\xd8\xff\xe0\x00\x01"):
        assert encoded_size(data) is None, data
