"""Cheap image checks: size from the PNG/JPEG header, without decoding pixels.

``image_size(path) -> (width, height)``; raises ``ValueError`` if the file is
not a PNG or JPEG whose header can be parsed.
"""

from __future__ import annotations

import struct
from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers carry the size (not DHT C4, JPG C8, DAC CC).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _png_size(head: bytes) -> tuple[int, int]:
    if len(head) < 24 or head[12:16] != b"IHDR":
        raise ValueError("PNG without an IHDR header")
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def _jpeg_size(path: Path) -> tuple[int, int]:
    with open(path, "rb") as f:
        data = f.read(1 << 20)
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            raise ValueError("corrupt JPEG marker stream")
        marker = data[i + 1]
        if marker == 0xFF:
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2:i + 4])
        if marker in _SOF:
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return int(w), int(h)
        i += 2 + length
    raise ValueError("JPEG without a start-of-frame header")


def image_size(path: Path | str) -> tuple[int, int]:
    """``(width, height)`` read from the header of a PNG or JPEG file."""
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(32)
    if head.startswith(PNG_SIGNATURE):
        return _png_size(head)
    if head[:2] == b"\xff\xd8":
        return _jpeg_size(path)
    raise ValueError("neither a PNG nor a JPEG file")
