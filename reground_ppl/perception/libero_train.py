r"""The LIBERO classifier's data and training: renders of scenes generated here from LIBERO's assets.

No evaluated task's scene or init state is used. Each training scene is a BDDL problem written by
:func:`scene_plan` from a seed: a table (LIBERO's kitchen tabletop arena, with or without the
wooden cabinet and the flat stove) or LIBERO's floor, and 3–6 objects drawn from the assets of the
standard suites (:data:`OBJECTS`; the black bowl five times as often as the others, the ramekin
and the milk carton thrice, the basket twice), each in its own random cell; in seven scenes of ten with a bowl,
the bowl rests on something: on the cookie box, a ramekin or the plate where the scene has them,
or (twice as likely, the fixture added where the scene has none) on the cabinet's top, in its
opened top drawer or on the stove's burner — set there after each reset, anywhere on the site
(robosuite's sampler places nothing on a fixture's site before the fixture stands), and left to
settle. The environment samples the objects' placements inside their cells (robosuite's placement
initializer, seeded) and a few no-op steps let them settle; the camera is jittered (±2 cm, ±2°)
and the lights' intensity (×0.6–1.3) and position are randomised before each render. Percepts are
segmented by the same perception that runs at test time
(:func:`~reground_ppl.perception.stacked.segment_stacked`, with each percept's support and base)
and labelled from the segmentation render — the simulator's mask is used here, to label training
data, and nowhere at test time: a percept is kept when one object covers ≥ 80 % of its pixels and
it covers ≥ 50 % of that object's visible pixels, or when it is the largest part (≥ 25 %) of an
object seen in parts (the stove's burner and panel, the basket's wall).

Training (:func:`train_libero_classifier`) fits the same network as the pybullet classifier
(:class:`~reground_ppl.perception.classifier.ClassifierNet`, :func:`~reground_ppl.perception.classifier.fit_network`) over LIBERO's categories
(:data:`CATEGORIES`, the vocabulary's nouns), its temperature on a validation split, the colour
model from the object names' colour words (the black bowl, the red mug, the white plate …)
starting from and regularised toward the shipped colour model (the regularisation's strength,
one of :data:`COLOUR_STRENGTHS`, chosen by 4-fold cross-validation over the training scenes:
LIBERO's "black" bowl renders a glossy mid-grey that the pybullet colour model calls gray or
white), and the nominal extents; the test
split (scenes of other seeds) gives top-1 / top-2 and the position error against MuJoCo's truth.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .attributes import COLOUR_WORDS, colour_features, geometry, hsv_histogram
from .libero import LIBERO_WORKSPACE, libero_category
from .stacked import segment_stacked

__all__ = ["OBJECTS", "CATEGORIES", "scene_bddl", "scene_plan", "render_libero_dataset", "train_libero_classifier",
           "NAME_COLOURS", "COLOUR_STRENGTHS"]

# the standard suites' movable objects (LIBERO asset names) and their category words
OBJECTS = ("akita_black_bowl", "plate", "cookies", "glazed_rim_porcelain_ramekin", "cream_cheese", "wine_bottle",
           "black_book", "chefmate_8_frypan", "moka_pot", "porcelain_mug", "red_coffee_mug", "white_yellow_mug",
           "ketchup", "butter", "chocolate_pudding", "alphabet_soup", "tomato_sauce", "milk", "orange_juice",
           "bbq_sauce", "salad_dressing", "basket")
FIXTURES = ("wooden_cabinet", "flat_stove")
CATEGORIES = tuple(sorted({libero_category(n) for n in OBJECTS + FIXTURES}))
# colour words the asset names carry (or their plain look), for the colour model; others unlabelled
NAME_COLOURS = {"akita_black_bowl": "black", "plate": "white", "glazed_rim_porcelain_ramekin": "white",
                "black_book": "black", "porcelain_mug": "white", "red_coffee_mug": "red", "white_yellow_mug": "white",
                "milk": "white", "ketchup": "red", "wooden_cabinet": "brown", "flat_stove": "black"}
COLOUR_STRENGTHS = (1e-2, 1e-3, 1e-4)
_STACKS = ("cookies", "glazed_rim_porcelain_ramekin", "plate")
# the fixtures' sites a bowl is set on after the reset (robosuite's sampler does not place an
# object on a fixture's site before the fixture itself stands): the cabinet's top, its opened top
# drawer, the stove's burner
_FIXTURE_SITES = {"wooden_cabinet": ("wooden_cabinet_1_top_side", "wooden_cabinet_1_top_region"),
                  "flat_stove": ("flat_stove_1_cook_region",)}
# how often each object is drawn, relative: the bowl (stacked on every kind of support in the
# benchmark) five times, the ramekin (a small bowl beside it) and the milk carton (a white box easily
# taken for another) thrice, the basket twice
_WEIGHTS = {"akita_black_bowl": 5.0, "glazed_rim_porcelain_ramekin": 3.0, "milk": 3.0, "basket": 2.0}


def scene_bddl(seed: int) -> str:
    """A random training scene as a BDDL problem (module docstring; :func:`scene_plan`'s first part)."""
    return scene_plan(seed)[0]


def scene_plan(seed: int) -> tuple[str, str | None]:
    """A random training scene: its BDDL problem and the fixture site (``None``: none) the bowl is
    set on after each reset (module docstring)."""
    rng = np.random.default_rng(seed)
    floor = rng.random() < 0.3
    target = "floor" if floor else "main_table"
    fixtures = [] if floor else [f for f in FIXTURES if rng.random() < 0.5]
    n = int(rng.integers(3, 7))
    weights = np.array([_WEIGHTS.get(o, 1.0) for o in OBJECTS])
    names = list(rng.choice(OBJECTS, size=n, replace=False, p=weights / weights.sum()))
    stack, site = None, None
    if "akita_black_bowl" in names and rng.random() < 0.7:
        under = [(None, o) for o in names if o in _STACKS]
        if not floor:  # on a fixture twice as often, the fixture added where the scene has none
            under += [(f, x) for f in FIXTURES for x in _FIXTURE_SITES[f]] * 2
        if under:
            fixture, what = under[int(rng.integers(len(under)))]
            if fixture is None:
                stack = what
            else:
                site = what
                fixtures = [f for f in FIXTURES if f in fixtures or f == fixture]
    # cells of 11 cm on the support's free part; one object a cell, its centre anywhere in ±2.5 cm
    xs = np.arange(-0.28, 0.17, 0.11) if not floor else np.arange(-0.22, 0.2, 0.11)
    ys = np.arange(-0.05 if "wooden_cabinet" in fixtures else -0.3, 0.34, 0.11)
    cells = [(x, y) for x in xs for y in ys]
    if "flat_stove" in fixtures:
        cells = [(x, y) for x, y in cells if not (x < -0.3 and y < 0.0)]
    order = rng.permutation(len(cells))
    regions, init = [], []
    placed = [o for o in names if not (o == "akita_black_bowl" and stack)]
    for k, obj in enumerate(placed):
        x, y = cells[order[k % len(cells)]]
        regions.append(f"      (r{k}\n          (:target {target})\n          (:ranges (\n"
                       f"              ({x - 0.025:.3f} {y - 0.025:.3f} {x + 0.025:.3f} {y + 0.025:.3f})\n"
                       "            )\n          )\n      )")
        init.append(f"    (On {obj}_1 {target}_r{k})")
    if stack:
        init.append(f"    (On akita_black_bowl_1 {stack}_1)")
    if site == "wooden_cabinet_1_top_region":
        init.append("    (Open wooden_cabinet_1_top_region)")
    if "wooden_cabinet" in fixtures:
        regions.append("      (cabinet_region\n          (:target main_table)\n          (:ranges (\n"
                       "              (0.02 -0.28 0.04 -0.26)\n            )\n          )\n"
                       "          (:yaw_rotation (\n              (2.66 2.72)\n            )\n          )\n      )")
        init.append("    (On wooden_cabinet_1 main_table_cabinet_region)")
        regions.append("      (top_region\n          (:target wooden_cabinet_1)\n      )")
    if "flat_stove" in fixtures:
        regions.append("      (stove_region\n          (:target main_table)\n          (:ranges (\n"
                       "              (-0.42 -0.15 -0.4 -0.13)\n            )\n          )\n      )")
        init.append("    (On flat_stove_1 main_table_stove_region)")
    fixture_lines = ["    floor - floor"] if floor else ["    main_table - table"] + [f"    {f}_1 - {f}" for f in fixtures]
    problem = "LIBERO_Floor_Manipulation" if floor else "LIBERO_Tabletop_Manipulation"
    first = names[0]
    return "\n".join([
        f"(define (problem {problem})", "  (:domain robosuite)", "  (:language a training scene)",
        "    (:regions", *regions, "    )", "", "  (:fixtures", *fixture_lines, "  )", "",
        "  (:objects", *[f"    {o}_1 - {o}" for o in names], "  )", "",
        "  (:obj_of_interest", f"    {first}_1", "  )", "", "  (:init", *init, "  )", "",
        "  (:goal", f"    (And (On {placed[0]}_1 {target}_r0))",
        "  )", ")", ""]), site


def _set_on_site(world, site: str, rng: np.random.Generator, settle: int = 15) -> None:
    """Training scenes only: move the bowl (its free joint) onto ``site`` of a fixture — anywhere
    on the cabinet's top keeping 6 cm from its edges, inside the opened drawer, on the burner —
    and let it settle with no-op steps."""
    sim = world.env.sim
    m = sim.model
    sid = m.site_name2id(site)
    centre, size = np.array(sim.data.site_xpos[sid]), np.array(m.site_size[sid])
    xy = centre[:2] + rng.uniform(-1, 1, 2) * np.maximum(size[:2] - 0.06, 0.0)
    z = centre[2] - 0.025 if size[2] > 0.02 else centre[2] + 0.02  # just above a drawer's floor, a surface
    adr = m.get_joint_qpos_addr("akita_black_bowl_1_joint0")[0]
    sim.data.qpos[adr: adr + 3] = (xy[0], xy[1], z)
    sim.data.qvel[m.get_joint_qvel_addr("akita_black_bowl_1_joint0")[0]:][:6] = 0.0
    sim.forward()
    for _ in range(settle):
        world.env.step(np.array([0, 0, 0, 0, 0, 0, -1.0]))


def _jitter(world, rng: np.random.Generator) -> None:
    """Camera ±2 cm and ±2° about a random axis; lights ×0.6–1.3 and moved ±0.5 m (before a render)."""
    import mujoco

    m = world.env.sim.model._model
    cid = world.env.sim.model.camera_name2id(world.camera_name)
    if not hasattr(world, "_unjittered"):  # jitter around the model's own values, not the last jitter
        world._unjittered = (m.cam_pos[cid].copy(), m.cam_quat[cid].copy(), m.light_diffuse.copy(), m.light_pos.copy())
    m.cam_pos[cid], m.cam_quat[cid], m.light_diffuse[:], m.light_pos[:] = (v.copy() for v in world._unjittered)
    m.cam_pos[cid] = m.cam_pos[cid] + rng.uniform(-0.02, 0.02, 3)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, axis, float(np.radians(rng.uniform(-2, 2))))
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, m.cam_quat[cid].copy(), q)
    m.cam_quat[cid] = out
    for k in range(m.nlight):
        m.light_diffuse[k] = np.clip(m.light_diffuse[k] * rng.uniform(0.6, 1.3), 0, 1)
        m.light_pos[k] = m.light_pos[k] + rng.uniform(-0.5, 0.5, 3)
    world.env.sim.forward()
    world.camera = world._camera()


