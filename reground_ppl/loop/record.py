"""Pictures of a closed-loop run: the table with labelled anchors, and the arm's motion as a GIF.

:func:`anchors_picture` draws the last perceived frame with each percept's anchor id and labels
(the anchoring system's current belief, so a revised label shows as revised). :class:`Recorder`
hooks the robot's ``frame_callback`` and renders a small frame every ~0.1 simulated seconds while
the arm moves; :meth:`Recorder.gif` writes them as an animated GIF (Pillow, which matplotlib
brings).
"""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np

__all__ = ["anchors_picture", "Recorder", "truth_rows"]


def anchors_picture(loop, title: str | None = None) -> np.ndarray:
    """The last frame with every percept outlined and captioned ``id`` + its top labels."""
    import cv2

    from ..perception.draw import overlay

    obs, step = loop.last_observations, loop.last_step
    masks, captions = [], []
    for o, aid in zip(obs, step.assignment if step else []):
        rec = loop.anchoring.anchors.get(aid)
        if rec is None:
            continue
        labels = rec.labels()
        masks.append(o.mask)
        captions.append(aid + "\n" + " ".join(f"{c} {p:.2f}" for c, p in list(labels.items())[:2]))
    img = overlay(loop.last_frame.rgb, masks, captions)
    if title:
        cv2.putText(img, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return img


class Recorder:
    """Collects small renders of the world while the robot moves (``robot.frame_callback``).

    :param scale: image size relative to the perception camera (same pose and field of view).
    :param every: keep one frame in ``every`` callbacks (the robot calls about 10 per simulated s).
    :param limit: at most this many frames (a long task is subsampled, not truncated).
    """

    def __init__(self, world, robot, scale: float = 0.5, every: int = 2, limit: int = 240):
        from ..perception.camera import Camera

        cam: Camera = world.camera
        self.camera = replace(cam, width=int(cam.width * scale), height=int(cam.height * scale))
        self.world, self.robot = world, robot
        self.every, self.limit = max(1, int(every)), int(limit)
        self.frames: list[np.ndarray] = []
        self._calls = 0
        robot.frame_callback = self

    def __call__(self) -> None:
        self._calls += 1
        if self._calls % self.every:
            return
        if len(self.frames) >= self.limit:  # keep every other frame, halve the rate
            self.frames = self.frames[::2]
            self.every *= 2
        from ..perception.sim import Lighting

        self.frames.append(self.world.render(Lighting(shadow=False), camera=self.camera, noise=False).rgb)

    def gif(self, path: str, ms_per_frame: int = 100) -> int:
        """Write the frames as an animated GIF (atomically); returns the number of frames."""
        from PIL import Image

        from ..files import atomic_write

        if not self.frames:
            return 0
        images = [Image.fromarray(f) for f in self.frames]
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=ms_per_frame, loop=0)
        atomic_write(path, buf.getvalue())
        return len(images)


def truth_rows(loop, matching: dict[str, str]) -> list[dict]:
    """Checking only (``--with-truth``): every object's true category and resting position, the
    anchor it is tracked as and whether the gripper holds it (lifted off the table)."""
    from .tasks import LIFTED

    world = loop.world
    rows = []
    for t in world.truth():
        z = world.pose4(t.id)[2]
        held = bool(z > LIFTED)
        rows.append({**t.to_json(), "anchor": loop.held if held and loop.held else matching.get(t.id),
                     "held": held})
    return rows
