"""Make the README's picture from a showcase run: the table before and after the two instructions.

    reground demo --out /tmp/demo && python docs/showcase_figure.py /tmp/demo

Crops ``before.png`` and ``after-place.png`` (``reground demo``'s frames, the perceived anchors
with their top labels) to the objects and writes them side by side to
``docs/_static/showcase.png``: *pot-1* is perceived *pot 0.55 / mug 0.45* before, *mug 1.00* after
"drop it in front of the mug".
"""

from __future__ import annotations

import sys
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

BOX = (150, 80, 490, 370)  # the objects of the showcase table in the 640 x 480 frame


def main(argv: list[str]) -> int:
    """Write the picture; ``argv`` is the folder ``reground demo --out`` wrote."""
    if len(argv) != 1:
        print("usage: python docs/showcase_figure.py DEMO_DIR", file=sys.stderr)
        return 2
    demo = Path(argv[0])
    panels = [("before: pot 0.55 / mug 0.45", demo / "before.png"),
              ('after "drop it in front of the mug"', demo / "after-place.png")]
    crops = [Image.open(path).convert("RGB").crop(BOX) for _, path in panels]
    w, h = crops[0].size
    bar = 28
    font = ImageFont.load_default(size=16)
    out = Image.new("RGB", (2 * w + 10, h + bar), "white")
    draw = ImageDraw.Draw(out)
    for i, ((title, _), crop) in enumerate(zip(panels, crops)):
        out.paste(crop, (i * (w + 10), bar))
        draw.text((i * (w + 10) + 6, 5), title, fill="black", font=font)
    target = Path(__file__).resolve().parent / "_static" / "showcase.png"
    out.save(target, optimize=True)
    print(f"wrote {target} ({target.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
