"""Grounding an instruction under one labelling: which anchor each step acts on, and where.

:func:`ground` runs the program on the scene's grid under one label per anchor (default: each
anchor's top label) and returns CONTRACT.md's ``ground --json`` document: for a *pick* the target
anchor and its probability; for a *place* the object ("it": the object picked in an earlier step,
else ``held``, else the scene's held anchor), the reference anchor, the relation and the
placement position (:mod:`.position`); in a part of a whole ("in the back compartment of the
caddy"), the reference is the whole and ``"part"`` says which part.

An expression *has a referent* when its Locate puts more mass on its best cell than on the null
class; ``"grounded"`` is false when some expression (nested ones included) has none, or when
"it" names nothing, and that step then says which (``"target": null``, ``"reference": null``…).
A step's ``probability`` is the product, over the step's expressions and their nested ones, of the
probability of the chosen cell. Where two anchors share the chosen cell, the one whose own
features fit the expression's Detect words best is named.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import torch

from ..anchoring.scene import Scene
from ..errors import GridError
from ..language.program import Program, Ref
from .executor import Grounder, program_refs
from .forms import is_part, place_index, scored
from .grid import attribute_vector, encode_scene, grids, label_indices
from .likelihood import calibrated_log_prob, log_q_dense, resolution_feature
from .steps import assemble

__all__ = ["ground"]


def _labels(scene: Scene, labels) -> list[str] | None:
    if labels is None:
        return None
    if isinstance(labels, Mapping):
        unknown = set(labels) - set(scene.ids)
        if unknown:
            raise GridError(f"labels: {sorted(unknown)[0]!r} names no anchor")
        return [labels.get(a.id, a.top_label) for a in scene.anchors]
    return list(labels)


def ground(grounder: Grounder, scene: Scene, program: Program, labels: Sequence[str] | Mapping[str, str] | None = None,
           held: str | None = None, instruction: str | None = None) -> dict:
    """The grounding of ``program`` in ``scene`` under ``labels`` (CONTRACT.md ``ground --json``)."""
    vocab = grounder.vocab
    program.validate(vocab)
    if held is not None:
        scene.anchor(held)
    names = _labels(scene, labels)
    enc = encode_scene(scene, grounder.spec, vocab)
    cfg = label_indices(scene, names, vocab)
    label_of = {a.id: vocab.noun_names[int(c)] for a, c in zip(scene.anchors, cfg)}
    with torch.no_grad():
        x = grids(enc, cfg.unsqueeze(0))
        trees = grounder.execute(program, x, enc.alone())
    cells = [int(c) for c in enc.cells]
    answers, all_log_q, part_cells = [], [], []
    coords = None
    for tree, ref in zip(trees, program_refs(program)):
        if is_part(ref):  # where the part is: the expected cell of its Locate (the trained map)
            if coords is None:
                W, H, L = grounder.shape
                coords = torch.stack(torch.meshgrid(torch.arange(W), torch.arange(H), torch.arange(L), indexing="ij"),
                                     -1).reshape(-1, 3).float()
            w = torch.softmax(tree[0][0, :-1], dim=0)
            part_cells.append(tuple(float(v) for v in w @ coords))
        else:
            part_cells.append(None)
    for tree in trees:
        nodes = []
        for lg in tree:
            p = torch.softmax(lg[0], dim=0)
            best = int(p[:-1].argmax())
            nodes.append((best, float(p[best]), float(p[-1])))
        answers.append(nodes)
    counted = [ok for r in program_refs(program) for ok in scored(r, vocab)]
    for lg, ok in zip([lg for tree in trees for lg in tree], counted):
        all_log_q.append(float(log_q_dense(lg)[0]) if ok else 0.0)  # a place of the table: no factor
    log_q = torch.tensor([all_log_q], dtype=torch.float32)
    log_lik = float(calibrated_log_prob(resolution_feature(log_q), grounder.calibration_for(program))[0])
    def region_of(ref: Ref) -> list[tuple[int, int]]:
        W, H, L = grounder.shape
        with torch.no_grad():
            r = grounder.forms.place(torch.tensor([place_index(ref)]))[0].view(W, H, L)[:, :, 0]
        return [(int(i), int(j)) for i, j in torch.nonzero(r > 0.5).tolist()]

    return assemble(scene, program, answers, cells, lambda i, ref: _own_score(grounder, scene.anchor(i), label_of[i], ref),
                    log_lik, label_of, held, enc.spec, vocab, instruction, region_of, part_cells)


def _own_score(grounder: Grounder, anchor, label: str, ref: Ref) -> float:
    """The Detect product of ``ref``'s words on one anchor alone (ties inside a shared cell)."""
    vocab = grounder.vocab
    v = attribute_vector(anchor, vocab)
    v[vocab.noun_channel(label)] = 1.0
    with torch.no_grad():
        i = vocab.noun_names.index(ref.noun)
        s = torch.relu(grounder.nouns.weight[i] @ v + grounder.nouns.bias[i])
        for a in ref.adjectives:
            j = vocab.adjective_names.index(a)
            s = s * torch.relu(grounder.adjectives.weight[j] @ v + grounder.adjectives.bias[j])
    return float(s)
