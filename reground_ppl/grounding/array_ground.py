"""Grounding an instruction under one labelling, without torch: :func:`~.ground.ground`'s document
from the maps of :class:`~.array_likelihood.ArrayLikelihood` (the same weights and modules).

Per expression (walk order) the map under the labelling gives the Locate softmax over every cell
and the null class — an empty cell holds the map's background value — whose best cell and its
probability go to :func:`~.steps.assemble`, exactly as the torch executor's do.
"""

from __future__ import annotations

import numpy as np

from ..anchoring.scene import Scene
from ..language.program import Ref
from .array_likelihood import ArrayLikelihood, _Sparse, calibrated_log_prob, resolution_feature
from .encoding import attribute_values
from .steps import assemble

__all__ = ["ground_arrays"]


def ground_arrays(likelihood: ArrayLikelihood, labels: list[str], instruction: str | None = None) -> dict:
    """CONTRACT.md's ``ground --json`` document for ``likelihood``'s scene and program under
    ``labels`` (one category per anchor)."""
    lik, scene, vocab = likelihood, likelihood.scene, likelihood.vocab
    cfg = np.asarray([[vocab.noun_channel(n) for n in labels]], dtype=np.int64).reshape(1, len(labels))
    label_of = {a.id: vocab.noun_names[int(c)] for a, c in zip(scene.anchors, cfg[0])}
    log_q, maps = lik._run(lik._check(cfg))
    answers, at = [], 0
    for ref in lik.refs:
        nodes = []
        for _ in ref.walk():
            m = maps[at]
            at += 1
            if isinstance(m, _Sparse):
                full = np.full(lik.n_cells, m.bg[0], dtype=np.float64)
                full[lik.occupied] = m.occ[0]
            else:
                full = m.full[0].astype(np.float64)
            logits = np.append(lik.scale * full.astype(lik.dtype), np.asarray(lik.null, dtype=lik.dtype)).astype(np.float64)
            p = np.exp(logits - logits.max())
            p /= p.sum()
            best = int(np.argmax(p[:-1]))
            nodes.append((best, float(p[best]), float(p[-1])))
        answers.append(nodes)
    log_lik = float(calibrated_log_prob(resolution_feature(log_q.astype(np.float32)), lik.calibration.astype(np.float32))[0])
    cells = [int(c) for c in lik.cells]
    return assemble(scene, lik.program, answers, cells, lambda i, ref: _own_score(lik, scene, i, label_of[i], ref),
                    log_lik, label_of, lik.held, lik.spec, vocab, instruction)


def _own_score(lik: ArrayLikelihood, scene: Scene, anchor_id: str, label: str, ref: Ref) -> float:
    """The Detect product of ``ref``'s words on one anchor alone (ties inside a shared cell)."""
    vocab, arr = lik.vocab, lik.arrays
    v = np.asarray(attribute_values(scene.anchor(anchor_id), vocab), dtype=np.float32)
    v[vocab.noun_channel(label)] = 1.0
    i = vocab.noun_names.index(ref.noun)
    s = np.float32(max(float(arr.noun_w[i] @ v + arr.noun_b[i]), 0.0))
    for a in ref.adjectives:
        j = vocab.adjective_names.index(a)
        s = s * np.float32(max(float(arr.adj_w[j] @ v + arr.adj_b[j]), 0.0))
    return float(s)
