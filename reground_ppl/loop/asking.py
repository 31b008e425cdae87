"""The loop's side of a clarifying question: reason on an instruction keeping what a reply needs,
and hear the reply (:class:`~reground_ppl.reasoning.dialogue.Dialogue`).

:class:`Asking` holds the pending question of a :class:`~.loop.ClosedLoop` (at most one: a new
instruction drops it). :meth:`Asking.reason` is the relabelling the loop's ``decide`` runs — the
same inference, with the grounding likelihood kept so that a reply can be added to it as evidence;
:meth:`Asking.hear` takes the person's reply and returns the instruction's new answer.
"""

from __future__ import annotations

from typing import Any

from ..errors import ReplyError

__all__ = ["Asking"]


class Asking:
    """The pending question (if any) and the threshold the loop's answers use.

    :param threshold: the act/ask share or a stated risk's rule (default: the closed loop's
        calibration at its default risk, :func:`~reground_ppl.reasoning.risk.loop_threshold`)."""

    def __init__(self, threshold: float | None = None) -> None:
        self.threshold = threshold
        self.dialogue: Any = None
        self.instruction: str | None = None
        self.program: Any = None
        self.scene: Any = None

    @property
    def pending(self) -> str | None:
        """The question awaiting a reply, if any."""
        return self.dialogue.pending if self.dialogue is not None else None

    def reason(self, grounder, scene, program, instruction: str, method: str, seed: int, top_k: int | None = None):
        """Relabel ``scene`` for ``program`` (:func:`~reground_ppl.reasoning.relabel.relabel`, over
        each anchor's ``top_k`` candidates: its default when None); a question the answer asks
        becomes the pending one."""
        from ..grounding.likelihood import GroundingLikelihood
        from ..reasoning.dialogue import Dialogue
        from ..reasoning.relabel import relabel

        threshold = self.threshold
        if threshold is None:  # the stated risk's default, calibrated on the loop's own tables
            from ..reasoning.risk import loop_threshold

            threshold = loop_threshold()

        extra = {} if top_k is None else {"top_k": int(top_k)}

        def rerun(likelihood):
            return relabel(scene, program, likelihood, grounder=grounder, method=method, seed=seed,
                           instruction=instruction, clarify_threshold=threshold, **extra)

        likelihood = GroundingLikelihood(grounder, scene, program, held=scene.held)
        result = rerun(likelihood)
        self.dialogue = Dialogue(result, likelihood, rerun) if result.clarification is not None else None
        self.instruction, self.program, self.scene = instruction, program, scene
        return result

    def hear(self, text: str):
        """The reply to the pending question → the instruction's new answer (its ``dialogue``
        lists every exchange so far); the question stays pending while the answer asks again.

        :raises ReplyError: no question is pending, or the reply is empty / not text."""
        if self.dialogue is None:
            raise ReplyError("no question is pending: a reply answers the question the last instruction raised")
        result = self.dialogue.reply(text)
        exchanges = self.dialogue.to_json()
        if result.clarification is None:
            self.dialogue = None
        return result, exchanges

    def drop(self) -> None:
        """Forget the pending question (a new instruction, or a mode that never asks)."""
        self.dialogue = None
