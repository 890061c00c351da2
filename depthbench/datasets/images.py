"""Decoding image files without tracebacks or decoder noise.

Every image the tool reads from a user's files goes through :func:`decode_image` or
:func:`read_image`: an empty, truncated or foreign file is one
:class:`~depthbench.core.errors.InputError` naming the file (and frame), OpenCV's own exceptions
(``cv2.error: !buf.empty()``) never escape, and what libpng or OpenCV print while decoding
(``libpng warning: iCCP: known incorrect sRGB profile``, ``[ WARN:0] ... imread_``) is captured,
not printed beside the error; its first line goes into the error message instead.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from depthbench.core.errors import InputError
from depthbench.core.io import capture_native_stderr, read_file_bytes

__all__ = ["decode_image", "read_image", "read_file_bytes"]


def decode_image(data: bytes, flags: int, where: str | os.PathLike, *, what: str = "image",
                 frame: int | None = None) -> np.ndarray:
    """``cv2.imdecode(data, flags)`` that raises one InputError instead of failing or printing.

    Args:
        data: the encoded file (PNG, JPEG, PGM, ...).
        flags: OpenCV ``IMREAD_*`` flags.
        where: the file (or container) named in the error.
        what: what the image is, for the message ("image", "depth image", ...).
        frame: the frame number, named in the message when given.
    Returns:
        the decoded array as OpenCV returns it (BGR order for colour).
    """
    prefix = "" if frame is None else f"frame {frame}: "
    if len(data) == 0:
        raise InputError(where, f"{prefix}empty file, expected an encoded {what}")
    buf = np.frombuffer(data, dtype=np.uint8)
    image, native, reason = _decode(buf, flags, alone=False)
    if image is None and native.shared:
        # another thread's decoder printed beside this one's: decode again alone, so that the
        # message quotes this file's complaint
        image, native, reason = _decode(buf, flags, alone=True)
    if image is None:
        said = native.first_line or reason
        detail = f"; the decoder said: {said}" if said else ""
        raise InputError(where, f"{prefix}cannot decode the {what} (truncated, damaged or not an image{detail})")
    return image


def _decode(buf: np.ndarray, flags: int, *, alone: bool):
    """(image or None, what the decoder printed, OpenCV's exception text or "")."""
    with capture_native_stderr(alone=alone) as native:
        try:
            image = cv2.imdecode(buf, flags)
        except cv2.error as exc:
            image, reason = None, str(exc).strip().splitlines()[-1] if str(exc).strip() else "cv2.error"
        else:
            reason = ""
    return image, native, reason


def read_image(path: str | os.PathLike, flags: int, *, what: str = "image", frame: int | None = None) -> np.ndarray:
    """Read and decode an image file (see :func:`decode_image`)."""
    return decode_image(read_file_bytes(path, what=f"{what} file"), flags, path, what=what, frame=frame)
