"""Checks on an image file's bytes before and after decoding: size from the header, truncation.

OpenCV decodes a truncated JPEG without a word to the caller (the missing rows come out
grey) and decodes any size it is given (a 389 KB PNG of 20000 x 20000 pixels takes 1.2 GB).
So every frame's bytes are looked at first: :func:`header_size` reads (W, H) from the
header of PNG, JPEG, BMP and WebP files without decoding, and :func:`truncation` says why
a PNG or JPEG file is cut short, if it is.
"""

from __future__ import annotations

import struct

# Frames larger than this are refused unless the user raises it (``--max-pixels``): 8K UHD
# is 33 MP; 50 MP decodes to 150 MB per BGR frame.
DEFAULT_MAX_PIXELS = 50_000_000

_PNG = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers that carry the size (all SOFn but DHT, JPG and DAC).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def header_size(data: bytes) -> tuple[int, int] | None:
    """(W, H) pixels from the file header, or None for a format or header not understood."""
    try:
        if data.startswith(_PNG) and data[12:16] == b"IHDR":
            return struct.unpack(">II", data[16:24])
        if data.startswith(b"\xff\xd8"):
            return _jpeg_size(data)
        if data.startswith(b"BM") and len(data) >= 26:
            w, h = struct.unpack("<ii", data[18:26])
            return abs(w), abs(h)
        if data.startswith(b"RIFF") and data[8:12] == b"WEBP":
            return _webp_size(data)
    except struct.error:
        return None
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            pos += 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if marker in _SOF:
            h, w = struct.unpack(">HH", data[pos + 5 : pos + 9])
            return w, h
        if marker in (0xDA, 0xD9):  # scan data or end before any frame header
            return None
        pos += 2 + length
    return None


def _webp_size(data: bytes) -> tuple[int, int] | None:
    chunk = data[12:16]
    if chunk == b"VP8X":
        w = int.from_bytes(data[24:27], "little") + 1
        h = int.from_bytes(data[27:30], "little") + 1
        return w, h
    if chunk == b"VP8 ":
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    if chunk == b"VP8L":
        bits = int.from_bytes(data[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    return None


def truncation(data: bytes) -> str | None:
    """Why a PNG or JPEG file is incomplete (None when it is whole, or another format)."""
    if data.startswith(_PNG):
        return None if b"IEND" in data[-64:] else "the PNG file is cut short (no IEND chunk)"
    if data.startswith(b"\xff\xd8"):
        # The end-of-image marker must follow the last scan; an EXIF thumbnail has its own.
        sos = data.rfind(b"\xff\xda")
        if sos < 0 or data.find(b"\xff\xd9", sos) < 0:
            return "the JPEG file is cut short (no end-of-image marker)"
    return None
