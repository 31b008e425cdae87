"""The reasoning layer's names and limits, importable without torch (the CLI's ``--help`` and
argument checks read them before anything heavy is loaded).

Every request past a limit is refused with :class:`~reground_ppl.errors.InferenceError` naming the
limit, before any work starts (README, "Robustness and cold start"):

* :data:`MAX_BUDGET` — exact enumeration streams :math:`N_c` configurations in chunks (memory is
  one chunk, bounded whatever :math:`N_c`), so the cap is on *time*: :math:`2^{24}` configurations
  took 33 s on 2 shared cores (``inference/exact_scaling.py``, N = 24).
* :data:`MAX_SAMPLES` — importance sampling keeps running sums, not the samples (memory bounded
  whatever ``S``); :math:`10^7` samples of a 50-anchor scene take ≈ 50 s.
* **Threads** (:func:`threads`): every inference call runs with one torch intra-op thread unless
  told otherwise — its batched likelihood calls are small (≤ 32k configurations), and on 2 shared
  cores two threads ran exact N = 10 13× slower than one. Override with ``n_threads=`` on the call,
  or the environment variable ``REGROUND_THREADS`` (``0``: leave torch's own setting alone).
* :data:`MAX_SEED` — seeds are any integer in :math:`[0, 2^{64} - 1]` (what ``torch.Generator``
  accepts).
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from typing import Iterator

from ..errors import Errors, InferenceError

__all__ = ["METHODS", "PROPOSALS", "DEFAULT_BUDGET", "MAX_BUDGET", "DEFAULT_SAMPLES", "MAX_SAMPLES",
           "MAX_SEED", "TARGET_ERROR", "TARGET_MAX_SAMPLES", "THREADS_ENV", "PROGRESS_MIN", "check_int", "threads", "progress_bar"]

METHODS = ("auto", "exact", "importance", "paper", "pyro")
PROPOSALS = ("prior", "instruction", "vocabulary")
DEFAULT_BUDGET = 1 << 20  # 1,048,576 configurations: N = 20 anchors at K = 2
MAX_BUDGET = 1 << 24  # 16,777,216 configurations
DEFAULT_SAMPLES = 10_000
MAX_SAMPLES = 10_000_000
MAX_SEED = (1 << 64) - 1
# `auto`'s importance sampling: the largest marginal's Monte Carlo standard error. Not 0.01: with
# 250 marginals (50 anchors × top-5) the worst error is ~3 standard errors, and a stop at 0.01 gave
# max errors up to 0.034 on the 20-scene benchmark (inference/results/importance_target_se0.01.csv);
# 0.005 keeps every scene's max error under 0.02 (README, "Robustness and cold start").
TARGET_ERROR = 0.005
TARGET_MAX_SAMPLES = 1_000_000  # the sample budget of a target-accuracy run unless one is given
THREADS_ENV = "REGROUND_THREADS"
PROGRESS_MIN = 1 << 20  # configurations or samples from which a progress bar is shown (on a terminal)


def check_int(name: str, value: object, low: int, high: int) -> int:
    """``value`` as an integer in ``[low, high]``, else :class:`InferenceError` naming both limits."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise InferenceError(Errors.I015.format(name=name, low=low, high=high, value=value))
    if not low <= value <= high:
        shown = f"{value:,}" if value.bit_length() < 200 else "an integer of over 60 digits"
        raise InferenceError(Errors.I016.format(name=name, shown=shown, low=low, high=high))
    return value


@contextmanager
def threads(n: int | None = None) -> Iterator[int]:
    """Run the body with ``n`` torch intra-op threads and restore the previous count after.

    ``n`` defaults to ``REGROUND_THREADS`` if set, else 1 (module docs); ``0`` leaves the count
    as it is. Yields the count in force."""
    import torch  # only inference calls this, and they have torch loaded already

    if n is None:
        raw = os.environ.get(THREADS_ENV, "").strip()
        try:
            n = int(raw) if raw else 1
        except ValueError:
            raise InferenceError(Errors.I017.format(name=THREADS_ENV, value=raw)) from None
    n = check_int("threads", n, 0, 1024)
    before = torch.get_num_threads()
    if n == 0 or n == before:
        yield before
        return
    torch.set_num_threads(n)
    try:
        yield n
    finally:
        torch.set_num_threads(before)


def progress_bar(total: int, show: bool | None, unit: str):
    """A tqdm bar on stderr, or ``None``. ``show=None``: only when stderr is a terminal and the
    work is long (``total`` ≥ :data:`PROGRESS_MIN`), so pipes and logs stay clean."""
    if show is None:
        show = total >= PROGRESS_MIN and bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, unit_scale=True, file=sys.stderr, leave=False, dynamic_ncols=True)
