"""Pictures of what perception and anchoring saw: segmentation and anchor ids/labels overlaid."""

from __future__ import annotations


import cv2
import numpy as np

from ..files import atomic_write

__all__ = ["overlay", "segmentation_image", "write_png"]


def _colour(k: int) -> tuple[int, int, int]:
    """A distinct, stable colour per index (golden-ratio hues)."""
    h = int((k * 0.618033988749895 % 1.0) * 179)
    hsv = np.uint8([[[h, 200, 255]]])
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0])


def segmentation_image(shape: tuple[int, int], masks: list[np.ndarray]) -> np.ndarray:
    """Each percept's mask in its own colour on black (RGB uint8)."""
    out = np.zeros((*shape, 3), dtype=np.uint8)
    for k, m in enumerate(masks):
        out[m] = _colour(k)
    return out


def overlay(rgb: np.ndarray, masks: list[np.ndarray], captions: list[str], alpha: float = 0.45) -> np.ndarray:
    """The image with each mask tinted, outlined and captioned (e.g. ``mug-2: mug .71 pot .29``)."""
    img = rgb.astype(np.float32).copy()
    for k, m in enumerate(masks):
        img[m] = (1 - alpha) * img[m] + alpha * np.array(_colour(k), dtype=np.float32)
    img = np.clip(img, 0, 255).astype(np.uint8)
    for k, (m, text) in enumerate(zip(masks, captions)):
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, _colour(k), 1)
        ys, xs = np.nonzero(m)
        if len(xs) == 0:
            continue
        x, y = int(xs.min()), max(10, int(ys.min()) - 4)
        for line_no, line in enumerate(text.split("\n")):
            yy = y + 11 * line_no
            cv2.putText(img, line, (x, yy), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(img, line, (x, yy), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def write_png(path: str, rgb: np.ndarray) -> None:
    """Write an RGB image as PNG atomically (a temporary file renamed into place)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode {path}")
    atomic_write(path, buf.tobytes())
