"""The record of one step of a search run: the design the searcher proposed and its evaluation.

``glso.search.runner`` makes records and ``glso.records.store`` keeps them; searchers learn from them
(``Searcher.tell``) and reports read them back. ``best_record`` is a run's best design by the rule that
every report and the command line share.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glso.design.design_file import Design, loads_design


@dataclass
class Record:
    """One design sent to the evaluator, or one repeat answered from the run's cache.

    ``step`` numbers every record of a run from 0. ``counted`` records use up the budget;
    ``eval_index`` numbers them from 1 (None for records that do not count: repeats, and invalid
    designs that the method resamples). ``reward`` follows the method's invalid policy: GLSO's
    scores (3.8 self-collision, 4.0 blow-up) under ``SCORE_INVALID``, None for rejected designs. A *replicate*
    (a design the run had evaluated, simulated again on the searcher's request with this step's MPPI
    seed) is an ordinary evaluation (``repeat`` false, counted like any other) whose ``info`` holds
    ``replicate_of``, the step of the design's first evaluation.
    """

    step: int
    eval_index: int | None
    latent: np.ndarray | None
    design_json: str
    design_hash: str
    reward: float | None
    valid: bool
    reason: str | None
    seconds: float
    physics_steps: int
    repeat: bool
    repeat_of: int | None
    counted: bool
    mppi_seed: int
    threads: int
    info: dict[str, Any] = field(default_factory=dict)
    inputs: np.ndarray | None = None  # executed MPPI inputs, dof x control steps

    @property
    def replicate_of(self) -> int | None:
        """The step of the design's first evaluation when this record is a replicate, else None."""
        value = self.info.get("replicate_of")
        return None if value is None else int(value)

    def design(self) -> Design:
        """The stored design."""
        return loads_design(self.design_json, f"<step {self.step}>")

    @property
    def rules(self) -> tuple[int, ...] | None:
        data = json.loads(self.design_json)
        rules = data.get("rules")
        return None if rules is None else tuple(rules)


def best_record(records: list[Record]) -> Record | None:
    """The counted record with the highest reward (valid designs first; earliest on ties)."""
    best = None
    for valid_only in (True, False):
        for r in records:
            if not r.counted or r.reward is None or (valid_only and not r.valid):
                continue
            if best is None or r.reward > best.reward:
                best = r
        if best is not None:
            return best
    return best


__all__ = ["Record", "best_record"]
