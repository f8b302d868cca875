"""Fuzzed parameter files (issue 7): whatever the file holds, loading it, building the model from
it, and running `tire-start simulate` with it end in a value or in a ParameterError whose message
names the file and the problem; never another exception, never a traceback."""

from __future__ import annotations

import math
import string
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tire_start_ros.cli.main import main
from tire_start_ros.config.params_file import load_params_file, model_params
from tire_start_ros.config.schema import all_specs
from tire_start_ros.config.settings import settings_from_values
from tire_start_ros.core.errors import ParameterError
from tire_start_ros.model.laplace import poles

SPECS = all_specs()
NAMES = sorted(SPECS)
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.text(string.printable, max_size=12),
)
values = st.one_of(scalars, st.lists(scalars, max_size=3),
                   st.dictionaries(st.text(max_size=5), scalars, max_size=2))
# values near the edges of what the schema allows: tiny and huge positives, the bounds themselves
edgy_floats = st.one_of(st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e300, 1.7976931348623157e308, -1.0]),
                        st.floats(1e-12, 1e12))


def _write(tmp: Path, text: str) -> Path:
    path = tmp / "fuzz.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _document(params: dict) -> str:
    return yaml.safe_dump({"suspension_node": {"ros__parameters": params}})


def _load_and_build(path: Path) -> dict | None:
    """None when refused; a refusal must be a ParameterError that names the file."""
    try:
        values = load_params_file(path)
        settings_from_values(values)  # the cross-field checks the node and the CLI run
        poles(model_params(values))
        return values
    except ParameterError as exc:
        text = str(exc)
        assert str(path) in text or "suspension_node" in text or any(n in text for n in NAMES), text
        return None


@FUZZ
@given(text=st.text(max_size=200))
def test_any_text_is_loaded_or_refused_with_a_message(tmp_path, text):
    path = _write(tmp_path, text)
    try:
        load_params_file(path)
    except ParameterError as exc:
        assert str(path) in str(exc)
        assert "\n" not in str(exc)  # one line, for the one-line CLI error


@FUZZ
@given(name=st.sampled_from(NAMES), value=values)
def test_one_parameter_with_any_value(tmp_path, name, value):
    path = _write(tmp_path, _document({name: value}))
    got = _load_and_build(path)
    if got is None:
        return
    accepted = got[name]
    assert isinstance(accepted, SPECS[name].kind)  # converted to the declared type
    if isinstance(accepted, float):
        assert math.isfinite(accepted)


@FUZZ
@given(params=st.dictionaries(st.sampled_from([n for n in NAMES if SPECS[n].kind is float]), edgy_floats,
                              min_size=1, max_size=6))
def test_extreme_but_positive_values_build_a_model_or_are_refused_by_name(tmp_path, params):
    path = _write(tmp_path, _document(params))
    got = _load_and_build(path)
    if got is not None:
        s = poles(model_params(got))
        assert all(math.isfinite(p.real) and math.isfinite(p.imag) for p in s)


@FUZZ
@given(params=st.dictionaries(st.sampled_from(NAMES), values, max_size=4),
       extra=st.sampled_from(["", "unknown_knob: 3\n", "  bad indent: [\n", "ros__parameters: 1\n"]))
def test_simulate_command_never_shows_a_traceback(tmp_path, capsys, params, extra):
    path = _write(tmp_path, _document(params) + extra)
    code = main(["simulate", "--params", str(path), "--duration", "0.01", "--json"])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    if code == 2:
        assert err.startswith("tire-start simulate: error: ") and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1, err


def test_the_fuzz_can_fail(tmp_path):
    """A sanity check of the harness: a known bad value is refused, naming the parameter."""
    path = _write(tmp_path, _document({"tire_stiffness": -1.0}))
    with pytest.raises(ParameterError, match="tire_stiffness"):
        load_params_file(path)


@pytest.mark.parametrize("params", [
    {"normal_tire_pressure": 1e-300, "normal_tire_stiffness": 5e-324},
    {"adverse_tire_damping": 5e-324, "adverse_tire_pressure": 5e-324},
])
def test_subnormal_presets_are_refused_by_name(tmp_path, params):
    """The two cases Hypothesis found in CI (a ZeroDivisionError and a math domain error before)."""
    assert _load_and_build(_write(tmp_path, _document(params))) is None
