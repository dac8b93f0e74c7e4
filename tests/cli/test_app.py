"""The command line as a whole: help without ``<bool>``, defaults taken from the library's config
dataclasses, library errors shown with their flags, and the old model command names as aliases."""

from __future__ import annotations

import click
import pytest

from glso.cli import command, main
from glso.cli.flags import flag, flag_message
from glso.errors import GlsoError


def all_commands(cmd: click.Command, path: tuple[str, ...] = ()):
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from all_commands(sub, (*path, name))


def exit_code(args: list[str]) -> int:
    try:
        main(args)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def params(*path: str) -> dict[str, click.Parameter]:
    cmd = command()
    for name in path:
        cmd = cmd.commands[name]
    return {p.name: p for p in cmd.params}


def test_no_help_shows_a_type_beside_a_flag(capsys):
    paths = [path for path, _ in all_commands(command())]
    assert ("model", "train") in paths and ("runs", "list") in paths
    for path in paths:
        assert exit_code([*path, "--help"]) == 0
        out = capsys.readouterr().out
        assert "<bool>" not in out, path
        assert "--help" in out


def test_train_defaults_are_the_config_dataclasses():
    from glso.model.config import TrainConfig, VAEConfig

    train = params("model", "train")
    cfg, mc = TrainConfig(), VAEConfig()
    for name in ("batch", "lr", "lr_every", "beta_warmup", "beta_every", "beta_step", "beta_max", "gamma",
                 "seed", "holdout", "bf16", "sibling_order"):  # fmt: skip
        assert train[name].default == getattr(cfg, name), name
    for name in ("hidden", "latent", "readout"):
        assert train[name].default == getattr(mc, name), name


def test_study_defaults_are_study_configs_and_fidelities_agree():
    import inspect

    from glso.control.evaluate import evaluate
    from glso.search.runner import DEFAULT_MAX_STALL, RunConfig
    from glso.study import StudyConfig

    study, config = params("study"), StudyConfig()
    assert study["tasks"].default == ",".join(config.tasks)
    assert study["methods"].default == ",".join(config.methods)
    assert study["seeds"].default == str(len(config.seeds))
    for name in ("budget", "fidelity", "db", "workers", "max_stall", "archive_every"):
        assert study[name].default == getattr(config, name), name
    # one default fidelity and stall limit for every command that runs searches or episodes
    assert params("optimize")["fidelity"].default == RunConfig.fidelity == config.fidelity == "paper"
    library = inspect.signature(evaluate).parameters
    for name in ("fidelity", "seed", "invalid_policy"):
        assert params("evaluate")[name].default == library[name].default, name
    assert params("optimize")["max_stall"].default == DEFAULT_MAX_STALL == config.max_stall
    # and the help says why
    assert "RoboGrammar's MPPI schedule" in params("evaluate")["fidelity"].help
    assert (
        "GLSO's" in params("optimize")["init"].help
        and "the BO's" in params("demo")["init"].help
        and params("demo")["init"].default == 10
    )


def test_library_errors_name_the_setting_and_the_cli_the_flag(capsys):
    from glso.limits import check_seed

    with pytest.raises(GlsoError) as exc:
        check_seed(-1)
    assert str(exc.value).startswith("seed -1:") and exc.value.fields == ("seed",)
    assert flag_message(exc.value).startswith("--seed -1:")
    assert (
        flag("max_stall") == "--max-stall"
        and flag("ppn") == "--no-ppn"
        and flag("config.hidden") == "--hidden"
    )
    # only the setting's own mention is replaced: not a longer word, nor a part of a path
    err = GlsoError("runs/seed/x.sqlite: seed 5 and seeds 3", field="seed")
    assert flag_message(err) == "runs/seed/x.sqlite: --seed 5 and seeds 3"
    err = GlsoError(
        "rescore_top, workers: apply only with rescore N", field=("rescore_top", "workers", "rescore")
    )
    assert flag_message(err) == "--rescore-top, --workers: apply only with --rescore N"
    with pytest.raises(SystemExit) as code:
        main(["optimize", "--method", "random", "--task", "flat", "--budget", "0"])
    assert code.value.code == 2 and "error: --budget must be at least 1" in capsys.readouterr().err


@pytest.mark.parametrize(
    "old, new",
    [("train", "train"), ("vae-eval", "eval"), ("encode", "encode"), ("decode", "decode"),
     ("plot-latent", "plot"), ("interpolate", "interpolate"), ("latent-smoothness", "smoothness")],
)  # fmt: skip
def test_old_model_command_names_are_hidden_aliases(old, new, capsys):
    root = command()
    alias, current = root.commands[old], root.commands["model"].commands[new]
    assert alias.hidden and not current.hidden
    assert [p.name for p in alias.params] == [p.name for p in current.params]
    assert exit_code([old, "--help"]) == 0
    assert "note:" not in capsys.readouterr().err  # help is answered before the command runs


def test_an_old_name_runs_the_command_with_a_one_line_notice(tmp_path, capsys):
    args = ["--data", str(tmp_path / "none.npz"), "-o", str(tmp_path / "m.pt"), "--steps", "1"]
    assert exit_code(["train", *args]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "note: `glso train` is now `glso model train`; the old name goes in the next release"
    assert err[1].startswith("error: ") and "none.npz" in err[1] and len(err) == 2
    assert exit_code(["model", "train", *args]) == 2
    assert "note:" not in capsys.readouterr().err


def test_top_level_help_lists_model_not_the_old_names(capsys):
    assert exit_code(["--help"]) == 0
    out = capsys.readouterr().out
    assert " model " in out and "vae-eval" not in out and "latent-smoothness" not in out
