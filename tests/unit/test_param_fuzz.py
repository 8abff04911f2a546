"""Broken parameter files always give ParamError (never a traceback), and the CLI one line, exit 2."""

import math
import subprocess
import sys
import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sitl import ParamError, load_params
from sitl.params import default_params_path

BASE = tomllib.loads(default_params_path().read_text())

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


def _toml_value(v):
    if v is None:
        return None
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) or "0" for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {val}' for k, val in v.items()) + "}"
    raise TypeError(v)


def _render(table):
    out = []
    for section, body in table.items():
        if not isinstance(body, dict):
            out.append(f"{section} = {_toml_value(body)}")
            continue
        out.append(f"[{section}]")
        for key, value in body.items():
            if isinstance(value, dict) and all(isinstance(x, dict) for x in value.values()):
                continue  # sub-tables (esc.gains) rendered below
            text = _toml_value(value)
            if text is not None:
                out.append(f"{key} = {text}")
        for key, value in body.items():
            if isinstance(value, dict) and all(isinstance(x, dict) for x in value.values()):
                for sub, sbody in value.items():
                    out.append(f"[{section}.{key}.{sub}]")
                    out.extend(f"{k} = {_toml_value(v)}" for k, v in sbody.items() if v is not None)
    return "\n".join(out) + "\n"


mutations = st.lists(
    st.tuples(
        st.sampled_from(sorted(BASE)),
        st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12),
        st.integers(min_value=0, max_value=4),
        scalars,
    ),
    min_size=1,
    max_size=4,
)


@settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(mutations)
def test_mutated_files_load_or_raise_param_error(tmp_path_factory, muts):
    table = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for section, new_key, how, value in muts:
        body = table.get(section)
        if not isinstance(body, dict):
            continue
        keys = sorted(body)
        key = keys[how % len(keys)] if (how < 3 and keys) else new_key
        if how == 0:
            body.pop(key, None)  # missing key
        else:
            body[key] = value  # wrong type / value, or an unknown key
    f = tmp_path_factory.mktemp("fuzz") / "p.toml"
    f.write_text(_render(table))
    try:
        load_params(f)
    except ParamError as exc:
        assert str(f) in str(exc)


@settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(st.binary(max_size=200) | st.text(max_size=200))
def test_garbage_files_raise_param_error(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("garbage") / "g.toml"
    if isinstance(data, bytes):
        f.write_bytes(data)
    else:
        f.write_text(data)
    try:
        load_params(f)
    except ParamError:
        pass


def test_huge_numbers_are_refused_not_crashing(tmp_path):
    for text in ("mass_kg = 1e400", f"mass_kg = {10**400}", "mass_kg = 1e308"):
        f = tmp_path / "huge.toml"
        f.write_text(f'extends = "{default_params_path()}"\n[vehicle]\n{text}\n')
        try:
            load_params(f)
            raise AssertionError(f"{text} accepted")
        except ParamError as exc:
            assert "vehicle.mass_kg" in str(exc)


def test_cli_on_a_garbage_file_prints_one_line_and_exits_2(tmp_path):
    f = tmp_path / "g.toml"
    f.write_bytes(b"\xff\xfe[[[\x00")
    proc = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "demo", "--params", str(f)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and str(f) in proc.stderr
