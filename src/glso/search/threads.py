"""One thread for a searcher's own numerics: torch's pool and the BLAS pools of numpy and scipy.

A searcher's step (a GP fit, an acquisition's maximisation, a value network) works on small
matrices, where threads only add synchronisation; the machine's cores belong to the evaluations
(MPPI's rollout threads, ``--threads``) and to the other workers of a study. torch's intra-op pool is
set with ``torch.set_num_threads``. numpy and scipy each load their own OpenBLAS, whose pools start
with one thread per core: scipy's L-BFGS-B (the GP fits and the acquisition maximisation) calls it
thousands of times per step, and on a busy machine its idle threads cost the step about two thirds
of its CPU time (``benchmarks/blas_threads.py``, ``benchmarks/RESULTS.md``). The vectors and matrices
involved are far below OpenBLAS's threading thresholds, so results are the same bits with one thread
(tested: a seeded ``glso`` run's records are identical either way).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import torch
from threadpoolctl import ThreadpoolController

_controller: Any = None  # threadpoolctl's view of the BLAS libraries loaded (found once, on first use)


def blas_controller() -> Any:
    """threadpoolctl's controller of the BLAS libraries of this process (numpy's, scipy's)."""
    global _controller
    if _controller is None:
        import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS before the libraries are listed)
        _controller = ThreadpoolController()
    return _controller


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run the block with one torch thread and one thread in every BLAS pool; restore them after."""
    before = torch.get_num_threads()
    if before != 1:
        torch.set_num_threads(1)
    try:
        with blas_controller().limit(limits=1, user_api="blas"):
            yield
    finally:
        if before != 1:
            torch.set_num_threads(before)


__all__ = ["blas_controller", "single_threaded"]
