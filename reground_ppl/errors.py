"""The error catalogue: every fault a user can cause, in one place.

Each exception class is a :class:`RegroundError`; the CLI turns any of them into one ``error: …``
line on stderr and exit code 2 (CONTRACT.md). Anything else escaping is a bug (exit 1).

The messages are catalogued as in spaCy: :class:`Errors` holds one ``str.format`` template per
fault, under a code, and a module raises ::

    raise SceneError(Errors.S004.format(where=where, got=_show(value)))

never an inline f-string. A code is a family letter and three digits. The letter says which
exception carries the message (:data:`FAMILIES`):

======  =========================  ========================================================================
letter  exception                  faults
======  =========================  ========================================================================
``S``   :class:`SceneError`        the scene document (CONTRACT.md "Scene"): fields, ids, numbers, the file
``F``   :class:`OutputError`       outputs: ``--out`` and the files written
``W``   :class:`WeightsError`      shipped files: weights, their arrays and checksums, calibrations, cards
``V``   :class:`VocabularyError`   the vocabulary: unknown words, a malformed vocabulary file
``G``   :class:`GridError`         the grid and the table frame: an impossible workspace, malformed label configurations
``I``   :class:`InferenceError`    inference requests: sizes, budgets, proposals, priors, a risk outside the calibration
``P``   :class:`PlotError`         plots (``viz``): no rows, a missing column, a project file not found
``M``   :class:`SimulationError`   simulation requests: objects, scene seeds, frames, ``--out`` of a perception run
``L``   :class:`ParseError`        instructions: empty, too long, bad characters, unknown words, unreadable phrases
``R``   :class:`ReplyError`        replies to a question (``--answer``)
``E``   :class:`RegroundError`     the environment: variables such as ``REGROUND_THREADS``
``A``   :class:`ActionError`       action requests: trials and seeds of the arm's benchmark
``N``   :class:`ProgramError`      module programs: unknown words, impossible shapes, the JSON form, outdated forms weights
======  =========================  ========================================================================

A template's fields are its named placeholders (``{where}``, ``{count:,}``, ``{path!r}``: a
conversion or format spec is part of the template, so a caller passes the raw value). Every
template is used through ``.format(...)`` with exactly its fields as keywords — also one without
fields (``Errors.S017.format()``), so braces are escaped alike everywhere (``{{`` shows ``{``).

The code is not shown: the user sees the filled-in template and nothing else, so CONTRACT.md's
one-line rule and the messages the tests match stay as they are. It is for the source: searching
for ``S004`` finds the template and every place that raises it. Programming faults (a wrong
argument from code, not from a user) stay plain ``ValueError`` / ``TypeError`` and are not
catalogued.

To add a message: add the next free code of its family at the end of the family's block, with
the template as its value, and raise it as above. ``tests/test_errors_catalogue.py`` checks that
every code is well formed and defined once, no two templates are the same text, every template
formats with its fields, every code is raised somewhere with exactly those fields and by its
family's exception, and that the catalogued modules pass no inline message to an exception. A
new family is a new letter in :data:`FAMILIES` and a row in the table above and in the user
docs' (``docs/guide/limits.md``; the test checks the two tables agree).
"""

from __future__ import annotations

import re
import string

__all__ = [
    "RegroundError",
    "VocabularyError",
    "SceneError",
    "ParseError",
    "ProgramError",
    "GridError",
    "WeightsError",
    "InferenceError",
    "SimulationError",
    "ActionError",
    "PlotError",
    "OutputError",
    "ReplyError",
    "Errors",
    "FAMILIES",
    "CODE",
    "catalogue",
    "fields",
]


class RegroundError(ValueError):
    """Base of every bad-input error. ``str(err)`` is the one line shown to the user."""


class VocabularyError(RegroundError):
    """A word that is not in the vocabulary (or the vocabulary file is inconsistent)."""


class SceneError(RegroundError):
    """A scene document that does not follow CONTRACT.md's scene format."""


class ParseError(RegroundError):
    """An instruction the parser cannot turn into steps; the message names the word or part."""


