"""A two-node Ray cluster on this machine (``ray.cluster_utils.Cluster``): a node removed while it
runs evaluations has them run again on the other node, and the run ends with exactly its budget; a
lost head is a one-line error, not a hang."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

# Every node and the driver on 127.0.0.1 (Ray would otherwise take this machine's network address,
# https://docs.ray.io/en/latest/ray-core/configure.html): the nodes read the variable, the driver's
# copy of the constant is set in the fixture.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
ray = pytest.importorskip("ray")

from ray.cluster_utils import Cluster  # noqa: E402

from glso.exec import ExecutorConfig, ExecutorError, make_executor  # noqa: E402
from glso.exec.standin import StandInEvaluator  # noqa: E402
from tests.exec.test_local import requests  # noqa: E402


def test_a_removed_node_s_evaluations_run_again_and_a_lost_head_is_an_error(
    tmp_path: Path, grammar, monkeypatch
) -> None:
    from ray._private import ray_constants

    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)  # localhost only (above)
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "include_dashboard": False, "node_ip_address": "127.0.0.1"},
    )
    try:
        worker = cluster.add_node(num_cpus=2, node_ip_address="127.0.0.1")
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        executor = make_executor(ExecutorConfig(backend="ray", workers=3, address=cluster.address))
        removed: list[int] = []

        def on_record(record, n_counted, best) -> None:
            if n_counted == 2 and not removed:  # evaluations are out on both nodes
                cluster.remove_node(worker)
                removed.append(n_counted)

        from glso.records.store import Store
        from glso.search.runner import RunConfig, Runner
        from tests.search.test_parallel import GLSO_OPTIONS

        config = RunConfig("glso", "flat", 8, 5, "smoke", "toy:4", dict(GLSO_OPTIONS), threads=1, parallel=3)
        with Store(tmp_path / "c.sqlite") as store:
            runner = Runner(
                store, config, evaluator=StandInEvaluator(1.0), executor=executor, on_record=on_record
            )
            records = runner.run().records
        assert removed
        assert sum(r.counted for r in records) == 8
        assert sorted(r.info["ask"] for r in records) == list(range(len(records)))
        # the head goes: waiting for an evaluation ends in an error
        submission = executor.submit(requests(grammar, 1, StandInEvaluator(30.0))[0])
        cluster.head_node.kill_all_processes(check_alive=False, allow_graceful=False)
        start = time.monotonic()
        with pytest.raises(ExecutorError, match="Ray cluster was lost"):
            executor.wait([submission])
        assert time.monotonic() - start < 120
    finally:
        ray.shutdown()
        cluster.shutdown()
