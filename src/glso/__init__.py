"""glso: sample-efficient robot design automation (GLSO: grammar, MuJoCo + MPPI, latent-space BO).

The names most programs need are importable from here (``docs/api.md`` walks through them)::

    import glso

    grammar = glso.load_grammar()
    graph = glso.random_derivation(grammar, random.Random(0)).graph
    result = glso.evaluate(graph, "flat", fidelity="fast", seed=0)

They are loaded on first use, so ``import glso`` itself stays cheap (the command line imports it).
It also registers the Gymnasium environment ``glso/Locomotion-v0`` (``glso.control.gym_env``) without
importing Gymnasium (``glso.gymnasium_registration``).
"""

from __future__ import annotations

import importlib
from typing import Any

from glso import gymnasium_registration as _gymnasium_registration

__version__ = "0.2.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    # grammar
    "load_grammar": "glso.grammar.loader",
    "derive": "glso.grammar.derive",
    "random_derivation": "glso.grammar.derive",
    # design
    "Design": "glso.design.design_file",
    "design_from_graph": "glso.design.design_file",
    "load_design": "glso.design.design_file",
    "save_design": "glso.design.design_file",
    "design_hash": "glso.design.canonical",
    "build_robot": "glso.design.robot",
    "robot_to_mjcf": "glso.design.mjcf",
    "robot_to_urdf": "glso.design.urdf",
    # evaluation
    "evaluate": "glso.control.evaluate",
    "replay": "glso.control.evaluate",
    "EvalResult": "glso.control.evaluate",
    "get_task": "glso.control.task",
    "TASKS": "glso.control.task",
    "Task": "glso.control.task",
    "register_task": "glso.control.task",
    "load_task_file": "glso.control.task",
    # Gymnasium (gymnasium.make("glso/Locomotion-v0", design=..., task=...))
    "LocomotionEnv": "glso.control.gym_env",
    "MppiPolicy": "glso.control.gym_policy",
    # search and results
    "RunConfig": "glso.search.runner",
    "Runner": "glso.search.runner",
    "get_method": "glso.search.registry",
    "method_names": "glso.search.registry",
    "Store": "glso.records.store",
    "build_report": "glso.report.report",
    # the VAE
    "load_model": "glso.model.checkpoint",
    # errors
    "GlsoError": "glso.errors",
}

__all__ = ["__version__", *sorted(_EXPORTS)]

_gymnasium_registration.install()


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'glso' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
