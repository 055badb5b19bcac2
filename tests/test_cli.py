"""One command-line style: every ``python -m infodist.<command>`` answers ``--help`` (exit 0)
with its declared options; ``key=value``, ``--key value``, ``--key=value`` and positional
arguments parse alike; bad input is one line naming the bad value, exit 2, no traceback."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from infodist.cli import Command, HelpRequested, Option, UsageError
from tests.conftest import ROOT, run_module

#: The non-Hydra commands and options their help must list.
COMMANDS = {
    "report": ("dir=DIR", "out=OUTDIR", "resamples=INT", "seed=INT"),
    "evaluate": ("checkpoint=PATH", "env=NAME", "episodes=INT", "seed=INT", "num_envs=INT"),
    "reward_quality": ("checkpoint=PATH", "env=NAME", "layouts=INT", "seed=INT", "episodes=INT"),
    "proximity_map": ("checkpoint=PATH", "out=PNG", "env=NAME", "layout=INT", "seed=INT"),
    "visualize": ("checkpoint=PATH", "best_of=DIR", "out=PATH", "episodes=INT", "sample=BOOL"),
}


def test_every_command_module_is_listed():
    """A module of ``infodist/`` runnable as ``python -m`` is a command and is tested here."""
    runnable = {
        path.stem
        for path in (ROOT / "infodist").glob("*.py")
        if 'if __name__ == "__main__":' in path.read_text()
    }
    assert runnable == {*COMMANDS, "train"}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_exits_0_and_lists_every_option(name, capsys):
    module = importlib.import_module(f"infodist.{name}")
    for flag in ("--help", "-h"):
        assert module.main([flag]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: python -m infodist.{name} ")
        for option in COMMANDS[name]:
            assert f"  {option}" in out, option
        assert module.COMMAND.description in out


def test_help_of_a_command_run_as_a_module_and_of_train():
    done = run_module("infodist.evaluate", "--help", timeout=120)
    assert done.returncode == 0 and "checkpoint=PATH" in done.stdout, done.stderr
    done = run_module("infodist.train", "--help", timeout=120)  # Hydra's own help
    assert done.returncode == 0 and "method" in done.stdout, done.stderr


COMMAND = Command(
    "python -m demo",
    "A demo.",
    [
        Option("dir", Path, help="a dir", required=True, positional=True),
        Option("episodes", int, 4, "episodes", minimum=1),
        Option("num_envs", int, 2, "envs", minimum=1),
        Option("rate", float, 0.5, "a rate", minimum=0),
        Option("sample", bool, False, "sample"),
        Option("mode", str, "a", "a mode", choices=("a", "b")),
        Option("env", str, help="an env"),
    ],
)


@pytest.mark.parametrize(
    "argv",
    [
        ["runs/x", "episodes=3", "sample=true", "env=multiroom_n2", "num_envs=5"],
        ["--episodes", "3", "runs/x", "--sample", "--env=multiroom_n2", "--num-envs", "5"],
        ["dir=runs/x", "--episodes=3", "--sample", "true", "--env", "multiroom_n2", "num_envs=5"],
        [
            "--dir",
            "runs/x",
            "episodes=1",
            "episodes=3",
            "sample=True",
            "env=multiroom_n2",
            "--num_envs=5",
        ],
    ],
)
def test_the_three_forms_parse_alike(argv):
    assert COMMAND.parse(argv) == {
        "dir": Path("runs/x"),
        "episodes": 3,
        "num_envs": 5,
        "rate": 0.5,
        "sample": True,
        "mode": "a",
        "env": "multiroom_n2",
    }


def test_defaults_and_an_unset_option_without_one():
    args = COMMAND.parse(["runs/x"])
    assert args == {
        "dir": Path("runs/x"),
        "episodes": 4,
        "num_envs": 2,
        "rate": 0.5,
        "sample": False,
        "mode": "a",
    }
    assert args.get("env", "fallback") == "fallback"
    with pytest.raises(HelpRequested):
        COMMAND.parse(["runs/x", "bad=1", "--help"])  # help wins over any mistake


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["runs/x", "episodes=0"], "invalid value episodes='0': episodes must be an integer >= 1"),
        (["runs/x", "--episodes", "two"], "invalid value episodes='two': episodes must be an int"),
        (["runs/x", "rate=-1"], "invalid value rate='-1': rate must be a number >= 0"),
        (["runs/x", "sample=maybe"], "invalid value sample='maybe': sample must be true or false"),
        (["runs/x", "mode=c"], "invalid value mode='c': mode must be one of a, b"),
        (["runs/x", "seeds=3"], "unknown argument 'seeds=3'; allowed: dir, episodes, num_envs,"),
        (["runs/x", "--seeds", "3"], "unknown argument '--seeds'; allowed: dir, episodes"),
        (["runs/x", "-x"], "unknown argument '-x'"),
        (["runs/x", "runs/y"], "unexpected argument 'runs/y'"),
        (["runs/x", "--episodes"], "--episodes needs a value: --episodes INT"),
        (["episodes=3"], "missing DIR"),
    ],
)
def test_bad_input_names_the_bad_value_and_what_is_allowed(argv, message):
    with pytest.raises(UsageError, match="^" + message.replace("(", r"\(").replace("[", r"\[")):
        COMMAND.parse(argv)


def test_a_bad_value_is_one_line_exit_2(capsys):
    assert COMMAND.run(["runs/x", "episodes=0"], lambda args: "never") == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith("python -m demo: error: invalid value episodes='0'")
    assert COMMAND.run(["runs/x", "episodes=2"], lambda args: f"ran {args['episodes']}") == 0
    assert capsys.readouterr().out == "ran 2\n"


@pytest.mark.parametrize(
    ("module", "argv", "message"),
    [
        ("evaluate", ["checkpoint=x.pt", "episodes=0"], "episodes must be an integer >= 1"),
        ("evaluate", ["--checkpoint", "x.pt", "--nope", "1"], "unknown argument '--nope'"),
        ("reward_quality", ["checkpoint=x.pt", "layouts=many"], "layouts must be an integer"),
        ("proximity_map", ["checkpoint=x.pt"], "missing out=PNG"),
        ("visualize", ["out=x.gif"], "missing checkpoint=PATH"),
        ("visualize", ["checkpoint=x.pt", "out=x.gif", "fps=0"], "fps must be an integer >= 1"),
        ("report", [], "missing DIR"),
        ("report", ["runs", "--gifs", "2"], "unknown argument '--gifs'"),
    ],
)
def test_commands_reject_bad_values_in_one_line(module, argv, message, capsys):
    assert importlib.import_module(f"infodist.{module}").main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


#: A mistake on each command's line, and the start of the message refusing it.
MISTAKES = (
    ("evaluate", ["episodes=0"], "missing checkpoint=PATH"),
    ("reward_quality", ["checkpoint=x.pt", "layouts=0"], "invalid value layouts='0'"),
    ("proximity_map", ["checkpoint=x.pt"], "missing out=PNG"),
    ("visualize", ["out=x.gif"], "missing checkpoint=PATH"),
    ("train", ["lr=-1"], "invalid value lr=-1.0"),
)


def test_commands_refuse_a_mistake_before_importing_torch():
    """A typo costs no torch import (~4-5 s on 2 cores): each command parses and checks its
    arguments, and only then imports what does the work."""
    script = textwrap.dedent(
        """
        import runpy, sys
        sys.argv = [sys.argv[1], *sys.argv[2:]]
        try:
            runpy.run_module(f"infodist.{sys.argv[0]}", run_name="__main__")
        except SystemExit as exc:
            print("exit", exc.code, "torch imported:", "torch" in sys.modules)
        """
    )
    env = {**os.environ, "WANDB_MODE": "disabled", "HYDRA_FULL_ERROR": "0"}
    for module, argv, message in MISTAKES:
        done = subprocess.run(
            [sys.executable, "-c", script, module, *argv],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert message in done.stderr, (module, done.stderr[-2000:])
        assert "exit 2 torch imported: False" in done.stdout, (module, done.stdout, done.stderr)
