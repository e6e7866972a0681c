"""Whether an image file is complete, told from its bytes before any decoder
sees them.

A file cut short (an interrupted copy, a camera that lost power) is the
usual damage. Decoders meet it in ways that break travrs's contract: OpenCV
before 4.11 decodes a truncated JPEG, grey-padded, without an error, and
every OpenCV lets libjpeg, libpng, libtiff and its own loaders print lines
to stderr before it gives up. So :func:`refuse_truncated` looks at the bytes
first and raises one ``ValueError`` that says what is missing.

* BMP (uncompressed or bit-field), PNM (``P4``, ``P5``, ``P6``), WebP and TIFF
  (the first image's strips or tiles) state how many bytes they need; a file
  with fewer is refused, without decoding anything.
* JPEG and PNG do not; a complete file ends with its last marker (JPEG's EOI,
  PNG's IEND chunk). One that does not (truncated, or with bytes appended
  after the image, which some cameras write) is decoded by PIL, which tells
  the two apart.
* Any other file, or a header this module does not follow (a compressed
  BMP, BigTIFF, ASCII PNM), is left to the decoder.
"""

from __future__ import annotations

import io
import re
import struct
from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from ._messages import one_line


class TruncatedImageError(ValueError):
    """An image file cut short (a ``ValueError``, so callers that catch
    those need not know it)."""

#: What a complete PNG holds, last: its IEND chunk (length 0, type, CRC).
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"

#: Formats by their first bytes, as far as a file cut within them can be told.
_SIGNATURES = (
    ("JPEG", b"\xff\xd8\xff"),
    ("PNG", b"\x89PNG\r\n\x1a\n"),
    ("TIFF", b"II*\x00"),
    ("TIFF", b"MM\x00*"),
    ("RIFF file (WebP?)", b"RIFF"),
)


def refuse_truncated(p: Path, buf: np.ndarray) -> None:
    """Raises :class:`TruncatedImageError` naming ``p`` when the file's bytes ``buf`` are an
    image cut short (see the module's text for which formats are checked and
    how); returns when they are complete or their format is not checked.
    The file is read through a view, not copied: a whole copy is made only
    for a PNG whose IEND is not in its last 4 KiB, and for PIL's decode of a
    JPEG that does not end with EOI."""
    data = buf.data.cast("B")  # the array's own buffer: no copy
    head, tail = bytes(data[:12]), bytes(data[-4096:])
    for what, sig in _SIGNATURES:
        if 2 <= len(data) < len(sig) and sig.startswith(head):
            raise TruncatedImageError(f"{p}: a truncated {what} (the file has only {len(data)} bytes)")
    needed = _declared_size(data)
    if needed is not None and len(data) < needed[1]:
        raise TruncatedImageError(f"{p}: a truncated {needed[0]} ({len(data)} bytes, where its header implies at least {needed[1]})")
    if head.startswith(_SIGNATURES[1][1]) and _PNG_END not in tail and buf.tobytes().rfind(_PNG_END) < 0:
        raise TruncatedImageError(f"{p}: a truncated PNG (it has no IEND chunk)")
    if head.startswith(b"\xff\xd8") and not tail[-64:].rstrip(b"\x00").endswith(b"\xff\xd9"):
        _decode_jpeg_with_pil(p, buf.tobytes())


def _decode_jpeg_with_pil(p: Path, data: bytes) -> None:
    """A JPEG that does not end with its EOI marker is truncated, or has
    bytes after the image (some cameras append data): PIL's decoder tells
    the two apart. (EOI cannot be searched for, as PNG's IEND can: an EXIF
    thumbnail is a JPEG with its own.)"""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
    except Exception as e:  # PIL: "image file is truncated", "broken data stream", ...
        raise TruncatedImageError(f"{p}: a damaged or truncated JPEG ({type(e).__name__}: {one_line(e)})") from None


def _declared_size(data: "bytes | memoryview") -> Optional[Tuple[str, int]]:
    """(format name, the least number of bytes a complete file has) for the
    formats whose headers say it; ``None`` for any other file."""
    if data[:2] == b"BM":
        return "BMP", _bmp_size(data)
    if re.match(rb"P[456](\s|\Z)", data[:3]):
        return "PNM", _pnm_size(data)
    if data[:4] == b"RIFF" and len(data) < 12:
        return "RIFF file (WebP?)", 12
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "WebP", 8 + struct.unpack_from("<I", data, 4)[0]
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return "TIFF", _tiff_size(data)
    return None


