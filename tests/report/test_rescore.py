"""The re-scoring cache's key (glso.report.rescore): the rollout engine's place in it."""

from __future__ import annotations

import mujoco

from glso.report.rescore import mujoco_version


def test_the_default_engine_keeps_every_cache_key():
    v = mujoco.__version__
    assert mujoco_version(1) == mujoco_version(1, "mujoco") == v  # keys written before engines existed
    assert mujoco_version(2) == mujoco_version(2, "mujoco") == f"{v}+sim2"
    assert mujoco_version(2, "warp") == mujoco_version(2, "warp:cpu") == f"{v}+sim2+warp"
    assert mujoco_version(1, "mjx") == f"{v}+mjx"


def test_an_accelerator_engine_scores_a_designs_seeds_as_one_batch(tmp_path, monkeypatch):
    """With --engine warp (or mjx) each design's seeds go to evaluate_seeds together, and its
    episodes are cached under the engine's key, apart from the default engine's."""
    from types import SimpleNamespace

    import glso.report.rescore as evaluation  # where rescore_designs looks evaluate_seeds up
    from glso.records.store import Store
    from glso.report.rescore import load_cache, rescore_designs
    from tests.report.test_report import _study, design_hash, luck

    runs = _study(tmp_path / "g.sqlite", methods=("random",), seeds=(0, 1))
    with Store(tmp_path / "g.sqlite") as store:
        items = [(run, 1, max((r for r in store.records(run.id) if r.counted), key=lambda r: r.reward))
                 for run in runs.values()]  # fmt: skip
    batches = []

    def fake_seeds(graph, task, fidelity, seeds, threads, policy, *, engine):
        batches.append((design_hash(graph), list(seeds), engine))
        return [
            SimpleNamespace(reward=luck(design_hash(graph), s), valid=luck(design_hash(graph), s) is not None)
            for s in seeds
        ]

    monkeypatch.setattr(evaluation, "evaluate_seeds", fake_seeds)
    cache = tmp_path / "rescore.jsonl"
    done = rescore_designs(items, [0, 1, 2], cache, engine="warp:cpu")
    designs = {record.design_hash for _, _, record in items}
    assert sorted(b[0] for b in batches) == sorted(designs) and all(
        b[1:] == ([0, 1, 2], "warp:cpu") for b in batches
    )
    assert [r.rewards for r in done] == [[luck(r.design_hash, s) for s in (0, 1, 2)] for r in done]
    assert all(key[-1].endswith("+warp") for key in load_cache(cache))
    batches.clear()
    rescore_designs(items, [0, 1, 2], cache, engine="warp")  # the same engine: all cached
    assert batches == []
