"""The project's error types and the command line's exit codes (bad input 2, bugs 1)."""

from __future__ import annotations

import argparse

import pytest

from adtrack.errors import InputError, InvalidType, InvalidValue
from adtrack.fields import check_argument
from scenarios import cli
from scenarios.schema import ScenarioError


def test_input_errors_are_value_and_type_errors() -> None:
    assert issubclass(InvalidValue, ValueError) and issubclass(InvalidValue, InputError)
    assert issubclass(InvalidType, TypeError) and issubclass(InvalidType, InputError)
    assert issubclass(ScenarioError, InvalidValue)
    with pytest.raises(InvalidValue, match=r"^Owner\.speed must be a number in \[0, 1\], "
                                           r"got 2\.0$"):
        check_argument(2.0, "Owner.speed", low=0.0, high=1.0)


def _cli_raising(monkeypatch: pytest.MonkeyPatch, error: BaseException) -> None:
    def register(subparsers: argparse._SubParsersAction) -> None:
        def fail(args: argparse.Namespace) -> int:
            raise error
        subparsers.add_parser("boom").set_defaults(func=fail)

    monkeypatch.setattr(cli, "COMMAND_MODULES", ("fake",))
    monkeypatch.setattr(cli.importlib, "import_module",
                        lambda name: argparse.Namespace(register=register))


@pytest.mark.parametrize("error", [InvalidValue("bad speed"), InvalidType("speed: a string"),
                                   FileNotFoundError("no such file: x.yaml")])
def test_bad_input_is_one_line_and_exit_2(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str],
                                          error: Exception) -> None:
    _cli_raising(monkeypatch, error)
    assert cli.main(["boom"]) == 2
    assert capsys.readouterr().err == f"adtrack boom: error: {error}\n"


@pytest.mark.parametrize("error", [ValueError("operands could not be broadcast"),
                                   TypeError("unsupported operand type(s)")])
def test_a_bug_keeps_its_traceback(monkeypatch: pytest.MonkeyPatch, error: Exception) -> None:
    _cli_raising(monkeypatch, error)
    with pytest.raises(type(error)):
        cli.main(["boom"])
