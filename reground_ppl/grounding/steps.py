"""From each expression's Locate answer to the ``ground --json`` document — the part of
:func:`~.ground.ground` shared by the torch executor and the torch-free likelihood
(:mod:`.array_ground`), so that both tell the same story from the same numbers.

Per top-level expression (program order) the caller gives, for every node of its tree in walk
order, ``(best cell, p(best cell), p(null))`` from the Locate softmax. A node *has a referent*
when ``p(best) > p(null)``; the expression's anchor is the one in its best cell (where two share
it, the one ``own_score`` rates highest); a step's probability is the product of ``p(best)`` over
its expressions' nodes. Picks hold their target; a place moves the object ("it": the last picked,
else the held anchor) to :func:`~.position.place_position`, and a later place in the same program
plans around it there ("put both the soup and the sauce in the basket": the sauce beside the soup,
not on its spot).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Sequence

from ..anchoring.scene import Scene
from ..frame import GridSpec
from ..language.program import IT, Pick, Program, Ref, program_refs
from ..vocabulary import Vocabulary
from .form_words import is_part, is_place
from .semantics import container_reach
from .position import place_in_part, place_in_region, place_position

__all__ = ["NodeAnswer", "assemble"]

NodeAnswer = tuple[int, float, float]  # (best cell, its probability, the null class's)


def assemble(scene: Scene, program: Program, trees: Sequence[Sequence[NodeAnswer]], cells: Sequence[int],
             own_score: Callable[[str, Ref], float], log_likelihood: float, labels: dict[str, str],
             held: str | None, spec: GridSpec, vocab: Vocabulary, instruction: str | None = None,
             region_of: Callable[[Ref], Sequence[tuple[int, int]]] | None = None,
             part_cells: Sequence[tuple[float, float, float] | None] | None = None) -> dict:
    """The ``ground --json`` document (CONTRACT.md) from per-node Locate answers (module docs).

    A place of the table (:func:`~.forms.is_place`) is a region, not a referent: its node neither
    resolves nor counts in the probability; as a place step's reference, ``region_of`` gives its
    ``(i, j)`` grid columns (the trained region map, :meth:`~.forms.Forms.place`) and the object goes
    to :func:`~.position.place_in_region` (``"reference": "table"``). A part of a whole is a region
    too: its whole is the referent (``"reference"`` its anchor, ``"part"`` which part), and in / on
    it the object goes to :func:`~.position.place_in_part` at ``part_cells[t]`` — per top-level
    expression ``t``, the expected cell of the part's Locate (None where it is no part)."""

    def anchor_at(cell: int, ref: Ref) -> str | None:
        ids = [a.id for a, c in zip(scene.anchors, cells) if c == cell]
        if len(ids) <= 1:
            return ids[0] if ids else None
        return max(ids, key=lambda i: own_score(i, ref))

    results = []  # per top-level expression: (anchor id or None, probability, all resolved)
    for tree, ref in zip(trees, program_refs(program)):
        prob, resolved, target = 1.0, True, None
        top = 1 if is_part(ref) else 0  # a part's referent is its whole, the next node
        for k, ((best, p_best, p_null), node) in enumerate(zip(tree, ref.walk())):
            if is_place(node, vocab):
                if k == 0:
                    target = "table"
                continue
            if is_part(node):
                continue  # a region, not a referent
            prob *= p_best
            has = p_best > p_null
            resolved = resolved and has
            if k == top:
                target = anchor_at(best, node) if has else None
        results.append((target, prob, resolved))

    steps, grounded = [], True
    it = held if held is not None else scene.held
    now = scene  # the scene as the steps so far leave it: a placed object stands where it was put
    r = iter(results)
    cells_of = iter(part_cells if part_cells is not None else [None] * len(results))
    for step in program.steps:
        if isinstance(step, Pick):
            target, prob, ok = next(r)
            next(cells_of)
            steps.append({"action": "pick", "target": target, "probability": round(prob, 6)})
            grounded &= ok and target is not None
            if target is not None:
                it = target
            continue
        if step.object == IT:
            obj, prob, ok_obj = it, 1.0, it is not None
        else:
            obj, prob, ok_obj = next(r)
            next(cells_of)
        ref_id, rprob, ok_ref = next(r)
        part_cell = next(cells_of)
        doc = {"action": "place", "object": obj, "reference": ref_id, "relation": step.relation,
               "position": None, "probability": round(prob * rprob, 6)}
        if is_part(step.reference):
            sel = step.reference.selector
            doc["part"] = {"noun": step.reference.noun, "selector": None if sel is None else sel.word}
        if ref_id is not None and part_cell is not None and vocab.preposition(step.relation).kind in (
                "support", "containment"):  # in / on a part of the whole
            placement = place_in_part(now, obj, ref_id, part_cell, doc["part"]["selector"], spec)
            doc["position"] = list(placement.position)
            doc["fits"] = placement.fits
        elif ref_id == "table":  # a place of the table
            placement = place_in_region(now, obj, region_of(step.reference) if region_of else (), spec)
            doc["position"] = list(placement.position)
            doc["fits"] = placement.fits
        elif ref_id is not None:
            reach = container_reach(step.reference.noun, vocab) if vocab.preposition(step.relation).kind == \
                "containment" and not is_part(step.reference) else 0  # in a container with an extent
            placement = place_position(now, obj, step.relation, ref_id, spec, vocab, reach=reach)
            doc["position"] = list(placement.position)
            doc["fits"] = placement.fits
        grounded &= ok_obj and ok_ref and obj is not None and ref_id is not None
        steps.append(doc)
        if obj is not None and doc["position"] is not None:
            now = _moved(now, obj, doc["position"])
        it = obj
    return {"instruction": instruction if instruction is not None else program.layout(), "steps": steps,
            "grounded": bool(grounded), "log_likelihood": round(float(log_likelihood), 6), "labels": labels}


def _moved(scene: Scene, anchor_id: str, position) -> Scene:
    """``scene`` with anchor ``anchor_id`` at ``position`` (where a place step puts it)."""
    pos = tuple(float(v) for v in position)
    return replace(scene, anchors=tuple(replace(a, position=pos) if a.id == anchor_id else a for a in scene.anchors))