def _bmp_size(data: "bytes | memoryview") -> int:
    """Bytes up to the end of the pixel rows of an uncompressed or bit-field
    BMP; the header's own length (which is all that can be checked) for
    compressed ones."""
    if len(data) < 18:
        return 18
    pixels_at, header = struct.unpack_from("<I", data, 10)[0], struct.unpack_from("<I", data, 14)[0]
    if len(data) < 14 + header:
        return 14 + header
    if header == 12:  # OS/2 BITMAPCOREHEADER
        width, height, _, bits = struct.unpack_from("<HHHH", data, 18)
        compression = 0
    elif header >= 40:
        width, height, _, bits, compression = struct.unpack_from("<iiHHI", data, 18)
    else:
        return 0  # not a header OpenCV reads either: its decoder decides
    if compression not in (0, 3, 6) or width <= 0 or bits == 0:  # RLE, embedded JPEG/PNG: sizes unknown
        return 14 + header
    return pixels_at + (width * bits + 31) // 32 * 4 * abs(height)


# Each alternative matches in one way only (one whitespace byte, or a whole
# comment line): nested quantifiers such as (?:\s+|#[^\n]*)* backtrack
# exponentially, and a valid PGM with a long '####' banner hung the check.
_PNM_GAP = rb"(?:\s|#[^\n]*\n)+"
_PNM_HEADER = re.compile(rb"P([456])(" + _PNM_GAP + rb")(\d+)(" + _PNM_GAP + rb")(\d+)")
_PNM_MAXVAL = re.compile(rb"(" + _PNM_GAP + rb")(\d+)")
#: What a PNM header cut short looks like: its fields so far, to the end of the file.
_PNM_PARTIAL = re.compile(rb"P[456](?:\s|\d|#[^\n]*(?:\n|\Z))*\Z")


def _pnm_size(data: "bytes | memoryview") -> int:
    """Bytes of a binary PBM/PGM/PPM: its header, one whitespace byte, and
    the raster (1 bit a pixel in rows of whole bytes, or 1 or 2 bytes a
    sample by maxval)."""
    m = _PNM_HEADER.match(data, 0, 256)
    if m is not None and m.group(1) == b"4":
        return m.end() + 1 + (int(m.group(3)) + 7) // 8 * int(m.group(5))
    mv = _PNM_MAXVAL.match(data, m.end(), m.end() + 256) if m is not None else None
    if m is None or mv is None:
        # A header that runs to the end of the file was cut short; any other is the decoder's to judge.
        return len(data) + 1 if _PNM_PARTIAL.match(data) else 0
    sample = 1 if int(mv.group(2)) < 256 else 2
    return mv.end() + 1 + int(m.group(3)) * int(m.group(5)) * sample * (3 if m.group(1) == b"6" else 1)


#: TIFF tags of the first image's data: (offsets, byte counts) of strips, of tiles.
_TIFF_DATA_TAGS = ((273, 279), (324, 325))
#: Bytes per value of the TIFF 6.0 field types 1–13 (index 0 unused).
_TIFF_TYPE_SIZES = (0, 1, 1, 2, 4, 8, 1, 1, 2, 4, 8, 4, 8, 4)


def _tiff_size(data: "bytes | memoryview") -> int:
    """Bytes up to the end of the first image directory, of every value it
    stores elsewhere in the file, and of every strip or tile it points to
    (classic TIFF; OpenCV reads the first image)."""
    order = "<" if data[:2] == b"II" else ">"
    if len(data) < 8:
        return 8
    ifd = struct.unpack_from(order + "I", data, 4)[0]
    if len(data) < ifd + 2:
        return ifd + 2
    n = struct.unpack_from(order + "H", data, ifd)[0]
    end = ifd + 2 + 12 * n + 4
    if len(data) < end:
        return end
    values = {}
    for i in range(n):
        tag, kind, count, inline = struct.unpack_from(order + "HHI4s", data, ifd + 2 + 12 * i)
        size = count * _TIFF_TYPE_SIZES[kind] if kind < len(_TIFF_TYPE_SIZES) else 0
        at = 0 if size <= 4 else struct.unpack_from(order + "I", inline)[0]
        end = max(end, at + size)
        if len(data) < at + size:
            return end
        if kind in (3, 4) and any(tag in pair for pair in _TIFF_DATA_TAGS):
            raw = inline if size <= 4 else data
            values[tag] = np.frombuffer(raw, np.dtype(order + ("u2" if kind == 3 else "u4")), count, at).astype(np.int64)
    for offsets, counts in _TIFF_DATA_TAGS:
        if offsets in values and counts in values and 0 < len(values[offsets]) == len(values[counts]):
            end = max(end, int((values[offsets] + values[counts]).max()))
    return end
