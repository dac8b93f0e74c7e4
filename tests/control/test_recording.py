"""Saved MPPI inputs read back (``load_inputs``) and the spread of a score over seeds."""

from __future__ import annotations

import numpy as np
import pytest

from glso.control.recording import control_rate, load_inputs
from glso.control.spread import seed_results, seed_spread
from glso.control.task import get_task
from glso.errors import GlsoError


def test_load_inputs_reads_a_saved_array_and_names_a_file_that_is_not_one(tmp_path):
    arr = np.arange(6, dtype=np.float64).reshape(2, 3)
    np.save(tmp_path / "in.npy", arr)
    assert np.array_equal(load_inputs(tmp_path / "in.npy"), arr)
    (tmp_path / "text.npy").write_text("not an array")
    for path, message in (
        (tmp_path / "none.npy", "no such file"),
        (tmp_path, "is a directory"),
        (tmp_path / "text.npy", "not a .npy input array"),
    ):
        with pytest.raises(GlsoError, match=message):
            load_inputs(path)


def test_films_play_at_the_control_rate():
    task = get_task("flat")
    assert control_rate(task) == pytest.approx(15.0)  # 16 physics steps of 1/240 s per frame


def test_seed_spread_and_repeated_seeds():
    spread = seed_spread([1.0, None, 3.0])
    assert spread == {"n": 3, "n_valid": 2, "mean": 2.0, "std": pytest.approx(2**0.5), "min": 1.0, "max": 3.0}
    assert seed_spread([None]) == {"n": 1, "n_valid": 0}
    with pytest.raises(GlsoError, match=r"^seeds: a seed twice") as exc:
        seed_results(None, "flat", "smoke", [1, 1])
    assert exc.value.fields == ("seeds",)
