"""Reading and writing images, RGB uint8 in and out.

OpenCV reads BGR; everything in travrs is RGB (the NumPy/PIL convention), so
these helpers convert at the boundary. Writes are atomic: the file is written
under a temporary name in the same folder and renamed, so an interrupted run
never leaves a half-written file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional, Union

import numpy as np

from ._messages import one_line
from ._truncation import refuse_truncated

__all__ = ["IMAGE_SUFFIXES", "PathLike", "UndecodableImageError", "read_image", "to_8bit", "read_label_image",
           "temp_file_for", "PartFile", "write_bytes_atomic", "write_text_atomic", "write_image", "list_images"]

PathLike = Union[str, "os.PathLike[str]"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")


class UndecodableImageError(ValueError):
    """A file OpenCV cannot decode at all (not an image, or a format it does
    not read): the case where another decoder's verdict can say more."""


def _cv2():
    import cv2

    return cv2


def read_image(path: PathLike) -> np.ndarray:
    """Reads an image file as an ``H×W×3`` uint8 RGB array.

    Grey images are expanded to three equal channels; an alpha channel is
    dropped; 16-bit images are scaled to 8 bits (:func:`to_8bit`); an EXIF orientation tag is
    applied (the image is turned as a viewer shows it).

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file exists but is not an image OpenCV can decode, or
            is cut short: a truncated BMP, PNM, WebP, TIFF, JPEG or PNG is
            refused before OpenCV sees it (OpenCV before 4.11 would decode
            a truncated JPEG, grey-padded, without an error, and its
            decoders print their own lines to stderr).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"image file not found: {p}")
    cv2 = _cv2()
    buf = np.fromfile(str(p), dtype=np.uint8)
    refuse_truncated(p, buf)
    try:
        # Any depth and colour kept (16-bit, grey), alpha dropped, and the EXIF
        # orientation applied as viewers do (IMREAD_UNCHANGED would ignore it:
        # a phone's portrait photo came out sideways).
        img = cv2.imdecode(buf, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR) if buf.size else None
    except cv2.error as e:  # e.g. a header announcing more pixels than OpenCV allows
        raise ValueError(f"{p}: OpenCV cannot decode this image ({one_line(e)})") from None
    if img is None:
        raise UndecodableImageError(f"{p}: not an image file that OpenCV can decode")
    if img.dtype == np.uint16:
        img = to_8bit(img)
    elif img.dtype != np.uint8:
        raise ValueError(f"{p}: unsupported pixel type {img.dtype}")
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[2] == 4:
        img = img[:, :, :3]
    return np.ascontiguousarray(img[:, :, ::-1])


def to_8bit(img: np.ndarray) -> np.ndarray:
    """16-bit values scaled to 8 bits, ``round(v · 255 / 65535)`` (one rule
    for image files and bag messages; files used to take ``v >> 8``, one
    grey level lower for some values)."""
    return ((img.astype(np.uint32) * 255 + 32767) // 65535).astype(np.uint8)


def read_label_image(path: PathLike) -> np.ndarray:
    """Reads a label or mask image as an ``H×W`` integer array, values untouched.

    Palette PNGs give their palette indices; grey images (8- or 16-bit, or
    grey stored as RGB/RGBA with equal channels) their grey values; 1-bit
    images 0/1.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: not a readable image, or one whose pixels are not one
            value each: colours (map them to class indices first), or
            floats.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"label file not found: {p}")
    labels = _read_label_image_with_pil(p)
    if labels is not None:
        return labels
    cv2 = _cv2()
    img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise UndecodableImageError(f"{p}: not an image file that OpenCV can decode")
    return img.astype(np.int32)


