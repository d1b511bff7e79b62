"""sensor_msgs/Image and CompressedImage to an RGB array (pure: numpy and OpenCV, no rclpy).

Works on rclpy and rosbags messages alike (fields ``height, width, encoding, step, data`` or ``format,
data``). An encoding it cannot read raises ``ImageDecodeError`` naming the encoding.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ImageDecodeError", "decode_image"]

# encoding -> (channels, numpy dtype, OpenCV conversion to RGB or None)
_RAW = {
    "rgb8": (3, np.uint8, None), "bgr8": (3, np.uint8, "COLOR_BGR2RGB"),
    "rgba8": (4, np.uint8, "COLOR_RGBA2RGB"), "bgra8": (4, np.uint8, "COLOR_BGRA2RGB"),
    "mono8": (1, np.uint8, "COLOR_GRAY2RGB"), "8uc1": (1, np.uint8, "COLOR_GRAY2RGB"),
    "mono16": (1, np.uint16, "COLOR_GRAY2RGB"), "16uc1": (1, np.uint16, "COLOR_GRAY2RGB"),
    "8uc3": (3, np.uint8, "COLOR_BGR2RGB"),
    "bayer_rggb8": (1, np.uint8, "COLOR_BayerBG2RGB"), "bayer_bggr8": (1, np.uint8, "COLOR_BayerRG2RGB"),
    "bayer_gbrg8": (1, np.uint8, "COLOR_BayerGR2RGB"), "bayer_grbg8": (1, np.uint8, "COLOR_BayerGB2RGB"),
}


class ImageDecodeError(ValueError):
    """An image message that cannot be read (the message says which field and why)."""


def _bytes(data: Any) -> np.ndarray:
    return np.frombuffer(bytes(data), dtype=np.uint8) if not isinstance(data, np.ndarray) else data.view(np.uint8)


def decode_image(msg: Any) -> np.ndarray:
    """HxWx3 uint8 RGB of an Image or CompressedImage message."""
    import cv2

    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        buffer = _bytes(msg.data)
        bgr = cv2.imdecode(buffer, cv2.IMREAD_COLOR) if buffer.size else None
        if bgr is None:
            raise ImageDecodeError(f"CompressedImage: field 'data' ({buffer.size} bytes, format "
                                   f"'{msg.format}') is not a JPEG/PNG image OpenCV can decode")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    encoding = str(msg.encoding).lower()
    if encoding not in _RAW:
        raise ImageDecodeError(f"Image: field 'encoding' is '{msg.encoding}'; readable: {', '.join(sorted(_RAW))}")
    channels, dtype, conversion = _RAW[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    buffer = _bytes(msg.data)
    if height == 0 or width == 0 or step < width * channels * itemsize or buffer.size < height * step:
        raise ImageDecodeError(f"Image: {width}x{height} {encoding} needs step >= {width * channels * itemsize} "
                               f"and {height} rows of it; got step {step}, {buffer.size} bytes in 'data'")
    rows = buffer[:height * step].reshape(height, step)[:, :width * channels * itemsize]
    pixels = rows.copy().view(dtype)
    if itemsize > 1 and bool(getattr(msg, "is_bigendian", 0)) == np.little_endian:  # other byte order
        pixels = pixels.byteswap()
    pixels = pixels.reshape(height, width, channels)
    if dtype == np.uint16:
        pixels = (pixels >> 8).astype(np.uint8)  # 16-bit grey to its upper byte: the segmenter reads 8 bits
    if conversion is None:
        return np.ascontiguousarray(pixels)
    return cv2.cvtColor(pixels if channels > 1 else pixels[:, :, 0], getattr(cv2, conversion))
