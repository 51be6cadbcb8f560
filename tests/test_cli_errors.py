"""A new user's mistakes meet one line and exit code 2, never a traceback."""

from __future__ import annotations

import pytest
import typer
from hypothesis import HealthCheck, given, settings, strategies as st
from typer.testing import CliRunner

from toolsense.cli import app

UNWRITABLE = "/proc/toolsense-cannot-write-here"
# Arguments under which every command stops, one way or another, before any long work: an output
# folder that cannot be written, a model or dataset that is not there.
STOPS_EARLY = {
    ("stir",): ["--preset", "tiny", "--out", UNWRITABLE],
    ("collect",): ["--preset", "tiny", "--out", UNWRITABLE],
    ("train",): ["--preset", "tiny", "--data", "/nonexistent-dataset", "--out", UNWRITABLE],
    ("run",): ["--model", "/nonexistent-model", "--ingredient", "rice", "--out", UNWRITABLE],
    ("evaluate",): ["--model", "/nonexistent-model", "--out", UNWRITABLE],
    ("reproduce",): ["--preset", "smoke", "--out", UNWRITABLE],
    ("experiment", "generalization"): ["--model", "/nonexistent-model", "--out", UNWRITABLE],
    ("experiment", "latent"): ["--model", "/nonexistent-model", "--out", UNWRITABLE],
    ("experiment", "ablation"): ["--data", "/nonexistent-dataset", "--out", UNWRITABLE],
}


def _commands(group, prefix=()):
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            yield from _commands(command, prefix + (name,))
        else:
            yield prefix + (name,), command


def _numeric_options(command) -> list[tuple[str, type]]:
    return [(parameter.opts[0], parameter.type_descriptor.annotation) for parameter in command.params
            if parameter.param_type_name == "option" and parameter.type_descriptor.annotation in (int, float)]


NUMERIC = {path: _numeric_options(command) for path, command in _commands(typer.main.get_command(app))}


def _assert_one_line_or_success(result) -> None:
    assert result.exit_code in (0, 2), (result.exit_code, result.output)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output


def test_every_command_with_numeric_options_is_covered():
    assert {path for path, options in NUMERIC.items() if options} <= set(STOPS_EARLY)


VALUES = {
    float: st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -5.0, 5000.0, 1e300])),
    int: st.one_of(st.integers(-10**12, 10**12), st.sampled_from([0, -1, 2**63])),
}


@pytest.mark.parametrize("path", sorted(STOPS_EARLY))
@settings(max_examples=12, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_no_numeric_option_value_makes_a_traceback(path, data):
    options = NUMERIC[path]
    if not options:
        return
    name, kind = data.draw(st.sampled_from(options))
    value = data.draw(VALUES[kind])
    result = CliRunner().invoke(app, [*path, *STOPS_EARLY[path], name, repr(value) if kind is float else str(value)])
    _assert_one_line_or_success(result)


@pytest.mark.parametrize("arguments, says", [
    (["--amount", "-5"], "positive amount"),
    (["--amount", "0"], "positive amount"),
    (["--amount", "nan"], "positive amount"),
    (["--amount", "5000"], "does not fit the pot"),
    (["--ingredient", "bread", "--amount", "7"], "whole numbers from 1 to 4"),
    (["--seed", "-1"], "--seed"),
    (["--out", UNWRITABLE], "cannot write there"),
])
def test_the_stirring_refuses_what_it_cannot_do_in_one_line(arguments, says):
    result = CliRunner().invoke(app, ["stir", "--preset", "tiny", *arguments])
    assert result.exit_code == 2, result.output
    assert says in result.output and "Traceback" not in result.output


@pytest.mark.parametrize("value, says", [
    ('{"often": 1}', "unknown field(s) often"),
    ('{"every": 0}', "'every'"),
    ("[1]", "JSON object"),
    ("{", "--regression"),
])
def test_bad_regression_settings_are_refused_before_any_trial(value, says):
    result = CliRunner().invoke(app, ["evaluate", *STOPS_EARLY[("evaluate",)], "--regression", value])
    assert result.exit_code == 2, result.output
    assert says in result.output and "--regression" in result.output and "Traceback" not in result.output


def test_an_unknown_line_up_source_is_refused_before_any_trial():
    result = CliRunner().invoke(app, ["evaluate", *STOPS_EARLY[("evaluate",)], "--line-up", "oracle"])
    assert result.exit_code == 2, result.output
    assert "--line-up" in result.output and "camera, simulator" in result.output and "Traceback" not in result.output


@pytest.mark.parametrize("value, says", [('{"yaw_rang": [0, 90]}', "unknown field(s) yaw_rang"), ("[-90", "Expecting")])
def test_bad_line_up_slide_settings_are_refused_before_any_trial(value, says):
    result = CliRunner().invoke(app, ["evaluate", *STOPS_EARLY[("evaluate",)], "--line-up-slide", value])
    assert result.exit_code == 2, result.output
    assert says in result.output and "--line-up-slide" in result.output and "Traceback" not in result.output
