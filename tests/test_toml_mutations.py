"""Property tests of the TOML inputs (issue 9 C4): mutated parameter files and rig files give a
result or one error line naming the file -- never a traceback, never a silently accepted nonsense that
then breaks the simulator.  Mutations are those of hand-edited files: a value replaced by another TOML
value (a boolean, a string, NaN, a list, a table, a huge or negative number), a unit swapped, a key
misspelt, a line deleted or repeated, an unknown key added."""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amb_validate.calibration import Rig, load_rig
from amb_validate.errors import AmbValidateError, AmbValidateWarning, ParameterError, RigError
from amb_validate.model.params import DEFAULT_PARAMS_FILE, Params, load_params

REPO = Path(__file__).resolve().parents[1]
RIG_FILE = REPO / "data" / "rigs" / "example_rig.toml"

TOML_VALUES = ["true", "false", '"2.14"', '""', "nan", "inf", "-inf", "1e308", "-1", "0", "-0.0", "1e-300",
               "[]", "[1, 2]", "[[1]]", '["a"]', "{}", '{ value = 1 }', '{ value = 1, unit = "kg" }',
               "2024-01-01", "12000", "0.5", "3", "-45", "1.0", "1024", "-1.0", "2"]
UNITS = ["kg", "g", "m", "mm", "um", "s", "ms", "V", "mV", "V/m", "mV/um", "V/mm", "deg", "rad", "A", "1",
         "r/min", "N/m^(10/9)", "furlong", "", "µm", "kg*mm^2", "m^2", "1/s", "A/V", "s/m"]


