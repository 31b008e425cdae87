"""``reground perceive``: render a seeded kitchen table, perceive it, anchor it, print the scene."""

from __future__ import annotations

import argparse
import os

from ..errors import Errors, SimulationError

__all__ = ["HELP", "MAX_FRAMES", "add_arguments", "perceive_scene", "run"]

HELP = "render a seeded simulated table (pybullet), perceive and anchor it, print the scene"

MAX_FRAMES = 50


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the command's options to the sub-command parser ``p``."""
    p.add_argument("--scene-seed", type=int, default=0, help="seed of the simulated scene (0 … 2**32-1)")
    p.add_argument("--objects", type=int, default=6, help="number of objects on the table (1 … 12)")
    p.add_argument("--frames", type=int, default=3,
                   help=f"frames perceived and fused by the anchoring system (1 … {MAX_FRAMES})")
    p.add_argument("--out", default=None, help="directory for PNGs: rgb, segmentation, anchors overlaid")
    p.add_argument("--json", action="store_true", help="print the scene as one JSON document (docs/guide/scene-format.md)")
    p.add_argument("--with-truth", action="store_true", help="add the simulated ground truth and the matching")


def _validate(args: argparse.Namespace) -> None:
    from ..perception.requests import check_request

    check_request(args.objects, args.scene_seed)
    if not 1 <= args.frames <= MAX_FRAMES:
        raise SimulationError(Errors.M004.format(n=args.frames, max=MAX_FRAMES))
    if args.out is not None:
        if os.path.exists(args.out) and not os.path.isdir(args.out):
            raise SimulationError(Errors.M005.format(path=args.out))
        parent = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(parent):
            raise SimulationError(Errors.M006.format(path=args.out))
        from ..files import check_writable

        check_writable(args.out, kind="dir")  # before any work: a probe file, not os.access


def perceive_scene(seed: int, n_objects: int, frames: int = 3):
    """Render, perceive and anchor a static seeded scene: ``(scene, truth rows, last frame, observations, result)``."""
    import torch

    from ..anchoring.scene import parse_scene
    from ..anchoring.system import AnchoringSystem
    from ..perception.pipeline import Perceiver, truth_of
    from ..perception.sim import Lighting, World, random_scene

    torch.set_num_threads(1)
    objects = random_scene(seed, n_objects)
    perceiver = Perceiver()
    system = AnchoringSystem(perceiver.model.categories)
    with World(perceiver.camera, noise_seed=seed) as world:
        for o in objects:
            world.add(o)
        for k in range(frames):
            frame = world.render(Lighting())
            obs = perceiver.perceive(frame.rgb, frame.depth, t=0.2 * k, seed=k)
            result = system.step(obs, 0.2 * k)
    scene = system.scene()
    parse_scene(scene.to_json())  # the output must be a valid scene document (CONTRACT.md)
    matched: dict[str, str] = {}
    for o, aid in zip(obs, result.assignment):
        i = truth_of(o.mask, frame.truth)
        if i is not None and frame.objects[i].id not in matched and aid in system.anchors:
            matched[frame.objects[i].id] = aid
    truth = [{**t.to_json(), "anchor": matched.get(t.id)} for t in frame.objects]
    return scene, truth, frame, obs, result, system


def run(args: argparse.Namespace) -> int:
    """Run the command on the parsed ``args``; returns the exit code."""
    from . import print_json

    _validate(args)
    scene, truth, frame, obs, result, system = perceive_scene(args.scene_seed, args.objects, args.frames)
    doc = scene.to_json()
    if args.with_truth:
        doc["truth"] = truth
    if args.out is not None:
        _write_pngs(args.out, frame, obs, result, system)
    if args.json:
        print_json(doc)
        return 0
    print(f"scene-seed {args.scene_seed}: {len(scene.anchors)} anchors from {args.objects} objects")
    for a in scene.anchors:
        labels = " ".join(f"{c} {p:.2f}" for c, p in a.top_labels())
        colour = max(a.attribute("color").items(), key=lambda kv: kv[1])[0] if a.color else "-"
        size = max(a.attribute("size").items(), key=lambda kv: kv[1])[0] if a.size else "-"
        x, y, z = a.position
        print(f"  {a.id:<12} ({x:.3f}, {y:.3f}, {z:.3f})  {labels:<32} {colour:<8} {size}")
    if args.with_truth:
        print("truth:")
        for t in truth:
            x, y, z = t["position"]
            print(f"  {t['id']:<8} {t['category']:<8} {t['color']:<8} {t['size']:<6} ({x:.3f}, {y:.3f}, {z:.3f}) → {t['anchor']}")
    return 0


def _write_pngs(out: str, frame, obs, result, system) -> None:
    from ..perception.draw import overlay, segmentation_image, write_png

    masks = [o.mask for o in obs]
    captions = []
    for aid in result.assignment:
        labels = system.anchors[aid].labels() if aid in system.anchors else {}
        captions.append(aid + "\n" + " ".join(f"{c} {p:.2f}" for c, p in list(labels.items())[:2]))
    images = {"rgb.png": frame.rgb, "segmentation.png": segmentation_image(frame.rgb.shape[:2], masks),
              "anchors.png": overlay(frame.rgb, masks, captions)}
    from ..files import output_dir

    with output_dir(out) as tmp:  # the three pictures appear together or not at all
        for name, img in images.items():
            write_png(os.path.join(tmp, name), img)
