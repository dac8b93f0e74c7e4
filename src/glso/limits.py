"""The ranges of the integer options that every command shares: seeds and thread counts.

One rule each, checked here and nowhere else (the command line and the Python API call these):

* a **seed** is an integer ``0 <= seed <= 2**32 - 1`` (``MAX_SEED``). That is the range every
  generator glso seeds takes unchanged: numpy's legacy ``RandomState`` (terrains) and
  ``SeedSequence``, ``random.Random`` (which would silently use ``abs(seed)``, making -1 the same as
  1), torch's ``manual_seed`` and the MPPI sampler's 64-bit stream keys (a seed plus the samples
  drawn so far); booleans are not seeds.
* a **thread count** (MPPI rollout threads, torch threads) is an integer ``1 <= n <= cpus``,
  ``cpus`` being ``os.cpu_count()`` of the machine that runs the work: the check runs in the
  process that does the work (for ``glso study --workers``, each run's threads are checked against
  the machine it runs on). More threads than CPUs only make a run slower (the threads take turns),
  so it is refused rather than accepted silently.

Both raise ``OptionError`` (a ``GlsoError``) with a one-line message that names the setting
(``seed``, ``threads``; the command line shows it as its flag).
"""

from __future__ import annotations

import os
from typing import Any

from glso.errors import GlsoError

#: Largest seed: the range of a 32-bit unsigned integer, what every seeded generator takes as is.
MAX_SEED = 2**32 - 1


class OptionError(GlsoError):
    """An option's value is out of its range."""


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


def check_threads(threads: Any, what: str = "threads") -> int:
    """``threads`` as an int if ``1 <= threads <= machine_cpus()``; ``OptionError`` otherwise."""
    value = _integer(threads, what, "thread count", what)
    cpus = machine_cpus()
    if value < 1:
        raise OptionError(f"{what} {value}: must be at least 1", field=what)
    if value > cpus:
        raise OptionError(
            f"{what} {value}: more than the {cpus} CPU(s) of this machine (threads would only take "
            f"turns); use 1..{cpus}",
            field=what,
        )
    return value


__all__ = ["MAX_SEED", "OptionError", "check_seed", "check_threads", "machine_cpus"]
