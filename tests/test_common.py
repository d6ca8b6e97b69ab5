"""dembc_common: the one atomic writer, the one number validator, the typed schema, TOML."""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np
import pytest

from dembc_common.files import atomic_output, atomic_write_json, atomic_write_text, read_json
from dembc_common.tomlio import dumps_toml, write_toml
from dembc_common.validate import (ConfigError, Range, check_int, check_number, check_schema,
                                   param, validate_fields, validate_instance)


def test_atomic_write_keeps_the_old_file_and_no_temp_on_failure(tmp_path):
    p = tmp_path / "a.json"
    atomic_write_json(p, {"x": np.float64(1.5), "n": np.int64(2), "bad": math.nan})
    assert read_json(p) == {"x": 1.5, "n": 2, "bad": None}
    with pytest.raises(RuntimeError):
        with atomic_output(p) as tmp:
            open(tmp, "w").write("partial")
            raise RuntimeError("writer failed")
    assert read_json(p)["x"] == 1.5 and sorted(q.name for q in tmp_path.iterdir()) == ["a.json"]
    with pytest.raises(TypeError):                 # not serialisable: nothing touched
        atomic_write_json(p, {"x": object()})
    assert read_json(p)["x"] == 1.5


def test_read_json_one_line_error(tmp_path):
    p = tmp_path / "b.json"
    atomic_write_text(p, "{\"a\": ")
    with pytest.raises(ConfigError, match=r"b.json: not valid JSON \("):
        read_json(p, ConfigError)


@pytest.mark.parametrize("value,words", [
    ("abc", "must be a number (m, > 0 and <= 0.1), got 'abc'"),
    (True, "must be a number"),
    (math.nan, "must be finite"),
    (math.inf, "must be finite"),
    (0.0, "0 is out of range (m, > 0 and <= 0.1)"),
    (0.5, "0.5 is out of range"),
])
def test_check_number_names_the_value_why_and_what_is_valid(value, words):
    with pytest.raises(ConfigError) as exc:
        check_number(value, "d50", Range(0.0, 0.1, lo_open=True, unit="m"))
    assert str(exc.value) == f"d50: {words}" or words in str(exc.value)


def test_check_number_and_int_accept_numpy_scalars_and_refuse_floats_for_ints():
    assert check_number(np.float32(0.25), "x") == 0.25
    assert check_int(np.int64(3), "n") == 3
    for bad in (1.5, 2.0, "2", True):
        with pytest.raises(ConfigError, match="must be an integer"):
            check_int(bad, "n")


def test_check_schema():
    fail = lambda n, why: ValueError(f"f: field '{n}': {why}")   # noqa: E731
    assert check_schema({"schema": "s", "schema_version": 1}, "s", 2, fail) == 1
    with pytest.raises(ValueError, match="'schema': must be 's', got None \\(missing\\)"):
        check_schema({}, "s", 1, fail)
    with pytest.raises(ValueError, match="3 is newer than this dembc reads \\(2\\)"):
        check_schema({"schema": "s", "schema_version": 3}, "s", 2, fail)


@dataclass(frozen=True)
class _Cfg:
    h: float = param(0.01, gt=0, unit="m")
    seed: int = param(1, ge=0)
    window: tuple = param((1.0, 2.0), ge=0, length=2)
    mode: str = param("box", choices=("box", "periodic"))
    flag: bool = param(True)

    def __post_init__(self):
        validate_instance(self)


@pytest.mark.parametrize("data,words", [
    ({"h": "abc"}, "h: must be a number"), ({"h": -1}, "h: -1 is out of range"),
    ({"seed": 1.5}, "seed: must be an integer"), ({"window": [1]}, "window: must hold 2 numbers"),
    ({"window": "ab"}, "window: must be a list"), ({"window": [1, "x"]}, "window[1]: must be a number"),
    ({"mode": "x"}, "mode: 'x' is not one of box, periodic"), ({"flag": 1}, "flag: must be true or false"),
    ({"nope": 1}, "unknown parameter(s): nope (valid: flag, h, mode, seed, window)"),
])
def test_typed_schema_refuses_each_bad_value_in_one_line(data, words):
    with pytest.raises(ConfigError) as exc:
        _Cfg(**validate_fields(_Cfg, data))
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_typed_schema_converts_lists_and_ints():
    c = _Cfg(**validate_fields(_Cfg, {"h": 1, "window": [0, 3]}))
    assert c.h == 1.0 and isinstance(c.h, float) and c.window == (0.0, 3.0)
    with pytest.raises(ConfigError, match="seed: -1 is out of range"):
        _Cfg(seed=-1)                             # a direct construction is checked too


def test_toml_escapes_strings_and_reads_back(tmp_path):
    data = {"name": 'quote " and \\ backslash', "x": 0.1 + 0.2, "t": (1.0, 2.5), "n": 3}
    p = tmp_path / "m.toml"
    write_toml(p, data, comment="line one\nline two")
    text = p.read_text()
    assert text.startswith("# line one\n# line two\n")
    back = tomllib.loads(text)
    assert back == {"name": data["name"], "x": 0.1 + 0.2, "t": [1.0, 2.5], "n": 3}
    with pytest.raises(TypeError):
        dumps_toml({"x": object()})


_HOLD = """
import sys
from dembc_common.locks import file_lock
with file_lock(sys.argv[1]) as fh:
    print("held", flush=True)
    sys.stdin.readline()               # hold until the test says so
    fh.write("holder done\\n")
"""


def _holder(path):
    """A second process that holds the lock on ``path`` until a line arrives on its stdin
    (flock is per open file, so the test's own process contends like any other run would;
    no step of the test depends on timing)."""
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(path)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_file_lock_waits_for_the_holder_or_refuses_at_once(tmp_path):
    import threading

    from dembc_common.locks import LockHeld, file_lock

    path = tmp_path / "sub" / "run.log"            # the folder is created
    p = _holder(path)
    # the holder holds until told: a LockHeld now means the call did not wait for it
    with pytest.raises(LockHeld, match="locked by another process"):
        with file_lock(path, blocking=False):
            pass
    entered = threading.Event()

    def second():
        with file_lock(path) as fh:                # blocking: enters once the holder is done
            entered.set()
            fh.write("second\n")

    t = threading.Thread(target=second)
    t.start()
    assert not entered.wait(0.3)                   # still waiting while the holder holds
    p.stdin.write("release\n")
    p.stdin.close()
    p.wait(timeout=60)
    t.join(timeout=60)
    assert entered.is_set() and not t.is_alive()
    assert path.read_text() == "holder done\nsecond\n"
    with file_lock(path, blocking=False):          # released: free again at once
        pass


def test_pipeline_refuses_a_second_run_on_the_same_folder(tmp_path):
    from bridge.pipeline import _pipeline_lock

    p = _holder(tmp_path / ".pipeline.lock")
    try:
        with pytest.raises(ValueError, match="another dembc pipeline is running on"):
            with _pipeline_lock(tmp_path):
                pass
    finally:
        p.kill()
        p.wait()
    with _pipeline_lock(tmp_path):                 # the holder's death released it
        pass