class ProgramError(RegroundError):
    """A module program that names an unknown module word or has an impossible shape."""


class GridError(RegroundError):
    """A scene the grid preprocessor cannot encode (outside the grid, unknown attribute), or a
    workspace that is no box (bounds not finite, ``lo`` not below ``hi``)."""


class WeightsError(RegroundError):
    """Weights whose checksum, vocabulary or grid geometry do not match this build."""


class InferenceError(RegroundError):
    """An inference request that cannot be honoured (budget exceeded, bad method or sizes)."""


class SimulationError(RegroundError):
    """A simulation request with absurd parameters (object count, seeds, sizes)."""


class PlotError(RegroundError):
    """A plot request that cannot be drawn: no rows, a missing column, an unknown anchor or file."""


class OutputError(RegroundError):
    """An output that cannot be written (``--out`` unwritable, under a file, a directory where a
    file goes; standard output closed or full) — found before any work where it can be."""


class ActionError(RegroundError):
    """A robot request that cannot be meant: NaN or out-of-workspace positions, an unknown anchor,
    placing with an empty gripper, picking with a full one."""


class ReplyError(RegroundError):
    """A reply to a clarifying question that is no reply: empty, over-long, not text, or given
    when no question is pending."""


#: A code's family letter → the exception that carries its messages.
FAMILIES: dict[str, type[RegroundError]] = {
    "S": SceneError,
    "F": OutputError,
    "W": WeightsError,
    "V": VocabularyError,
    "G": GridError,
    "I": InferenceError,
    "P": PlotError,
    "M": SimulationError,
    "L": ParseError,
    "R": ReplyError,
    "E": RegroundError,
    "A": ActionError,
    "N": ProgramError,
}

#: What a code looks like: a family letter and three digits.
CODE = re.compile(r"^[A-Z][0-9]{3}$")