@st.composite
def mutated_text(draw, text: str):
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        # mostly lines that hold something (keys, values, table headers), sometimes any line
        useful = [k for k, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")]
        i = draw(st.sampled_from(useful) if useful and draw(st.integers(0, 4)) else st.integers(0, len(lines) - 1))
        line = lines[i]
        kind = draw(st.sampled_from(["value", "unit", "rhs", "delete", "repeat", "misspell", "unknown", "junk",
                                     "retype", "retype"]))
        if kind == "retype":  # a number written as something that looks like one: true, "20", 1.0 for a sign
            numbers = [k for k, text_line in enumerate(lines) if re.search(r"\b(value|sign|adc_bits) = ", text_line)]
            if numbers:
                i = draw(st.sampled_from(numbers))
                lines[i] = re.sub(r"\b(value|sign|adc_bits) = (\[[^\]]*\]|[^,}\n]+)",
                                  lambda m: f"{m.group(1)} = " + draw(st.sampled_from(["true", '"20"', '"2.5"', "1.0",
                                                                                      "-1.0", "1024"])),
                                  lines[i], count=1)
        elif kind == "value" and "value =" in line:
            lines[i] = re.sub(r"value = (\[[^\]]*\]|[^,}\n]+)", lambda m: "value = " + draw(st.sampled_from(TOML_VALUES)), line, count=1)
        elif kind == "unit" and "unit =" in line:
            lines[i] = re.sub(r'unit = "[^"]*"', f'unit = "{draw(st.sampled_from(UNITS))}"', line, count=1)
        elif kind == "rhs" and " = " in line and not line.lstrip().startswith("#"):
            lines[i] = line.split(" = ", 1)[0] + " = " + draw(st.sampled_from(TOML_VALUES))
        elif kind == "delete":
            del lines[i]
        elif kind == "repeat":
            lines.insert(i, line)
        elif kind == "misspell" and re.match(r"^\s*\w+", line):
            lines[i] = re.sub(r"^(\s*\w+)", lambda m: m.group(1) + "x", line, count=1)
        elif kind == "unknown":
            lines.insert(i, f"extra_{i} = {draw(st.sampled_from(TOML_VALUES))}")
        elif kind == "junk":
            lines.insert(i, draw(st.sampled_from(["[", "= 3", "[[probe]]", "[assumed.x]", "value = 1", "\x00"])))
    return "\n".join(lines) + "\n"


def _one_line_naming(exc: AmbValidateError, path: Path) -> None:
    message = str(exc)
    assert "\n" not in message, message
    assert str(path) in message, message


PARAMS_TEXT = DEFAULT_PARAMS_FILE.read_text(encoding="utf-8")


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated_text(PARAMS_TEXT))
def test_mutated_parameter_files_load_or_give_one_error_line(tmp_path_factory, text):
    """A loaded file must also pack, pass or fail the stability check and start a (very short) run with
    our own errors only: a value that loads must not crash the simulator later."""
    from amb_validate.sim import simulate
    from amb_validate.sim.simulate import check_stability, pack_params

    path = tmp_path_factory.mktemp("params") / "params.toml"
    path.write_text(text, encoding="utf-8")
    must_fail = _not_a_number_somewhere(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            params = load_params(path)
        except ParameterError as exc:
            _one_line_naming(exc, path)
            return
        assert not must_fail, f"accepted {must_fail}"  # `value = true` used to run as 1 kg
        assert isinstance(params, Params)
        try:
            check_stability(params)
            assert all(map(math.isfinite, pack_params(params, omega=params.speed)))
            simulate(params, t_end=2e-4, sample_rate=20000.0, max_steps=3000, progress=False)
        except AmbValidateError as exc:
            assert "\n" not in str(exc)
    foreign = [w for w in caught if not issubclass(w.category, AmbValidateWarning)]
    assert not foreign, [f"{w.category.__name__}: {w.message}" for w in foreign]


def _not_a_number_somewhere(text: str) -> str | None:
    """A quantity of a parameter section whose value is a boolean, a string or not finite: the loader
    must refuse the file (it used to take `true` as 1 and "2.14" as 2.14)."""
    import tomllib

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return None
    tables = [doc.get(k) for k in ("table1", "table2", "text")] + list((doc.get("assumed") or {}).values()
                                                                        if isinstance(doc.get("assumed"), dict) else [])
    for table in tables:
        entries = table.values() if isinstance(table, dict) and "value" not in table else [table]
        for entry in entries:
            if not isinstance(entry, dict) or "value" not in entry:
                continue
            values = entry["value"] if isinstance(entry["value"], list) else [entry["value"]]
            for v in values:
                if isinstance(v, (bool, str)) or (isinstance(v, float) and not math.isfinite(v)):
                    return repr(entry)
    return None


RIG_TEXT = RIG_FILE.read_text(encoding="utf-8")


def _rig_nonsense(text: str) -> str | None:
    """What the rig reader must refuse: a quantity whose value is not a TOML number, a sign that is not
    the integer +1 or -1."""
    import tomllib

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return None
    tables = [doc] + [doc.get(k) for k in ("daq", "keyphasor")] + list(doc.get("probe") or [])
    for table in tables:
        if not isinstance(table, dict):
            continue
        for key, entry in table.items():
            if isinstance(entry, dict) and "value" in entry and isinstance(entry["value"], (bool, str)):
                return f"{key} = {entry!r}"
        sign = table.get("sign", 1)
        if "plane" in table and (isinstance(sign, bool) or not isinstance(sign, int) or sign not in (1, -1)):
            return f"sign = {sign!r}"
    return None


@settings(max_examples=400, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated_text(RIG_TEXT))
def test_mutated_rig_files_load_or_give_one_error_line(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("rig") / "rig.toml"
    path.write_text(text, encoding="utf-8")
    must_fail = _rig_nonsense(text)
    try:
        rig = load_rig(path)
    except RigError as exc:
        _one_line_naming(exc, path.resolve())
        return
    assert not must_fail, f"accepted {must_fail}"  # sign = 1.0 and quoted numbers used to pass
    assert isinstance(rig, Rig)
    rig.to_json()
    rig.daq.lsb  # noqa: B018 - must be a finite number for any accepted adc_bits
    for probe in rig.probes:
        assert probe.sign in (1, -1) and isinstance(probe.sign, int) and probe.sensitivity > 0