def _labels(percepts, truth: np.ndarray, share: float = 0.25) -> list[int | None]:
    """Training labels only: each percept's object (:func:`~.classifier.labelled_object`: one
    object ≥ 80 % of its pixels, and it ≥ 50 % of that object's), or, for an object seen in
    parts (the stove's burner and panel, the basket's woven wall), its largest part when that
    holds ≥ ``share`` of the object's pixels and is ≥ 80 % that object — as the benchmark's judge
    matches an object to its largest percept."""
    from .classifier import labelled_object

    out = [labelled_object(pc, truth) for pc in percepts]
    largest: dict[int, tuple[int, int]] = {}
    for i, pc in enumerate(percepts):
        ks, cs = np.unique(truth[pc.mask], return_counts=True)
        k, c = int(ks[np.argmax(cs)]), int(cs.max())
        if k >= 0 and c >= 0.8 * pc.area and c > largest.get(k, (-1, 0))[1]:
            largest[k] = (i, c)
    for k, (i, c) in largest.items():
        if out[i] is None and c >= share * int((truth == k).sum()):
            out[i] = k
    return out


def render_libero_dataset(seed: int, n_scenes: int, resets: int = 3, resolution: int = 256, log=None) -> dict:
    """``n_scenes`` generated scenes × ``resets`` random placements each, rendered, segmented and
    labelled (module docstring): crops, extents, histograms, labels and position errors."""
    from .classifier import crop
    from .libero import LiberoTask, LiberoWorld

    rng = np.random.default_rng(seed)
    cat_index = {c: k for k, c in enumerate(CATEGORIES)}
    keys = ("crops", "geo", "hist", "category", "colour", "extent", "err", "scene")
    out: dict[str, list] = {k: [] for k in keys}
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n_scenes):
            scene_seed = int(rng.integers(0, 2**31))
            path = Path(tmp) / f"scene_{scene_seed}.bddl"
            bddl, site = scene_plan(scene_seed)
            path.write_text(bddl)
            task = LiberoTask("generated", 0, path.stem, "a training scene", str(path), np.zeros((0, 0)))
            world = LiberoWorld(task, resolution=resolution, truth_masks=True, init=False)
            try:
                for r in range(resets):
                    np.random.seed((scene_seed + r) % 2**32)  # robosuite's placement sampler draws from numpy's global state
                    world.reset_random()
                    if site is not None:
                        _set_on_site(world, site, rng)
                    _jitter(world, rng)
                    frame = world.render()
                    percepts, height, _ = segment_stacked(frame.rgb, frame.depth, frame.camera, LIBERO_WORKSPACE,
                                                          seed=scene_seed + r)
                    labels = _labels(percepts, frame.truth)
                    for pc, k in zip(percepts, labels):
                        if k is None:
                            continue
                        t = frame.objects[k]
                        asset = t.id.rsplit("_", 1)[0]
                        if t.category not in cat_index:
                            continue
                        g = geometry(pc.points, pc.base, pc.hidden)
                        out["crops"].append(crop(frame.rgb, height, pc))
                        out["geo"].append(g.features())
                        out["hist"].append(hsv_histogram(pc.rgb))
                        out["category"].append(cat_index[t.category])
                        colour = NAME_COLOURS.get(asset)
                        out["colour"].append(COLOUR_WORDS.index(colour) if colour else -1)
                        out["extent"].append(g.extent)
                        out["err"].append(float(np.linalg.norm(np.asarray(g.position[:2]) - np.asarray(t.position[:2]))))
                        out["scene"].append(i)
            finally:
                world.close()
            if log:
                log(f"  scene {i + 1}/{n_scenes}: {len(out['crops'])} percepts, {time.time() - t0:.0f} s")
    return {k: np.asarray(v) for k, v in out.items()}


