"""A run's records: the best record (valid designs first, the earliest on ties) and a record's design."""

from __future__ import annotations

import json

from glso.records.record import Record, best_record


def record(step, reward, *, valid=True, counted=True, rules=None):
    design = {"format": "glso-design", "version": 1, "nodes": [], "edges": []}
    if rules is not None:
        design["rules"] = list(rules)
    return Record(
        step=step,
        eval_index=step + 1 if counted else None,
        latent=None,
        design_json=json.dumps(design),
        design_hash=f"h{step}",
        reward=reward,
        valid=valid,
        reason=None if valid else "self_collision",
        seconds=0.0,
        physics_steps=0,
        repeat=False,
        repeat_of=None,
        counted=counted,
        mppi_seed=0,
        threads=1,
    )


def test_the_best_record_is_the_highest_counted_valid_one_and_the_earliest_on_ties():
    records = [record(0, 4.2), record(1, 5.0), record(2, 5.0), record(3, 9.0, counted=False)]
    assert best_record(records).step == 1
    # an invalid design's score (the GLSO policy's 3.8 or 4.0) is the best only when nothing valid is
    assert best_record([record(0, 4.0, valid=False), record(1, 3.9)]).step == 1
    assert best_record([record(0, 3.8, valid=False), record(1, 4.0, valid=False)]).step == 1
    assert best_record([record(0, None, valid=False)]) is None
    assert best_record([]) is None


def test_a_record_reads_its_rules_and_replicate_step():
    assert record(0, 4.0, rules=(0, 12, 7)).rules == (0, 12, 7)
    assert record(0, 4.0).rules is None
    r = record(3, 4.0)
    assert r.replicate_of is None
    r.info["replicate_of"] = 1
    assert r.replicate_of == 1
