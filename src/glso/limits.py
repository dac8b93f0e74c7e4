"""The ranges of the integer options that every command shares: seeds and thread counts.

One rule each, checked here and nowhere else (the command line and the Python API call these):

* a **seed** is an integer ``0 <= seed <= 2**32 - 1`` (``MAX_SEED``). That is the range every
  generator glso seeds takes unchanged: numpy's legacy ``RandomState`` (terrains) and
  ``SeedSequence``, ``random.Random`` (which would silently use ``abs(seed)``, making -1 the same as
  1), torch's ``manual_seed`` and the MPPI sampler's 64-bit stream keys (a seed plus the samples
  drawn so far); booleans are not seeds.
* a **thread count** (MPPI rollout threads, torch threads) for new work is an integer
  ``1 <= n <= cpus``, ``cpus`` being ``os.cpu_count()`` of the machine that runs the work: the check
  runs in the process that does the work (for ``glso study --workers``, each run's threads are
  checked against the machine it runs on). More threads than CPUs only make a run slower (the
  threads take turns), so it is refused rather than accepted silently.
* a thread count that **reproduces** stored work (``glso runs verify`` evaluating a record again
  with the thread count it was made with: an MPPI result depends on it, so no other count can
  reproduce it) may exceed ``cpus``: the record was made on a larger machine, and taking turns
  changes the time, not the result. It is then accepted with one ``ThreadWarning`` line; above
  ``MAX_THREADS`` (no machine glso runs on; a damaged value) it is refused as well.

Both raise ``OptionError`` (a ``GlsoError``) with a one-line message that names the setting
(``seed``, ``threads``; the command line shows it as its flag).
"""

from __future__ import annotations

import os
import warnings
from typing import Any

from glso.errors import GlsoError

#: Largest seed: the range of a 32-bit unsigned integer, what every seeded generator takes as is.
MAX_SEED = 2**32 - 1
#: Largest thread count even for reproducing stored work: far above the machines glso runs on, so a
#: count beyond it is a damaged value (each thread gets its own ``MjData``), not a bigger machine.
MAX_THREADS = 1024


class OptionError(GlsoError):
    """An option's value is out of its range."""


class ThreadWarning(UserWarning):
    """Stored work is reproduced with more threads than this machine has CPUs (slower, same result)."""


def _integer(value: Any, what: str, kind: str, field: str) -> int:
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise OptionError(f"{what} {value!r}: expected an integer {kind}", field=field)
    return int(value.__index__())


def check_seed(seed: Any, what: str = "seed", field: str | None = None) -> int:
    """``seed`` as an int if ``0 <= seed <= MAX_SEED``; ``OptionError`` naming ``what`` otherwise
    (``field``: the setting named in ``what``, by default ``what`` itself)."""
    field = field or what
    value = _integer(seed, what, "seed", field)
    if not 0 <= value <= MAX_SEED:
        raise OptionError(f"{what} {value}: a seed must be in 0..{MAX_SEED} (2**32 - 1)", field=field)
    return value


def machine_cpus() -> int:
    """The CPUs of this machine (``os.cpu_count()``; 1 if unknown)."""
    return max(1, os.cpu_count() or 1)


def check_threads(threads: Any, what: str = "threads", *, reproduce: bool = False) -> int:
    """``threads`` as an int if ``1 <= threads <= machine_cpus()``; ``OptionError`` otherwise.

    ``reproduce``: the count that stored work was made with, to make it again: more than
    ``machine_cpus()`` (up to ``MAX_THREADS``) is accepted with a ``ThreadWarning``."""
    value = _integer(threads, what, "thread count", what)
    cpus = machine_cpus()
    if value < 1:
        raise OptionError(f"{what} {value}: must be at least 1", field=what)
    if reproduce and value > MAX_THREADS:
        raise OptionError(
            f"{what} {value}: more than {MAX_THREADS}, the most glso runs (a damaged value?)", field=what
        )
    if reproduce and value > cpus:
        warnings.warn(
            f"{what} {value}: more than the {cpus} CPU(s) of this machine, used to reproduce work made "
            "with that many (the threads take turns: slower, the same result)",
            ThreadWarning,
            stacklevel=2,
        )
    elif value > cpus:
        raise OptionError(
            f"{what} {value}: more than the {cpus} CPU(s) of this machine (threads would only take "
            f"turns); use 1..{cpus}",
            field=what,
        )
    return value


__all__ = [
    "MAX_SEED",
    "MAX_THREADS",
    "OptionError",
    "ThreadWarning",
    "check_seed",
    "check_threads",
    "machine_cpus",
]
