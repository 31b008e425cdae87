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


LABEL_FONT = cv2.FONT_HERSHEY_SIMPLEX
LABEL_SCALE = 0.45
LABEL_BOX = (250, 250, 245)  # a light box: dark text on it reads on wood, cloth or a dark object
LABEL_TEXT = (20, 20, 20)


def _label_boxes(masks: list[np.ndarray], captions: list[str], shape: tuple[int, int]) -> list[tuple | None]:
    """Per caption its box ``(x0, y0, x1, y1)`` and line height: above the object if there is room,
    else below it, kept inside the image and moved down past boxes already placed (no overlap)."""
    H, W = shape
    placed: list[tuple[int, int, int, int]] = []
    out: list[tuple | None] = []
    for m, text in zip(masks, captions):
        ys, xs = np.nonzero(m)
        if len(xs) == 0:
            out.append(None)
            continue
        lines = text.split("\n")
        sizes = [cv2.getTextSize(line, LABEL_FONT, LABEL_SCALE, 1) for line in lines]
        line_h = max(h + base for (_, h), base in sizes) + 2
        w = max(tw for (tw, _), _ in sizes) + 6
        h = line_h * len(lines) + 4
        x0 = int(np.clip(xs.min(), 0, max(W - w, 0)))
        y0 = int(ys.min()) - h - 2
        if y0 < 0:
            y0 = min(int(ys.max()) + 2, max(H - h, 0))
        for _ in range(len(placed) + 1):  # step past overlapping boxes
            hit = next((b for b in placed if x0 < b[2] and b[0] < x0 + w and y0 < b[3] and b[1] < y0 + h), None)
            if hit is None:
                break
            y0 = hit[3] + 1 if hit[3] + 1 + h <= H else max(hit[1] - h - 1, 0)
        box = (x0, y0, x0 + w, y0 + h)
        placed.append(box)
        out.append((box, line_h, lines))
    return out


def overlay(rgb: np.ndarray, masks: list[np.ndarray], captions: list[str], alpha: float = 0.0) -> np.ndarray:
    """The image with each mask outlined in its own colour and captioned (e.g. ``mug-2: mug .71 pot
    .29``) in dark text on a light, colour-framed box. The objects keep their own colours (an
    outline, not a tint: a tint would change what a reader takes the object's colour to be); only
    ``alpha > 0`` tints the masks."""
    img = rgb.astype(np.float32).copy()
    if alpha > 0:
        for k, m in enumerate(masks):
            img[m] = (1 - alpha) * img[m] + alpha * np.array(_colour(k), dtype=np.float32)
    img = np.clip(img, 0, 255).astype(np.uint8)
    for k, m in enumerate(masks):
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, _colour(k), 2)
    for k, placed in enumerate(_label_boxes(masks, captions, img.shape[:2])):
        if placed is None:
            continue
        (x0, y0, x1, y1), line_h, lines = placed
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), LABEL_BOX, -1)
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), _colour(k), 1)
        for n, line in enumerate(lines):
            cv2.putText(img, line, (x0 + 3, y0 + 2 + line_h * (n + 1) - 4), LABEL_FONT, LABEL_SCALE, LABEL_TEXT, 1,
                        cv2.LINE_AA)
    return img


def write_png(path: str, rgb: np.ndarray) -> None:
    """Write an RGB image as PNG atomically (a temporary file renamed into place)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode {path}")
    atomic_write(path, buf.tobytes())