class Errors:
    """The message templates, one class attribute per code (module docs: what a code means, how to
    add one). ``Errors.S004.format(where=…, got=…)`` is the message."""

    # --- S: the scene document (anchoring/scene.py) ---------------------------------------------
    S001 = "anchors: duplicate id {id!r}"
    S002 = "held: {held!r} names no anchor"
    S003 = "no anchor {id!r} in the scene"
    S004 = "{where}: expected a non-empty string, got {got}"
    S005 = "{where}: {length} characters long; the limit is {limit}"
    S006 = "{where}: U+{code:04X} at position {index} is a lone surrogate (not text)"
    S007 = ("{where}: character U+{code:04X} at position {index} is not allowed in an id "
            "(control, separator, bidirectional, unassigned or private-use)")
    S008 = "{where}: expected a number, got {got}"
    S009 = "{where}: {got} is too large for a number"
    S010 = "{where}: must be finite, got {value!r}"
    S011 = "{where}: expected a non-empty object of {what} → probability, got {got}"
    S012 = "{where}: unknown {what} {got} (not in the vocabulary)"
    S013 = "{where}: {what} {got} listed twice"
    S014 = "{where}: probability {p} outside [0, 1]"
    S015 = "{where}: probabilities sum to {total:.6g} > 1"
    S016 = "{where}: unknown {kind} word {got}"
    S017 = "scene: expected a JSON object with an 'anchors' list"
    S018 = "{where}: unknown field {got}"
    S019 = "workspace: expected {{'x': [lo, hi], 'y': [lo, hi], 'z': [lo, hi]}}"
    S020 = "{where}: expected [lo, hi], got {got}"
    S021 = "{where}: lo {lo} must be below hi {hi}"
    S022 = "{where}: [{lo}, {hi}] must lie within ±{limit:g} m and span at least 1 µm"
    S023 = "{where}: missing field {field!r}"
    S024 = "{where}: expected a list, got {got}"
    S025 = "{where}: {count:,} anchors; the limit is {limit:,}"
    S026 = "{where}: expected an object, got {got}"
    S027 = "{where}: expected [x, y, z], got {got}"
    S028 = "{where}: {position} is outside the workspace"
    S029 = "held: expected an anchor id (a string), got {got}"
    S030 = "{source}: {reason}"
    S031 = "{source}: larger than the limit of {limit_mib} MiB"
    S032 = "{source} is not UTF-8: byte 0x{byte:02x} at offset {offset}"
    S033 = "{source} is not JSON: {reason} (line {line}, column {column})"
    S034 = "{source}: a number of over 4,300 digits (too long to read)"
    S035 = "{source}: nested too deeply; a scene has at most {limit} levels"
    S036 = "{source}: nested more than {limit} levels deep; a scene has at most {limit}"
    S037 = "{name} is not a valid number (JSON has no NaN or Infinity)"

    # --- F: outputs (files.py) ---------------------------------------------------------------
    F001 = "{option} {path!r}: cannot write in {directory!r}: {reason}"
    F002 = "{option}: empty path"
    F003 = "{option} {path!r}: contains a NUL character"
    F004 = "{option} {path!r}: not a valid file name"
    F005 = "{option} {path!r}: is a directory (a file name is expected)"
    F006 = "{option} {path!r}: exists and is not a directory"
    F007 = "{option} {path!r}: {reason}"
    F008 = "{option} {path!r}: {base!r} is not a directory"
    F009 = "{option} {path!r}: {name!r} exists there as a directory"
    F010 = "standard output: {reason}"

    # --- W: shipped files (files.read_verified, grounding/weights.py, arrays.py, forms_weights.py,
    # reasoning/risk.py, perception/classifier.py); {what} names the kind of file -------------------
    W001 = "{what} {path!r}: {size:,} bytes, over the limit of {limit_mib} MiB"
    W002 = "{what} {path!r}: {reason}{hint}"
    W003 = "{what} {path!r}: no checksum file {checksum!r} ({reason})"
    W004 = "checksum file {checksum!r}: not a sha256 line (expected '<64 hex digits>  {name}')"
    W005 = "{what} {path!r}: sha256 does not match {checksum!r} (corrupt or altered)"
    W006 = ("weights file {path!r}: not a torch weights archive (a bare pickle or another format "
            "is refused unread)")
    W007 = "weights file {path!r} cannot be read ({kind}: {detail})"
    W008 = "weights file {path!r}: not a grounder weights file"
    W009 = "weights file {path!r}: unreadable metadata"
    W010 = "weights file {path!r}: metadata is not an object with a 'grid' object"
    W011 = "{what} {path!r}: format {found!r}, expected {expected!r}"
    W012 = ("{what} {path!r} was trained for vocabulary {theirs!r}, this build has {ours!r}: "
            "retrain with `{command}`")
    W013 = ("{what} {path!r} were trained for vocabulary {theirs!r}, this build has {ours!r}: "
            "retrain with `{command}`")
    W014 = "{what} {path!r} was trained for a {theirs} grid, this build uses {ours}"
    W015 = "{what} {path!r} were trained for a {theirs} grid, this build uses {ours}"
    W016 = "weights file {path!r}: metadata 'grid.workspace' is not three [lo, hi] pairs"
    W017 = "{what} {path!r}: tensor {key!r} missing, of the wrong shape or not finite"
    W018 = "weights file {path!r}: the training constraints are incomplete or malformed"
    W019 = "weights arrays {path!r}: {weights!r} is over the size limit"
    W020 = "weights arrays {path!r}: {weights!r}: {reason}"
    W021 = "weights arrays {path!r}: {weights!r} does not match its checksum file"
    W022 = "weights arrays {path!r}: not a readable safetensors file with reground metadata"
    W023 = "weights arrays {path!r}: exported from another weights file than {weights!r} (re-run `reground train`)"
    W024 = "forms weights {path!r}: not a readable safetensors file"
    W025 = "risk calibration {path!r}: malformed ({kind})"
    W026 = "risk calibration {path!r}: class {cls}: {wrong} wrong of {n} scenes"
    W027 = ("classifier weights: {path!r} is missing (retrain with `reground train --model classifier "
            "--out {name}`, or set {env} to a folder holding {name} and {card})")
    W028 = "classifier card {path!r} is not valid JSON: {detail}"
    W029 = "classifier card {path!r}: no 'sha256' string"
    W030 = "classifier weights {path!r}: sha256 {actual}… does not match the recorded {expected}…"
    W031 = "classifier weights {path!r} are not a readable safetensors file: {detail}"
    W032 = "classifier weights {path!r}: metadata or tensor missing or malformed ({kind}: {detail})"
    W033 = "classifier weights {path!r}: categories are not names"
    W034 = "classifier weights name category {category!r}, not in the vocabulary"
    W035 = "classifier weights were trained for other colour words or histogram bins"
    W036 = "classifier weights {path!r} were trained on {crop}-pixel crops, not {expected}"
    W037 = "classifier weights {path!r} do not fit the network: {detail}"
    W038 = ("{what} {path!r} were trained on other grid semantics ({theirs!r}, this build has {ours!r}: "
            "grounding/semantics.py changed): retrain with `{command}`")

    # --- V: the vocabulary (vocabulary.py) ----------------------------------------------------
    V001 = "unknown noun {name!r}: not in the vocabulary"
    V002 = "unknown adjective {name!r}: not in the vocabulary"
    V003 = "unknown category {name!r}: not a noun of the vocabulary"
    V004 = "unknown {kind} {name!r}"
    V005 = "vocabulary: {kind} spelling {spelling!r} maps to both {first!r} and {second!r}"
    V006 = "malformed ({kind}: {detail})"
    V007 = "every name, alias and verb must be a non-empty string"
    V008 = "vocabulary: a {kind} is listed twice"
    V009 = "vocabulary: {kind} {name!r} has unknown kind {value!r}"
    V010 = "vocabulary file {path!r}: {reason}"
    V011 = "vocabulary file {path!r} is not UTF-8 (byte offset {offset})"
    V012 = "vocabulary file {path!r} is not JSON: {detail}"

    # --- G: the grid and the table frame (frame.py, grounding/likelihood.py) -----------------
    G001 = "workspace.{axis} must be two finite numbers lo < hi, got {bounds}"
    G002 = "configurations must be a (B, {n}) tensor of noun indices, got {got}"
    G003 = "configurations must hold integer noun indices, got {dtype}"
    G004 = "configurations: noun indices must lie in 0..{high}"

    # --- I: inference requests (reasoning/risk.py, model.py, importance.py, limits.py, exact.py, paper.py,
    # brute.py; viz/queries.py; cli/relabel.py)
    I001 = ("risk: {eps!r} is outside the calibrated range [{lo:.4g}, {hi:g}] ({n} calibration scenes "
            "in the smallest class; {command} rebuilds it)")
    I002 = "risk: {eps!r} allows no wrong action on the {n} scenes of class {cls}"
    I003 = "top-k: expected an integer >= 1, got {k!r}"
    I004 = "candidates: ids, labels and priors must have one entry per anchor"
    I005 = "candidates: anchor {id!r} needs one prior per candidate label"
    I006 = "candidates: anchor {id!r} prior must be probabilities summing to 1"
    I007 = "likelihood returned shape {shape} for {n} configurations"
    I008 = "likelihood returned NaN or +inf"
    I009 = "instruction proposal: weight must be in [0, 1) and temperature > 0"
    I010 = "vocabulary proposal: epsilon and weight must be in [0, 1)"
    I011 = "proposal: expected one of {choices}, got {name!r}"
    I012 = "target error: expected a number in (0, 0.5), got {value!r}"
    I013 = "chunk must be an integer >= 1, got {value!r}"
    I014 = ("importance sampling: all {drawn} samples have zero weight; the instruction has no support "
            "under the proposal")
    I015 = "{name}: expected an integer in [{low:,}, {high:,}], got {value!r}"
    I016 = "{name}: {shown} is outside [{low:,}, {high:,}] (the limit)"
    I017 = "{name}: expected a non-negative integer, got {value!r}"
    I018 = "what-if: {label!r} is not one of {id!r}'s top-{k} labels {labels}"
    I019 = "prior: expected a probability in [0, 1], got {p!r}"
    I020 = "prior sweep: {id!r} must list {label!r} and another label, has {labels}"
    I021 = "the instruction has zero likelihood under every label configuration"
    I022 = ("exact inference: {n:.3g} label configurations exceed the budget of {budget:,} "
            "({anchors} anchors, top-{k}); use --method importance (or auto)")
    I023 = ("Pyro enumeration: {enumerated} enumerated anchors exceed its einsum limit of "
            "{limit}; use the fast exact path or --method importance")
    I024 = "method: expected one of {choices}, got {name!r}"
    I025 = "--target-error applies to importance sampling, not --method {method}"

    # --- P: plots (viz/) ----------------------------------------------------------------------
    P001 = "{what}: no rows for method {method!r}"
    P002 = "key name {name!r}: expected a non-empty name without '::' or a newline"
    P003 = "project path {path!r}: expected a relative path inside the project"
    P004 = "project file {path!r} not found under {root!r} (run from a source checkout)"
    P005 = "results file {path!r} cannot be read: {reason}"
    P006 = "{what}: no rows to plot"
    P007 = "{what}: column {column!r} is missing"
    P008 = "image: expected an (H, W) or (H, W, 3) array, got {got}"
    P009 = "overlay: {masks} masks for {ids} anchor ids"
    P010 = "{what}: no {items}"
    P011 = "frame strip: n must be >= 1, got {n}"
    P012 = "error vs samples: no positive finite errors"
    P013 = "notebook key {name!r} printed twice"
    P014 = "role {role!r}: expected one of {choices}"
    P015 = "labels: {name!r} names no anchor"
    P016 = "labels: expected {n} labels (one per anchor), got {got}"
    P017 = "locate map: cells of shape {cells}, the grid is {grid}"

    # --- M: simulation requests (perception/requests.py, cli/perceive.py) ---------------------
    M001 = "objects: expected an integer, got {got!r}"
    M002 = "objects: {n} is outside 1..{max}"
    M003 = "scene-seed: expected an integer in 0..{max}, got {got!r}"
    M004 = "frames: {n} is outside 1..{max}"
    M005 = "out: {path!r} exists and is not a directory"
    M006 = "out: the parent directory of {path!r} does not exist"

    # --- L: instructions (cli/ground.py, language/parse.py) -----------------------------------
    L001 = "instruction: empty"
    L002 = "instruction: invalid character U+{code:04X} (a lone surrogate, not text) at position {index}"
    L003 = "instruction: invalid character U+{code:04X} at position {index}"
    L004 = "instruction must be a string, got {got}"
    L005 = "instruction is {length} characters long; the limit is {limit}"
    L006 = "empty instruction: say what to do, e.g. 'pick up the red mug'"
    L007 = "instruction ends early after {context!r}: expected {expected}"
    L008 = "unknown {kind} {word!r} in {text!r}: it is not in the vocabulary"
    L009 = "unexpected {word!r} after {context!r}: expected {expected}"
    L010 = "dangling {context!r} at the end: expected another step after it"
    L011 = "no action verb in {text!r}: start with e.g. 'pick up' or 'put'"
    L012 = ("unknown action verb {word!r} in {text!r}: use a pick verb (e.g. 'pick up', 'grab') or a put "
            "verb (e.g. 'put', 'place')")
    L013 = ("no action verb in {text!r} (found {word!r} where the action should be): "
            "start with e.g. 'pick up' or 'put'")
    L014 = "'both' in {text!r} needs two objects ('both the soup and the sauce') or a plural ('both mugs')"
    L015 = "cannot {phrase} {word!r} in {context!r}: name the object to pick (e.g. 'the red mug')"
    L016 = "{phrase!r} without a destination in {context!r}: say where, e.g. 'on the plate'"
    L017 = "'it' takes no description ({description!r}) in {context!r}"
    L018 = ("placing {destination!r} is not supported yet in {context!r}: name one object to put it next to, "
            "on, or in")
    L019 = "a put step has one destination; {destination!r} and {other!r} are two in {context!r}"
    L020 = "{context!r} has no noun: expected {expected} after it"
    L021 = "{context!r}: say where to count from, e.g. 'the second mug from the left'"
    L022 = ("{word!r} after {context!r} in {text!r}: 'it' can only be the object a put step places; name the "
            "object instead")
    L023 = "relation {context!r} has no object in {text!r}: say what it is relative to"
    L024 = "'between' has no objects in {text!r}: say 'between the plate and the ramekin'"
    L025 = ("'between' needs two objects in {text!r}, got one ({first!r}): "
            "say 'between the plate and the ramekin'")
    L026 = "{words!r} in {text!r} has nothing to join with 'and'"
    L027 = "{words!r} in {text!r}: {target!r} already says which one"

    # --- R: replies (cli/relabel.py) ----------------------------------------------------------
    R001 = "--answer {n}: {reason}"

    # --- E: the environment (cli/__init__.py) -------------------------------------------------
    E001 = "{name}: expected a positive integer, got {raw!r}"
    E002 = "{name}: expected an integer in [1, 1024], got {n}"

    # --- A: action requests (cli/bench_action.py) ---------------------------------------------
    A001 = "trials: {n} is outside 1..{max}"
    A002 = "seed: {seed} must be non-negative"

    # --- N: module programs (language/program.py, grounding/executor.py, likelihood.py) -------
    N001 = "program: no steps"
    N002 = "program: unknown action {action!r}"
    N003 = "program: a destination needs both 'relation' and 'reference'"
    N004 = "program: unknown preposition {preposition!r}"
    N005 = "program: the object must be a referring expression or 'it', got {got!r}"
    N006 = "program: unknown noun {noun!r}"
    N007 = "program: unknown adjective {adjective!r}"
    N008 = "program: 'between' needs two objects"
    N009 = "program: {preposition!r} takes one object"
    N010 = "program: unknown selector {selector!r}"
    N011 = "program: selector rank must be ≥ 1, got {rank}"
    N012 = "program: a count must be ≥ 2, got {count}"
    N013 = "{where}: expected a referring expression with a 'noun'"
    N014 = "{where}: 'adjectives' and 'relations' must be lists"
    N015 = "{where}.relations[{index}]: expected a preposition and an object"
    N016 = "{where}.relations[{index}].objects: expected two objects"
    N017 = "{where}.selector: expected a 'word' and an integer 'rank'"
    N018 = "{where}.count: expected an integer"
    N019 = "program: expected a list of steps"
    N020 = "{where}: 'action' must be one of {choices}"
    N021 = "{where}: a destination needs a 'relation'"
    N022 = "{where}: a place step needs a 'relation'"
    N023 = ("the grounder cannot execute {why} yet: it grounds pick and place with nouns, adjectives, the "
            "vocabulary's spatial relations, between, not, superlatives, ordinals, the places of the table, "
            "the parts of a whole and the inside of a container")
    N024 = "no referring expressions to batch"
    N025 = "expressions of different structure cannot share a batch"
    N026 = "program: that superlative names no place of the table"
    N027 = "program: {reason}"
    N028 = ("the forms weights have no trained {module} module (they predate it): retrain them with "
            "`reground train --model forms`")
    N029 = "grids must have shape (B, {shape}, C), got {got}"


def catalogue() -> dict[str, str]:
    """Every code of :class:`Errors` and its template, in the order they are defined."""
    return {name: value for name, value in vars(Errors).items() if CODE.match(name)}


def fields(template: str) -> tuple[str, ...]:
    """The named fields of a template, each once, in order of first appearance.

    ``fields(Errors.S015)`` is ``("where", "total")``."""
    out: list[str] = []
    for _, name, _, _ in string.Formatter().parse(template):
        if name is not None and name not in out:
            out.append(name)
    return tuple(out)
