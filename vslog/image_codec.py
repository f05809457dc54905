"""JPEG/PNG encoding of camera frames, shared by every sink that needs the bytes, and the size
of an encoded frame read from its header (:func:`encoded_size`: a reader checks it before it
decodes anything).

The MCAP log and the live Rerun stream both want JPEG frames; :meth:`Observation.encoded_image`
encodes each frame once per format and setting, whichever sink's worker thread asks first
(OpenCV releases the GIL while it encodes), and hands the same bytes to the other.
"""

from __future__ import annotations

import numpy as np


def encode_image(rgb: np.ndarray, fmt: str, param: int) -> bytes:
    """An image encoded as JPEG or PNG.

    Args:
        rgb: the image, uint8, RGB (H, W, 3) or grey (H, W).
        fmt: "jpeg" or "png".
        param: the JPEG quality 1-100, or the PNG compression 0-9.

    Raises:
        ValueError: an image of another type or shape, or another format.
    """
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


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: JPEG start-of-frame markers (baseline, extended, progressive, lossless; Huffman or arithmetic):
#: 0xC0-0xCF except DHT (0xC4), JPG (0xC8) and DAC (0xCC).
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_NO_LENGTH = frozenset([0x01, *range(0xD0, 0xD8)])  # TEM, RST0-7: markers without a segment


def encoded_size(data: bytes | memoryview | np.ndarray) -> tuple[int, int] | None:
    """``(width, height)`` of a PNG (its IHDR) or JPEG (its start-of-frame segment).

    Read from the header alone, no pixel decoded (OpenCV has no call for it: ``imdecode``
    allocates the whole frame first).

    Args:
        data: the encoded frame.

    Returns:
        The size, px, or None when ``data`` is neither format, or its header is cut or damaged.
    """
    b = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1).view(np.uint8)
    if b[:8].tobytes() == _PNG_SIGNATURE:
        if len(b) < 24 or b[12:16].tobytes() != b"IHDR":
            return None
        return _be(b[16:20]), _be(b[20:24])
    if b[:2].tobytes() != b"\xff\xd8":
        return None
    i, n = 2, len(b)
    while i + 4 <= n:
        if int(b[i]) != 0xFF:
            return None
        marker = int(b[i + 1])
        if marker == 0xFF:  # fill byte before a marker
            i += 1
            continue
        if marker in _JPEG_NO_LENGTH:
            i += 2
            continue
        length = _be(b[i + 2:i + 4])
        if length < 2:
            return None
        if marker in _JPEG_SOF:
            if length < 7 or i + 9 > n:
                return None
            return _be(b[i + 7:i + 9]), _be(b[i + 5:i + 7])
        if marker in (0xD9, 0xDA):  # end of image, start of scan: no frame header before the data
            return None
        i += 2 + length
    return None


def _be(b: np.ndarray) -> int:
    """A big-endian unsigned integer."""
    return int.from_bytes(b.tobytes(), "big")