def _fit_colour_near(feats: np.ndarray, labels: np.ndarray, w0: np.ndarray, b0: np.ndarray,
                     strength: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """The colour model refitted on LIBERO's labelled percepts, regularised toward ``(w0, b0)``:
    words no LIBERO name carries keep what the shipped model learned."""
    import torch
    from torch import nn

    X = torch.from_numpy(feats).float()
    y = torch.from_numpy(labels).long()
    W0, B0 = torch.from_numpy(w0).float(), torch.from_numpy(b0).float()
    W, b = W0.clone().requires_grad_(), B0.clone().requires_grad_()
    opt = torch.optim.LBFGS([W, b], max_iter=200, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = nn.functional.cross_entropy(X @ W + b, y) + strength * (((W - W0) ** 2).sum() + ((b - B0) ** 2).sum())
        loss.backward()
        return loss

    opt.step(closure)
    return W.detach().double().numpy(), b.detach().double().numpy()


def train_libero_classifier(out_path: str | os.PathLike, seed: int = 0, train_scenes: int = 24,
                            val_scenes: int = 4, test_scenes: int = 12, resets: int = 5, epochs: int = 30,
                            threads: int = 1, cache: str | None = None, log=print) -> dict:
    """Render, train, calibrate and save the LIBERO classifier (module docstring); the test metrics."""
    import torch

    from .classifier import PerceptionModel, _confusion_png, _fit_temperature, _logits, default_model, fit_network, \
        render_splits, save_classifier

    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    t_start = time.time()
    sets = render_splits(lambda s, n: render_libero_dataset(s, n, resets, log=log), (train_scenes, val_scenes, test_scenes),
                         seed, cache, f"-{resets}", log)
    t_data = time.time() - t_start
    tr, va, te = sets["train"], sets["val"], sets["test"]
    log(f"data: {len(tr['category'])} train, {len(va['category'])} val, {len(te['category'])} test percepts ({t_data:.0f} s)")
    t0 = time.time()
    net = fit_network(tr, va, len(CATEGORIES), epochs, seed, log)
    t_train = time.time() - t0
    T = _fit_temperature(_logits(net, va["crops"], va["geo"]), torch.from_numpy(va["category"]).long())
    base = default_model()
    known = tr["colour"] >= 0
    feats, words, scenes = colour_features(tr["hist"][known]), tr["colour"][known], tr["scene"][known]
    colour_cv = {}
    for strength in COLOUR_STRENGTHS:  # 4-fold cross-validation over the training scenes
        right = 0
        for fold in range(4):
            held = scenes % 4 == fold
            w, b = _fit_colour_near(feats[~held], words[~held], base.colour_weight, base.colour_bias, strength)
            right += int(((feats[held] @ w + b).argmax(1) == words[held]).sum())
        colour_cv[strength] = right / max(1, len(words))
        log(f"colour model, strength {strength:g}: cross-validated {colour_cv[strength]:.3f} ({len(words)} percepts)")
    colour_strength = max(COLOUR_STRENGTHS, key=lambda k: (colour_cv[k], k))  # ties: the stronger pull
    cw, cb = _fit_colour_near(feats, words, base.colour_weight, base.colour_bias, colour_strength)
    nominal = np.array([float(np.median(tr["extent"][tr["category"] == k])) if (tr["category"] == k).any() else 0.1
                        for k in range(len(CATEGORIES))])
    model = PerceptionModel(net, CATEGORIES, T, cw, cb, nominal)
    metrics = _evaluate(model, te)
    metrics.update({"seed": seed, "train_percepts": int(len(tr["category"])), "val_percepts": int(len(va["category"])),
                    "train_scenes": train_scenes, "val_scenes": val_scenes, "test_scenes": test_scenes,
                    "resets": resets, "temperature": T, "colour_strength": colour_strength,
                    "colour_cross_validated_top1": {f"{k:g}": round(v, 4) for k, v in colour_cv.items()}, "epochs": epochs, "data_seconds": round(t_data, 1),
                    "train_seconds": round(t_train, 1), "threads": threads,
                    "parameters": int(sum(p.numel() for p in net.parameters()))})
    save_classifier(model, out_path, metrics)
    _confusion_png(np.asarray(metrics["confusion"]), CATEGORIES,
                   Path(out_path).with_name(Path(out_path).stem + "_confusion.png"))
    log(f"test: top-1 {metrics['top1']:.4f}, top-2 {metrics['top2']:.4f}, colour {metrics['colour_top1']}, "
        f"position error median {metrics['position_error_median_m']:.4f} m")
    return metrics


def _evaluate(model, data: dict) -> dict:
    """Top-1 / top-2, per category, confusion, colour (named colours only), position error."""
    from .classifier import ranking

    probs = model.predict(data["crops"], data["geo"])
    y = data["category"]
    top1, top2, confusion = ranking(probs, y, len(model.categories))
    known = data["colour"] >= 0
    zc = colour_features(data["hist"][known]) @ model.colour_weight + model.colour_bias
    return {
        "n": int(len(y)), "top1": float(top1.mean()), "top2": float(top2.mean()),
        "per_category_top1": {c: float(top1[y == k].mean()) if (y == k).any() else None
                              for k, c in enumerate(model.categories)},
        "colour_top1": float((zc.argmax(1) == data["colour"][known]).mean()) if known.any() else None,
        "colour_n": int(known.sum()),
        "colour_per_category_top1": {c: float((zc.argmax(1) == data["colour"][known])[y[known] == k].mean())
                                     for k, c in enumerate(model.categories) if (y[known] == k).any()},
        "position_error_median_m": float(np.median(data["err"])),
        "position_error_p95_m": float(np.percentile(data["err"], 95)),
        "confusion": confusion.tolist(),
        "mean_max_probability": float(probs.max(1).mean()),
    }
