"""The re-scoring cache's key (glso.results.rescore): the rollout engine's place in it."""

from __future__ import annotations

import mujoco

from glso.results.rescore import mujoco_version


def test_the_default_engine_keeps_every_cache_key():
    v = mujoco.__version__
    assert mujoco_version(1) == mujoco_version(1, "mujoco") == v  # keys written before engines existed
    assert mujoco_version(2) == mujoco_version(2, "mujoco") == f"{v}+sim2"
    assert mujoco_version(2, "warp") == mujoco_version(2, "warp:cpu") == f"{v}+sim2+warp"
    assert mujoco_version(1, "mjx") == f"{v}+mjx"
