r"""The closed loop with a person who answers (issue 22): tables where two objects fit the named
category by perception, a simulated person who replies from the simulator's truth.

**Tables** (:func:`pair_objects`, :func:`pair_table`): seeded tables of 5–8 objects holding both
members of a confusable pair (mug/pot, ball/orange, cup/can; in one colour half the time) among
others of the simulator's categories, placed as the closed-loop benchmark places them
(:func:`~.tasks.scatter`), built and perceived as there. Perception tells the pair apart well on a
clean table (three fused frames: ≥ 0.92 on 14 of 16 pair objects of tables 0–7), so the benchmark
makes it uncertain — and *calibrated*, as the risk's calibration scenes are — once, after the
first perception (:func:`uncertain_pair`; the benchmark reads the truth here, as the oracle
condition does, the loop never): the anchor of each pair object gets the belief
``{A: p, B: 1 − p}`` over the pair's members (its whole belief: no mass left on a third label), :math:`p \sim U(` :data:`PAIR_CONFIDENCE` :math:`)`,
where A is the object's true category with probability :math:`p` (else the other member), seeded
per table and object (:meth:`~reground_ppl.anchoring.system.AnchoringSystem.revise`, so later fusion
and the loop's own revisions build on it). Among anchors given a label at probability :math:`p`, a
share :math:`p` are that label — perception's probabilities taken at their word. The meant object is one the
arm can grasp (:func:`~.tasks.graspable`, as the closed-loop benchmark's tasks). A table qualifies
for a noun :math:`N`
when exactly one object *is* an :math:`N` (so "the :math:`N`" means one object) and at least two
anchors list :math:`N` with perception's probability in :data:`UNCERTAIN` — both labels uncertain.
The task: "pick up the :math:`N`". Tables that do not qualify are skipped (and counted).

**The person** (:class:`Person`) knows which object is meant (the truth) and answers the robot's
question about the offered anchors: "neither" when the meant object is none of them (by the
truth matching of the last frame), yes / no to a single offer, else what tells the meant object
apart from the other options — its true colour when the options' perceived colours differ and no
other option is truly of that colour, else a
side (the table frame's left/right, front/back, by the anchors' positions), else its place in the
question. The phrasings (:data:`PHRASES`) were written for this benchmark, apart from the reply
parser's tests (tests/test_dialogue.py).

A rollout (:func:`rollout`) is judged on the simulator's final poses
(:func:`~.tasks.satisfied`): ``success`` (the meant object held, nothing else lifted or knocked),
``answers`` (replies used), ``wrong_action`` (the arm was sent to pick an object other than the
meant one, whether the grasp succeeded or not), ``stage`` (:func:`stage`: where a failure began).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .tasks import CONFUSABLE, Task, graspable, satisfied, scatter

__all__ = ["UNCERTAIN", "PAIR_CONFIDENCE", "PHRASES", "Person", "pair_objects", "uncertain_pair", "pair_table",
           "rollout", "summarise", "stage", "STAGES", "BRANCHES", "branch_rule", "rule_share", "rollouts"]

UNCERTAIN = (0.2, 0.8)  # perception's probability of the named noun on both fitting anchors
PAIR_CONFIDENCE = (0.2, 0.8)  # perception's probability of the top label on each pair object's anchor
PHRASES = {  # the simulated person's ways of saying it (not the parser tests' phrasings)
    "colour": ("it's the {c} one", "{c}", "I want the {c} one", "the {c} one, please", "that {c} one",
               "the {c} one I think", "umm, {c}", "the one that's {c}", "go with the {c} one", "{c} one",
               "I'd like the {c} one", "it is the {c} one"),
    "side": ("the one over on the {s}", "the {s} one", "on the {s}", "the one more to the {s}",
             "it's the one at the {s}", "the one on the {s} side", "it's to the {s}", "the one towards the {s}",
             "{s} one please"),
    # the person stands at the table's front edge: front is near them, back is far
    "side front": ("the one closer to me", "the near one", "the one in front", "the one nearest me"),
    "side back": ("the one further away", "the far one", "the one at the back", "the one further from me"),
    "ordinal": ("the {o} one you said", "{o}", "your {o} one", "the {o}", "the {o} you mentioned",
                "the {o} option", "{o} one please", "I'd say the {o}"),
    "none": ("none of those", "neither one", "it's neither", "no, neither of them", "neither of those two",
             "it's not one of those", "not either of them", "no, it's a different one"),
    "yes": ("yes, that's it", "yep", "yes please", "exactly", "yeah, that one", "that's the one", "correct",
            "sure, that one"),
    "no": ("no, not that one", "nope", "no", "no, that's not it", "nah", "no, wrong one"),
}
ORDINAL_WORDS = ("first", "second", "third")


@dataclass
class Person:
    """Answers from the truth (module docstring); ``k`` turns the phrase bank (a seeded choice)."""

    meant_anchor: str | None  # the anchor matched to the meant object (None: not perceived)
    meant_colour: str
    k: int = 0
    true_colours: dict | None = None  # anchor → the true colour of the object matched to it

    def reply(self, loop, options: list[str]) -> str:
        """The reply to a question offering ``options`` (anchor ids, in the question's order)."""
        self.k += 1
        scene = loop.scene()

        def say(kind: str, **fields) -> str:
            bank = PHRASES[kind]
            return bank[self.k % len(bank)].format(**fields)

        if len(options) == 1:
            return say("yes" if options[0] == self.meant_anchor else "no")
        if self.meant_anchor not in options:
            return say("none")
        anchors = {i: scene.anchor(i) for i in options}

        def colour(a):
            dist = a.attribute("color")
            return max(dist.items(), key=lambda kv: kv[1])[0] if dist else None

        others = [anchors[i] for i in options if i != self.meant_anchor]
        me = anchors[self.meant_anchor]
        truth = self.true_colours or {}
        # a colour tells the meant one apart when the question named the options' colours apart and
        # the person sees no other option in that colour (a blue cup and a blue can: not "the blue one")
        if colour(me) is not None and all(colour(o) not in (None, colour(me)) for o in others) \
                and all(truth.get(i) != self.meant_colour for i in options if i != self.meant_anchor):
            return say("colour", c=self.meant_colour)
        for axis, (plus, minus) in ((1, ("left", "right")), (0, ("back", "front"))):
            gaps = [me.position[axis] - o.position[axis] for o in others]
            for side, fits in ((plus, all(g > 0.05 for g in gaps)), (minus, all(g < -0.05 for g in gaps))):
                if fits:  # front / back in the person's own words on every second turn of the bank
                    own = PHRASES.get(f"side {side}")
                    return own[self.k // 2 % len(own)] if own and self.k % 2 else say("side", s=side)
        return say("ordinal", o=ORDINAL_WORDS[options.index(self.meant_anchor)])


def pair_objects(table_seed: int) -> list:
    """A seeded table holding both members of a confusable pair (module docstring)."""
    from ..perception.sim import CATEGORIES, make_object

    for attempt in range(50):
        rng = np.random.default_rng([int(table_seed), 22, attempt])
        pair = CONFUSABLE[int(rng.integers(len(CONFUSABLE)))]
        colour = None
        objs = []
        for k, cat in enumerate(pair):
            obj = make_object(f"sim-{k + 1}", cat, rng, color=colour)
            colour = obj.color if rng.random() < 0.5 else None
            objs.append(obj)
        others = [c for c in CATEGORIES if c not in pair]
        for k, cat in enumerate(rng.choice(others, size=int(rng.integers(3, 7)), replace=False)):
            objs.append(make_object(f"sim-{k + 3}", str(cat), rng))
        table = scatter(objs, rng)
        if table is not None:
            return table
    raise ValueError(f"pair table {table_seed}: cannot place the objects")  # pragma: no cover


def uncertain_pair(loop, objects: list, table_seed: int) -> None:
    """Make perception uncertain and calibrated between the pair's members, once (module docstring).
    ``objects[:2]`` are the pair."""
    from .bench import truth_matching

    match = truth_matching(loop)
    pair = (objects[0].category, objects[1].category)
    for k, obj in enumerate(objects[:2]):
        if obj.id not in match:
            continue
        rng = np.random.default_rng([int(table_seed), 7, k])
        p = float(rng.uniform(*PAIR_CONFIDENCE))
        other = pair[1 - k]
        top, second = (obj.category, other) if rng.random() < p else (other, obj.category)
        # the whole belief, not only the pair's share of it: perception's mass on a third label
        # (a ball seen as an apple) would otherwise stay and uncalibrate the pair
        belief = {c: 0.0 for c in loop.anchoring.categories}
        belief.update({top: p, second: 1.0 - p})
        loop.anchoring.revise(match[obj.id], belief)


def pair_table(table_seed: int, frames: int = 3):
    """The built, perceived loop and the task when the table qualifies (module docstring), else
    ``(loop, None, None)``; the caller closes the loop."""
    from .bench import _build, truth_matching

    objects = pair_objects(table_seed)
    loop = _build(table_seed, objects, frames)
    uncertain_pair(loop, objects, table_seed)
    scene = loop.scene()
    match = truth_matching(loop)
    for pair in CONFUSABLE:
        for noun in pair:
            fitting = [a.id for a in scene.anchors if UNCERTAIN[0] <= a.labels.get(noun, 0.0) <= UNCERTAIN[1]]
            meant = [o for o in objects if o.category == noun]
            if len(fitting) >= 2 and len(meant) == 1 and match.get(meant[0].id) in fitting and graspable(meant[0]):
                task = Task(table_seed, "pick", (f"pick up the {noun.replace('_', ' ')}",), meant[0].id)
                colours = {match[o.id]: o.color for o in objects if o.id in match}
                return loop, task, Person(match[meant[0].id], meant[0].color, k=table_seed, true_colours=colours)
    return loop, None, None


def rollout(table_seed: int, max_answers: int = 2, frames: int = 3, threshold=None) -> dict | None:
    """One qualifying table's task with the person answering; ``None`` when the table does not
    qualify. ``threshold``: the act/ask share or a stated risk's rule (default: the default risk's)."""
    start = time.perf_counter()
    loop, task, person = pair_table(table_seed, frames)
    with loop:
        if task is None:
            return None
        loop.asking.threshold = threshold
        report = loop.decide(task.instructions[0])
        first = report.relabel or {}
        first_target = ((report.grounding or {}).get("steps") or [{}])[0].get("target")
        questions, answers, replies = (1 if report.clarification else 0), 0, []
        while report.clarification is not None and answers < max_answers:
            options = list(report.relabel.get("options") or [])
            text = person.reply(loop, options)
            replies.append(text)
            answers += 1
            report = loop.hear(text)
            questions += 1 if report.clarification else 0
        loop.execute(report, perceive=False)
        poses = {i: loop.world.pose4(i) for i in loop.world.objects}
        picked = [a["anchor"] for a in report.actions if a["action"] == "pick"]  # commanded, done or not
        ok = satisfied(task, poses)
        wrong = bool(picked and picked[0] != person.meant_anchor)
        grasped = any(a["action"] == "pick" and a["executed"] for a in report.actions)
        return {"table_seed": table_seed, "instruction": task.instructions[0], "meant": person.meant_anchor,
                "questions": questions, "answers": answers, "replies": replies, "success": ok,
                "asked_unanswered": report.clarification is not None,
                "outcome": (report.relabel or {}).get("outcome"),
                "wrong_action": wrong, "acted": bool(picked), "grasped": grasped,
                "stage": stage(ok, wrong, answers, bool(picked), grasped),
                "seconds": round(time.perf_counter() - start, 2),
                # the first decision, to read what another threshold would have done: its share and the
                # referent the step would act on without asking (the grounding under the MAP labels)
                "first_share": first.get("referent_probability"), "first_outcome": first.get("outcome"),
                "first_target": first_target}


BRANCHES = ("act", "ask")  # the first decision of a table acts, or asks


def branch_rule(branch: str):
    """The rule that sends the first decision down ``branch`` whatever its share: contested steps
    act at share 0 (``"act"``) or always ask (``"ask"``); after a reply the clear class's share, the
    floor, decides — as under every calibrated rule and the fixed 2/3 share."""
    import math

    from ..reasoning.risk import FLOOR, RiskRule

    return RiskRule(math.nan, {"clear": FLOOR, "contested": 0.0 if branch == "act" else math.inf})


def rule_share(rule, cls: str = "contested") -> float:
    """The ``>=`` share of ``rule`` (a :class:`~reground_ppl.reasoning.risk.RiskRule` or a share) for ``cls``."""
    return rule.for_class(cls) if hasattr(rule, "for_class") else float(rule)


def rollouts(table_seed: int, rules: dict, max_answers: int = 2, frames: int = 3) -> dict | None:
    r"""One qualifying table under each of ``rules`` (name → rule), or ``None`` when it does not qualify.

    Under any rule the first decision either acts or asks, and what follows depends on that alone:
    acting executes the same grounding, and after a question every rule decides at the clear
    class's share (:data:`~reground_ppl.reasoning.risk.FLOOR`). So the table's first decision is
    taken once at share 0 (:func:`~.calibration.table_row`: its share :math:`s`, whether it can act
    at all), each branch a rule takes is rolled out once (:func:`rollout` under
    :func:`branch_rule`), and a rule acts iff the decision can act and :math:`s \ge` its share.
    Returns ``{"decision": …, "branches": {branch: row}, "rules": {name: branch}}``."""
    from .calibration import table_row

    decision = table_row(table_seed, frames)
    if decision is None:
        return None
    chosen = {name: "act" if decision["acts"] and decision["s"] >= rule_share(rule, decision["class"]) else "ask"
              for name, rule in rules.items()}
    if not decision["acts"]:  # a question to keep "the N" unique, or no referent: no share decides
        chosen = dict.fromkeys(rules, "act")
    branches = {b: rollout(table_seed, max_answers, frames, threshold=branch_rule(b)) for b in BRANCHES
                if b in chosen.values()}
    return {"decision": decision, "branches": branches, "rules": chosen}


STAGES = ("wrong referent, not asked", "wrong referent after an answer", "not settled", "grasp failed",
          "disturbed")


def stage(success: bool, wrong: bool, answers: int, acted: bool, grasped: bool) -> str | None:
    """The first stage that went wrong (:data:`STAGES`), ``None`` on success: the decision (the arm
    sent to another object, with or without an answer), the dialogue (still asking, or "cannot
    tell", after the replies), the grasp of the meant object, or something else moved."""
    if success:
        return None
    if wrong:
        return STAGES[1] if answers else STAGES[0]
    if not acted:
        return STAGES[2]
    return STAGES[3] if not grasped else STAGES[4]


def summarise(rows: list[dict]) -> dict:
    """Success (all, with at most one answer), wrong actions, questions and answers over the rows,
    failures by stage; the one-sided 95 % Clopper–Pearson bounds of success with at most one
    answer (lower) and of the wrong-action rate (upper)."""
    from ..reasoning.risk import upper_bound

    n = len(rows)
    if not n:
        return {"tables": 0}
    ok1 = [r for r in rows if r["success"] and r["answers"] <= 1]
    wrong = sum(r["wrong_action"] for r in rows)
    return {"tables": n, "success": sum(r["success"] for r in rows) / n,
            "success_at_most_one_answer": len(ok1) / n,
            "success_at_most_one_answer_lower95": 1.0 - upper_bound(n - len(ok1), n),
            "wrong_actions": wrong, "wrong_action_rate": wrong / n, "wrong_action_upper95": upper_bound(wrong, n),
            "asked": sum(r["questions"] > 0 for r in rows) / n,
            "questions_mean": sum(r["questions"] for r in rows) / n,
            "answers_mean": sum(r["answers"] for r in rows) / n,
            "failed_by_stage": {s: sum(r.get("stage") == s for r in rows) for s in STAGES},
            "seconds_per_table": sum(r["seconds"] for r in rows) / n}