def _read_label_image_with_pil(p: Path) -> Optional[np.ndarray]:
    """:func:`read_label_image` by PIL (palette indices need PIL; OpenCV
    expands palettes to colour); None when PIL is not installed."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - PIL ships with matplotlib
        return None
    try:
        with Image.open(p) as im:
            mode = im.mode
            im.load()  # decode here: NumPy < 1.23 turns an error in np.asarray(im) into a 0-d object array
            arr = np.asarray(im)
    except Exception as e:  # PIL's UnidentifiedImageError, truncation (OSError), DecompressionBombError
        raise ValueError(f"{p}: not a readable label image ({type(e).__name__}: {one_line(e)})") from None
    if mode in ("P", "L", "I", "I;16", "I;16B", "I;16L", "1"):
        return arr.astype(np.int32)
    if mode in ("LA", "PA"):
        return arr[..., 0].astype(np.int32)
    if mode in ("RGB", "RGBA") and arr.ndim == 3:
        rgb = arr[..., :3]
        if np.array_equal(rgb[..., 0], rgb[..., 1]) and np.array_equal(rgb[..., 0], rgb[..., 2]):
            return rgb[..., 0].astype(np.int32)  # grey stored as colour
        raise ValueError(f"{p}: a colour label image ({mode} with distinct channels); expected one value per "
                         "pixel (palette or grey): map its colours to class indices first")
    raise ValueError(f"{p}: pixels of mode {mode!r} are not labels; expected a palette or grey image")


def _umask() -> int:
    """The process's umask, read without changing it where the system says
    (Linux: ``/proc/self/status``); elsewhere set and restored at once."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def temp_file_for(path: Path, suffix: str = ".part") -> tuple[int, str]:
    """A new temporary file ``.NAME.XXXX<suffix>`` in ``path``'s folder (made
    if missing), for writing ``path`` atomically: ``(fd, name)``. Its mode is
    that of a file the process creates, ``0o666`` less the umask, so that the
    renamed file is readable like any other (``mkstemp`` makes it ``0o600``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=str(path.parent))
    try:
        mode = 0o666 & ~_umask()
        if hasattr(os, "fchmod"):
            os.fchmod(fd, mode)
        else:  # pragma: no cover - Windows
            os.chmod(tmp, mode)
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    return fd, tmp


class PartFile:
    """The temporary file an output is written under, renamed onto the
    output only when the writing succeeded: readers never see a half-written
    file, and a run that fails or is interrupted leaves neither a part file
    nor a changed output.

    ``PartFile(path, suffix)`` makes the empty file ``.NAME.XXXX<suffix>``
    in ``path``'s folder (the folder made if missing; see
    :func:`temp_file_for`), closed, at :attr:`tmp`; whoever writes the output
    writes there (by name: OpenCV, rerun and torch open files themselves).
    :meth:`finish` then renames it onto ``path`` or deletes it. As a context
    manager it finishes on leaving the block: renamed after a normal exit,
    deleted after an exception (which goes on).

    Args:
        path: the output.
        suffix: the end of the temporary name, e.g. ``".part.mp4"`` for a
            writer that picks the format from the suffix.
    """

    def __init__(self, path: PathLike, suffix: str = ".part") -> None:
        self.path = Path(path)
        fd, tmp = temp_file_for(self.path, suffix)
        os.close(fd)
        self.tmp = Path(tmp)
        self.finished = False

    def finish(self, ok: bool = True, closing: Optional[Callable[[], None]] = None) -> Path:
        """Renames :attr:`tmp` onto ``path`` (``ok``) or deletes it; when the
        rename fails, deletes it too and raises. ``closing``, the writer's
        own close (which flushes what it holds), is called first, also when
        not ``ok``; if it raises, the file is deleted and its error goes on.
        Only the first call acts; returns ``path``."""
        if not self.finished:
            self.finished = True
            try:
                if closing is not None:
                    closing()
                if ok:
                    os.replace(self.tmp, self.path)
            finally:  # gone once renamed; otherwise (not ok, a failed close or rename) deleted
                self.tmp.unlink(missing_ok=True)
        return self.path

    def __enter__(self) -> "PartFile":
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.finish(exc_type is None)


def write_bytes_atomic(path: PathLike, data: bytes) -> Path:
    """Writes ``data`` to ``path`` through a temporary file and a rename."""
    with PartFile(path) as part:
        part.tmp.write_bytes(data)
    return part.path


def write_text_atomic(path: PathLike, text: str) -> Path:
    """Writes ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_image(path: PathLike, image: np.ndarray) -> Path:
    """Writes an RGB (``H×W×3``), grey or boolean (``H×W``) image atomically.

    The format follows the suffix (PNG, JPEG, ...). Boolean masks are written
    as 0/255.
    """
    p = Path(path)
    a = np.asarray(image)
    if a.dtype == bool:
        a = a.astype(np.uint8) * 255
    if a.dtype != np.uint8:
        raise TypeError(f"image: expected uint8 or bool, got {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 3:
        a = a[:, :, ::-1]
    elif a.ndim != 2:
        raise ValueError(f"image: expected shape (H, W, 3) or (H, W), got {a.shape}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"image: expected at least one pixel, got shape {a.shape}")
    cv2 = _cv2()
    suffix = p.suffix.lower() or ".png"
    try:
        ok, enc = cv2.imencode(suffix, np.ascontiguousarray(a))
    except cv2.error:
        ok = False
    if not ok:
        raise ValueError(f"{p}: OpenCV cannot encode images as {suffix}")
    return write_bytes_atomic(p, enc.tobytes())


def list_images(folder: PathLike) -> list[Path]:
    """The image files directly inside ``folder``, sorted by name."""
    d = Path(folder)
    if not d.is_dir():
        raise NotADirectoryError(f"not a folder: {d}")
    return sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
