"""The object classifier: a small CNN over RGB-D crops of percepts → a distribution over categories.

Input: a ``4 × 40 × 40`` crop (RGB and height above the table, each masked to the percept) and the
percept's metric extent (:meth:`Geometry.features`). Four 3 × 3 convolution blocks (batch norm,
ReLU, max-pool), global average pooling, the extent appended, two linear layers; a softmax with a
temperature ``T`` fitted on a validation split (so that the anchoring system's rule
``max > 0.95 → 1 label, > 0.65 → 2, else 3`` reads calibrated probabilities).

The same training run fits the colour model of :mod:`.attributes` (softmax regression on HSV
histograms) and each category's nominal extent (the median of ``m / scale`` over its training
percepts), and stores all of it in one safetensors file whose sha256 is kept beside it in
``classifier.json``; :func:`load_classifier` refuses a file whose checksum differs.

Training data: rendered scenes (:mod:`.sim`) with random objects, colours, sizes, yaws, lighting and
viewpoints, segmented by the same perception that runs at test time; each percept takes the
category of the simulated object covering most of its pixels (the simulator's mask is used here, to
label training data, and nowhere at test time). Reproducible from ``seed``.

``python -m reground_ppl.perception.classifier --train [--out DIR/classifier.safetensors]`` (default: a
fresh folder ``train-classifier-N/``)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from ..errors import Errors, WeightsError
from ..files import atomic_path, sha256_file
from ..resources import MODELS_ENV, classifier_weights, fresh_dir
from ..vocabulary import vocabulary
from .attributes import COLOUR_WORDS, HIST_BINS, colour_features, geometry, hsv_histogram
from .camera import DEFAULT_CAMERA
from .segment import Percept, segment
from .sim import CATALOGUE, CATEGORIES, MAX_OBJECTS, Lighting, World, random_scene

__all__ = [
    "CROP",
    "ClassifierNet",
    "PerceptionModel",
    "crop",
    "render_dataset",
    "labelled_object",
    "fit_network",
    "render_splits",
    "ranking",
    "train_classifier",
    "load_classifier",
    "default_model",
    "DEFAULT_PATH",
]

CROP = 40
HEIGHT_SCALE = 0.25  # metres → crop channel value
DEFAULT_PATH = classifier_weights()  # lookup and override: reground_ppl/resources.py


def crop(rgb: np.ndarray, height: np.ndarray, percept: Percept, size: int = CROP) -> np.ndarray:
    """``(4, size, size)`` uint8: the percept's square box (15 % margin), RGB and height above the
    percept's base (:attr:`~.segment.Percept.base`: a stacked object's own height), masked."""
    x0, y0, x1, y1 = percept.bbox
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half = 0.5 * max(x1 - x0, y1 - y0) * 1.15 + 1
    H, W = percept.mask.shape
    a0, b0 = int(round(cx - half)), int(round(cy - half))
    a1, b1 = int(round(cx + half)), int(round(cy + half))
    # the window, clipped to the image, then zero-padded to its square (only the window is copied)
    ca0, cb0, ca1, cb1 = max(a0, 0), max(b0, 0), min(a1, W), min(b1, H)
    m = percept.mask[cb0:cb1, ca0:ca1, None]
    win = np.concatenate([rgb[cb0:cb1, ca0:ca1].astype(np.float32),
                          np.clip((height[cb0:cb1, ca0:ca1] - percept.base) / HEIGHT_SCALE * 255.0, 0, 255)[..., None]], axis=-1)
    win = np.where(m, win, 0.0).astype(np.float32)
    patch = np.zeros((b1 - b0, a1 - a0, 4), dtype=np.float32)
    patch[cb0 - b0: cb1 - b0, ca0 - a0: ca1 - a0] = win
    patch = cv2.resize(patch, (size, size), interpolation=cv2.INTER_AREA)
    return np.clip(patch, 0, 255).astype(np.uint8).transpose(2, 0, 1)


class ClassifierNet(nn.Module):
    def __init__(self, n_classes: int, n_geo: int = 4, width: int = 16):
        super().__init__()

        def block(cin: int, cout: int, pool: bool = True) -> list[nn.Module]:
            layers: list[nn.Module] = [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU()]
            return layers + ([nn.MaxPool2d(2)] if pool else [])

        w = self.width = width
        self.features = nn.Sequential(*block(4, w), *block(w, 2 * w), *block(2 * w, 4 * w), *block(4 * w, 4 * w, False))
        self.head = nn.Sequential(nn.Linear(4 * w + n_geo, 96), nn.ReLU(), nn.Dropout(0.2), nn.Linear(96, n_classes))

    def forward(self, x: torch.Tensor, geo: torch.Tensor) -> torch.Tensor:
        """Class logits for the RGB + height crops ``x`` and their geometric features ``geo``."""
        f = self.features(x).mean(dim=(2, 3))
        return self.head(torch.cat([f, geo], dim=1))


@dataclass
class PerceptionModel:
    """Everything perception learned: the CNN, its temperature, the colour model, nominal extents."""

    net: ClassifierNet
    categories: tuple[str, ...]
    temperature: float
    colour_weight: np.ndarray  # (B, 14)
    colour_bias: np.ndarray  # (14,)
    nominal_extent: np.ndarray  # (C,)
    sha256: str = ""

    @property
    def shapes(self) -> tuple[str, ...]:
        """The shape word of each category the model knows."""
        return tuple(CATALOGUE[c].shape if c in CATALOGUE else "round" for c in self.categories)

    @torch.no_grad()
    def predict(self, crops: np.ndarray, geo: np.ndarray) -> np.ndarray:
        """``(N, 4, S, S)`` uint8 crops and ``(N, 4)`` extents → ``(N, C)`` probabilities."""
        if len(crops) == 0:
            return np.zeros((0, len(self.categories)))
        self.net.eval()
        x = torch.from_numpy(np.ascontiguousarray(crops)).float() / 255.0
        logits = self.net(x, torch.from_numpy(np.asarray(geo, dtype=np.float32)))
        return torch.softmax(logits / self.temperature, dim=1).double().numpy()


# --- data ----------------------------------------------------------------------------------------


def labelled_object(percept: Percept, truth: np.ndarray) -> int | None:
    """Training labels only: the simulated object a percept shows, when one object covers ≥ 80 % of
    its pixels and it covers ≥ 50 % of that object's visible pixels (else None: fragments and merged
    pairs would only teach noise)."""
    ks, cs = np.unique(truth[percept.mask], return_counts=True)
    k = int(ks[np.argmax(cs)])
    if k < 0 or cs.max() < 0.8 * percept.area or cs.max() < 0.5 * int((truth == k).sum()):
        return None
    return k


def render_dataset(seed: int, n_scenes: int, jitter: bool = True, log=None) -> dict[str, np.ndarray]:
    """Render ``n_scenes`` random scenes, segment them, label each percept from the simulator.

    A percept is kept when one object covers ≥ 80 % of its pixels and it covers ≥ 50 % of that
    object's visible pixels (fragments and merged pairs would only teach noise).
    """
    rng = np.random.default_rng(seed)
    out: dict[str, list] = {k: [] for k in ("crops", "geo", "hist", "category", "colour", "big", "scale", "extent", "err")}
    t0 = time.time()
    cat_index = {c: k for k, c in enumerate(CATEGORIES)}
    for i in range(n_scenes):
        scene_seed = int(rng.integers(0, 2**31))
        n = int(rng.integers(3, MAX_OBJECTS - 1))
        objects = random_scene(scene_seed, n)
        cam = DEFAULT_CAMERA.jittered(rng) if jitter else DEFAULT_CAMERA
        light = Lighting.random(rng) if jitter else Lighting()
        with World(cam, noise_seed=scene_seed) as world:
            for o in objects:
                world.add(o)
            frame = world.render(light)
        percepts, height, _ = segment(frame.rgb, frame.depth, cam, seed=scene_seed)
        by_id = {o.id: o for o in objects}
        for pc in percepts:
            k = labelled_object(pc, frame.truth)
            if k is None:
                continue
            t = frame.objects[k]
            obj = by_id[t.id]
            g = geometry(pc.points)
            out["crops"].append(crop(frame.rgb, height, pc))
            out["geo"].append(g.features())
            out["hist"].append(hsv_histogram(pc.rgb))
            out["category"].append(cat_index[t.category])
            out["colour"].append(COLOUR_WORDS.index(t.color))
            out["big"].append(t.size == "big")
            out["scale"].append(obj.scale)
            out["extent"].append(g.extent)
            out["err"].append(float(np.linalg.norm(np.asarray(g.position) - np.asarray(t.position))))
        if log and (i + 1) % 100 == 0:
            log(f"  rendered {i + 1}/{n_scenes} scenes, {len(out['crops'])} percepts, {time.time() - t0:.0f} s")
    return {k: np.asarray(v) for k, v in out.items()}


# --- training ------------------------------------------------------------------------------------


def _fit_colour(feats: np.ndarray, labels: np.ndarray, seed: int, steps: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Multinomial logistic regression (L2, full-batch L-BFGS)."""
    g = torch.Generator().manual_seed(seed)
    X = torch.from_numpy(feats).float()
    y = torch.from_numpy(labels).long()
    W = (0.01 * torch.randn(X.shape[1], len(COLOUR_WORDS), generator=g)).requires_grad_()
    b = torch.zeros(len(COLOUR_WORDS), requires_grad=True)
    opt = torch.optim.LBFGS([W, b], max_iter=steps, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = nn.functional.cross_entropy(X @ W + b, y) + 1e-4 * (W**2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    return W.detach().double().numpy(), b.detach().double().numpy()


def _fit_temperature(logits: torch.Tensor, y: torch.Tensor) -> float:
    log_t = torch.zeros(1, requires_grad=True)
    opt = torch.optim.LBFGS([log_t], max_iter=100, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = nn.functional.cross_entropy(logits / log_t.exp(), y)
        loss.backward()
        return loss

    opt.step(closure)
    return float(log_t.detach().exp())


def _logits(net: ClassifierNet, crops: np.ndarray, geo: np.ndarray, batch: int = 512) -> torch.Tensor:
    net.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(crops), batch):
            x = torch.from_numpy(crops[i : i + batch]).float() / 255.0
            out.append(net(x, torch.from_numpy(geo[i : i + batch]).float()))
    return torch.cat(out)


def evaluate(model: PerceptionModel, data: dict[str, np.ndarray]) -> dict:
    """Top-1 / top-2 accuracy, per-category top-1, confusion matrix, colour and size accuracy."""
    probs = model.predict(data["crops"], data["geo"])
    y = data["category"]
    top1, top2, confusion = ranking(probs, y, len(model.categories))
    per_cat = {c: float(top1[y == k].mean()) if (y == k).any() else None for k, c in enumerate(model.categories)}
    feats = colour_features(data["hist"])
    zc = feats @ model.colour_weight + model.colour_bias
    colour_acc = float((zc.argmax(1) == data["colour"]).mean())
    from .attributes import size_distribution

    big_pred = np.array([size_distribution(e, p, model.nominal_extent)["big"] > 0.5 for e, p in zip(data["extent"], probs)])
    size_acc = float((big_pred == data["big"]).mean())
    idx = {c: k for k, c in enumerate(model.categories)}

    def pair(a: str, b: str) -> dict:
        m = np.isin(y, [idx[a], idx[b]])
        return {"n": int(m.sum()), "top1": float(top1[m].mean()), "top2": float(top2[m].mean()),
                "confused": int(confusion[idx[a], idx[b]] + confusion[idx[b], idx[a]])}

    confusable = {f"{a}/{b}": pair(a, b) for a, b in (("mug", "pot"), ("cup", "can"), ("ball", "orange"))}
    in_pairs = np.isin(y, [idx[c] for c in ("mug", "pot", "cup", "can", "ball", "orange")])
    return {
        "n": int(len(y)),
        "top1": float(top1.mean()),
        "top2": float(top2.mean()),
        "top1_confusable": float(top1[in_pairs].mean()),
        "top1_others": float(top1[~in_pairs].mean()),
        "per_category_top1": per_cat,
        "confusable_pairs": confusable,
        "colour_top1": colour_acc,
        "size_accuracy": size_acc,
        "position_error_mean_m": float(np.mean(data["err"])),
        "position_error_p95_m": float(np.percentile(data["err"], 95)),
        "position_error_max_m": float(np.max(data["err"])),
        "confusion": confusion.tolist(),
        "mean_max_probability": float(probs.max(1).mean()),
    }


def fit_network(tr: dict, va: dict, n_classes: int, epochs: int, seed: int, log=print) -> ClassifierNet:
    """The CNN trained on ``tr`` (``crops``, ``geo``, ``category``), validated on ``va`` each epoch:
    AdamW with a one-cycle schedule, batches of 128, mirrored and brightness-jittered crops."""
    net = ClassifierNet(n_classes)
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3, weight_decay=1e-4)
    n = len(tr["category"])
    batch = 128
    steps = epochs * ((n + batch - 1) // batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=3e-3, total_steps=steps)
    X = torch.from_numpy(tr["crops"])
    G = torch.from_numpy(tr["geo"]).float()
    Y = torch.from_numpy(tr["category"]).long()
    gen = torch.Generator().manual_seed(seed)
    t0 = time.time()
    for epoch in range(epochs):
        net.train()
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(0, n, batch):
            idx = perm[i : i + batch]
            x = X[idx].float() / 255.0
            # augmentation: mirror (the world is mirror-symmetric), brightness and contrast
            flip = torch.rand(len(idx), generator=gen) < 0.5
            x[flip] = x[flip].flip(-1)
            gain = 0.8 + 0.4 * torch.rand(len(idx), 1, 1, 1, generator=gen)
            x[:, :3] = (x[:, :3] * gain).clamp(0, 1)
            loss = nn.functional.cross_entropy(net(x, G[idx]), Y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
        val_acc = float((_logits(net, va["crops"], va["geo"]).argmax(1).numpy() == va["category"]).mean())
        log(f"  epoch {epoch + 1}/{epochs}: loss {total / n:.4f}, val top-1 {val_acc:.4f} ({time.time() - t0:.0f} s)")
    return net


def render_splits(render, sizes: tuple[int, int, int], seed: int, cache: str | None, tag: str, log=print) -> dict:
    """The train / val / test sets, ``render(seed·1000 + 1|2|3, n)`` each (disjoint seeds), read from
    and written to ``<cache>-<split>-<seed>-<n><tag>.npz`` when ``cache`` is given."""
    sets = {}
    for (name, offset), n in zip((("train", 1), ("val", 2), ("test", 3)), sizes):
        path = f"{cache}-{name}-{seed}-{n}{tag}.npz" if cache else None
        if path and os.path.exists(path):
            sets[name] = dict(np.load(path))
            continue
        log(f"rendering {name}: {n} scenes")
        sets[name] = render(seed * 1000 + offset, n)
        if path:
            np.savez_compressed(path, **sets[name])
    return sets


def ranking(probs: np.ndarray, y: np.ndarray, n_classes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample: top-1 right, top-2 right; and the confusion matrix (true × top-1)."""
    order = np.argsort(-probs, axis=1)
    top1 = order[:, 0] == y
    top2 = (order[:, :2] == y[:, None]).any(axis=1)
    confusion = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(confusion, (y, order[:, 0]), 1)
    return top1, top2, confusion


def train_classifier(out_path: str | os.PathLike = DEFAULT_PATH, seed: int = 0, train_scenes: int = 1200,
                     val_scenes: int = 150, test_scenes: int = 300, epochs: int = 12, threads: int = 2,
                     cache: str | None = None, log=print) -> dict:
    """Render data, train the CNN, fit temperature, colour model and nominal extents, save.

    Writes ``out_path`` (safetensors), ``<stem>.json`` (sha256 + metrics) and
    ``<stem>_confusion.png``; returns the metrics on the held-out test scenes.
    """
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    t_start = time.time()
    sets = render_splits(lambda s, n: render_dataset(s, n, log=log), (train_scenes, val_scenes, test_scenes),
                         seed, cache, "", log)
    t_data = time.time() - t_start
    tr, va = sets["train"], sets["val"]
    log(f"data: {len(tr['category'])} train, {len(va['category'])} val, {len(sets['test']['category'])} test percepts ({t_data:.0f} s)")

    t0 = time.time()
    net = fit_network(tr, va, len(CATEGORIES), epochs, seed, log)
    t_train = time.time() - t0
    T = _fit_temperature(_logits(net, va["crops"], va["geo"]), torch.from_numpy(va["category"]).long())
    cw, cb = _fit_colour(colour_features(tr["hist"]), tr["colour"], seed)
    nominal = np.array([float(np.median(tr["extent"][tr["category"] == k] / tr["scale"][tr["category"] == k]))
                        for k in range(len(CATEGORIES))])
    model = PerceptionModel(net, CATEGORIES, T, cw, cb, nominal)
    metrics = evaluate(model, sets["test"])
    metrics.update({"seed": seed, "train_percepts": int(n), "val_percepts": int(len(va["category"])),
                    "temperature": T, "epochs": epochs, "data_seconds": round(t_data, 1),
                    "train_seconds": round(t_train, 1), "threads": threads,
                    "parameters": int(sum(p.numel() for p in net.parameters()))})
    save_classifier(model, out_path, metrics)
    _confusion_png(np.asarray(metrics["confusion"]), CATEGORIES, Path(out_path).with_name(Path(out_path).stem + "_confusion.png"))
    log(f"test: top-1 {metrics['top1']:.4f}, top-2 {metrics['top2']:.4f}, colour {metrics['colour_top1']:.4f}, "
        f"size {metrics['size_accuracy']:.4f}")
    return metrics


def _confusion_png(conf: np.ndarray, names: tuple[str, ...], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = conf / np.maximum(conf.sum(1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.imshow(rates, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(names)), names, rotation=90)
    ax.set_yticks(range(len(names)), names)
    for i in range(len(names)):
        for j in range(len(names)):
            if conf[i, j]:
                ax.text(j, i, str(conf[i, j]), ha="center", va="center", fontsize=6,
                        color="white" if rates[i, j] > 0.5 else "black")
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title("classifier confusion (held-out rendered percepts)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- saving and loading --------------------------------------------------------------------------


def save_classifier(model: PerceptionModel, path: str | os.PathLike, metrics: dict | None = None) -> None:
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {f"net.{k}": v.detach().contiguous() for k, v in model.net.state_dict().items()}
    tensors["colour.weight"] = torch.from_numpy(np.ascontiguousarray(model.colour_weight)).float()
    tensors["colour.bias"] = torch.from_numpy(np.ascontiguousarray(model.colour_bias)).float()
    tensors["nominal_extent"] = torch.from_numpy(np.ascontiguousarray(model.nominal_extent)).float()
    meta = {"categories": json.dumps(list(model.categories)), "temperature": repr(model.temperature),
            "colour_words": json.dumps(list(COLOUR_WORDS)), "hist_bins": json.dumps(list(HIST_BINS)),
            "crop": str(CROP), "width": str(model.net.width), "vocabulary": vocabulary().digest}
    with atomic_path(path) as tmp:
        save_file(tensors, tmp, metadata=meta)
    card = {"file": path.name, "sha256": sha256_file(path), **({"metrics": metrics} if metrics else {})}
    with open(path.with_suffix(".json"), "w", encoding="utf-8") as f:
        json.dump(card, f, indent=1)
        f.write("\n")


def load_classifier(path: str | os.PathLike = DEFAULT_PATH) -> PerceptionModel:
    """Load and verify (sha256 against ``<stem>.json``, categories against the vocabulary)."""
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    path = Path(path)
    card_path = path.with_suffix(".json")
    if not path.exists() or not card_path.exists():
        missing = path if not path.exists() else card_path
        raise WeightsError(Errors.W027.format(path=str(missing), name=path.name, env=MODELS_ENV, card=card_path.name))
    try:
        with open(card_path, "rb") as f:
            card = json.loads(f.read().decode("utf-8"))
    except OSError as exc:
        raise WeightsError(Errors.W002.format(what="classifier card", path=str(card_path), reason=exc.strerror or exc,
                                                hint="")) from None
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise WeightsError(Errors.W028.format(path=str(card_path), detail=str(exc)[:80])) from None
    expected = card.get("sha256") if isinstance(card, dict) else None
    if not isinstance(expected, str):
        raise WeightsError(Errors.W029.format(path=str(card_path)))
    actual = sha256_file(path)
    if actual != expected:
        raise WeightsError(Errors.W030.format(path=str(path), actual=actual[:12], expected=str(expected)[:12]))
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
        tensors = load_file(str(path))
        categories = tuple(json.loads(meta["categories"]))
        colour_words = tuple(json.loads(meta["colour_words"]))
        hist_bins = tuple(json.loads(meta["hist_bins"]))
        temperature = float(meta["temperature"])
        crop_px, width = int(meta.get("crop", CROP)), int(meta.get("width", 16))
        colour = (tensors["colour.weight"].double().numpy(), tensors["colour.bias"].double().numpy(),
                  tensors["nominal_extent"].double().numpy())
    except SafetensorError as exc:
        raise WeightsError(Errors.W031.format(path=str(path), detail=str(exc)[:80])) from None
    except (KeyError, TypeError, ValueError, RecursionError) as exc:
        raise WeightsError(Errors.W032.format(path=str(path), kind=type(exc).__name__, detail=str(exc)[:60])) from None
    if not all(isinstance(c, str) for c in categories):
        raise WeightsError(Errors.W033.format(path=str(path)))
    unknown = [c for c in categories if c not in vocabulary().categories]
    if unknown:
        raise WeightsError(Errors.W034.format(category=unknown[0]))
    if colour_words != COLOUR_WORDS or hist_bins != HIST_BINS:
        raise WeightsError(Errors.W035.format())
    if crop_px != CROP:
        raise WeightsError(Errors.W036.format(path=str(path), crop=crop_px, expected=CROP))
    net = ClassifierNet(len(categories), width=width)
    try:
        net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
    except RuntimeError as exc:
        raise WeightsError(Errors.W037.format(path=str(path), detail=str(exc).splitlines()[0])) from None
    net.eval()
    return PerceptionModel(net, categories, temperature, *colour, actual)


@lru_cache(maxsize=2)
def default_model(path: str = str(DEFAULT_PATH)) -> PerceptionModel:
    return load_classifier(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m reground_ppl.perception.classifier")
    ap.add_argument("--train", action="store_true", help="render data and train")
    ap.add_argument("--out", default=None,
                    help="weights to write (--train; default: a fresh folder train-classifier-N/, never the "
                         "shipped file) or to check (default: the shipped ones)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-scenes", type=int, default=1200)
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cache", default=None, help="prefix for cached rendered data (npz)")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = str(fresh_dir("train-classifier") / DEFAULT_PATH.name if args.train else DEFAULT_PATH)
    if not args.train:
        m = load_classifier(args.out)
        print(f"{args.out}: {len(m.categories)} categories, sha256 {m.sha256}")
        return 0
    metrics = train_classifier(args.out, seed=args.seed, train_scenes=args.train_scenes, epochs=args.epochs,
                               threads=args.threads, cache=args.cache)
    print(json.dumps({k: v for k, v in metrics.items() if k != "confusion"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
