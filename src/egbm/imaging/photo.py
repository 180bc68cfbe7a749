"""Reading and validating a specimen photograph."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_bit_depth(path: Path) -> int | None:
    """Bit depth from a PNG's IHDR chunk (Pillow silently narrows 16-bit RGB to 8 bits)."""
    with open(path, "rb") as fh:
        head = fh.read(33)
    if len(head) >= 26 and head[:8] == _PNG_SIGNATURE and head[12:16] == b"IHDR":
        return head[24]
    return None


class _DeepImage(Exception):
    def __init__(self, bits: int):
        super().__init__(bits)
        self.bits = bits


def _tiff_bit_depth(im) -> int | None:
    """Largest BitsPerSample of a TIFF (Pillow also narrows 16-bit RGB TIFFs to 8 bits)."""
    tags = getattr(im, "tag_v2", None)
    if tags is None:
        return None
    bits = tags.get(258)
    if bits is None:
        return None
    return int(max(bits)) if isinstance(bits, tuple | list) else int(bits)


def read_photo(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit sRGB photograph.

    Parameters
    ----------
    path : path-like
        PNG, JPEG, TIFF or any format Pillow reads, 8 bits per channel, RGB (an opaque RGBA
        or a palette image is accepted and converted).

    Returns
    -------
    rgb : (H, W, 3) uint8 ndarray

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file is unreadable or truncated, is grayscale, has 16 bits per channel, has a
        transparent alpha channel, or is smaller than 2 x 2 pixels. The message names the file,
        what was found and what is expected.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"photo {path}: no such file")
    expected = "an 8-bit sRGB colour image (PNG, JPEG or TIFF)"
    depth = _png_bit_depth(path)
    if depth is not None and depth > 8:
        raise ValueError(f"photo {path}: {depth}-bit PNG; expected {expected}")
    try:
        with Image.open(path) as im:
            tiff_bits = _tiff_bit_depth(im)
            if tiff_bits is not None and tiff_bits > 8:
                raise _DeepImage(tiff_bits)
            im.load()
            mode = im.mode
            if mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
                mode = im.mode
            data = np.asarray(im)
    except _DeepImage as exc:
        raise ValueError(f"photo {path}: {exc.bits}-bit TIFF; expected {expected}") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise ValueError(f"photo {path}: unreadable or truncated image ({exc}); expected {expected}") \
            from exc
    if mode in ("L", "LA", "1") or data.ndim == 2 and mode not in ("I;16", "I", "F"):
        raise ValueError(f"photo {path}: grayscale image (mode {mode}); expected {expected}; "
                         "the b* channel is needed to separate K-feldspar from plagioclase")
    if mode in ("I;16", "I;16B", "I;16L", "I", "F") or data.dtype != np.uint8:
        raise ValueError(f"photo {path}: {data.dtype} pixels (mode {mode}); expected {expected}")
    if mode == "RGBA":
        if np.any(data[..., 3] != 255):
            raise ValueError(f"photo {path}: RGBA with transparent pixels; expected {expected}")
        data = data[..., :3]
    elif mode != "RGB":
        raise ValueError(f"photo {path}: unsupported colour mode {mode}; expected {expected}")
    if data.shape[0] < 2 or data.shape[1] < 2:
        raise ValueError(f"photo {path}: {data.shape[1]} x {data.shape[0]} px; expected at least 2 x 2")
    rgb = np.ascontiguousarray(data)
    if np.array_equal(rgb[..., 0], rgb[..., 1]) and np.array_equal(rgb[..., 1], rgb[..., 2]):
        raise ValueError(f"photo {path}: grayscale content (R = G = B everywhere); expected {expected}; "
                         "the b* channel is needed to separate K-feldspar from plagioclase")
    return rgb
