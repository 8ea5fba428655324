"""Fuzzing as tests: malformed and extreme input never gives a traceback, a hang or an
exit code that means something else.

Hypothesis builds parameter, scenario and study files, ``twin simulate`` command lines,
and run-log CSV and journal bytes, from values chosen to sit on and beyond every edge
(non-finite, huge, tiny, negative, the wrong type, unknown keys) mixed with valid ones.
The property, from the README's exit-code tables: every run ends with a code that has a
documented meaning for the command (``twin simulate``: 0 balanced, 1 fell, 2 bad input,
3 simulation error; ``telemetry info``: 0, 1 no frame, 2 bad input), never 70 (an
unexpected error) and never a traceback on stderr; an alarm fails a call that takes
longer than :data:`HANG_S`.

Kept fast and deterministic for CI: ``derandomize=True`` (the same examples every run),
few examples per property, and simulations of at most 0.1 s (the commands run
in-process: ``twin.cli.run``, ``telemetry.cli.main``).
"""

from __future__ import annotations

import contextlib
import math
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from telemetry import cli as tcli
from twin import cli as twin_cli
from twin.params import Params

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 60
"""A call slower than this is a hang [s] (the slowest valid example takes about 2 s)."""

TWIN_CODES = {0, 1, 2, 3}
TELEMETRY_INFO_CODES = {0, 1, 2}

FUZZ = settings(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

EDGE_NUMBERS = [0, -1, 1, 1e-300, -1e-300, 1e-9, 1e300, -1e300, 10**30, -(10**30),
                2**63, math.inf, -math.inf, math.nan, 0.5, 2.0, 100, 1e6]
"""Numbers on and beyond the edges of every range."""

numbers = st.one_of(st.sampled_from(EDGE_NUMBERS),
                    st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.integers(min_value=-(2**70), max_value=2**70))
junk = st.one_of(st.text(max_size=8), st.booleans(), st.lists(st.integers(), max_size=3))
values = st.one_of(numbers, junk)


@contextlib.contextmanager
def no_hang(seconds: int = HANG_S) -> Iterator[None]:
    """Fail the call if it runs longer than ``seconds``."""

    def timeout(signum: int, frame: object) -> None:
        raise TimeoutError(f"no answer within {seconds} s: a hang")

    old = signal.signal(signal.SIGALRM, timeout)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def toml_value(v: object) -> str:
    """``v`` as a TOML value (TOML has inf and nan; lists and strings as usual)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + "".join(c for c in v if c.isalnum() or c in " _.-") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(v)


def check_twin(argv: list[str], capsys: pytest.CaptureFixture[str]) -> int:
    with no_hang():
        code = twin_cli.run(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    assert code in TWIN_CODES, (argv, code, err)
    event(f"exit {code}")  # pytest --hypothesis-show-statistics shows the mix
    if code == twin_cli.EXIT_INPUT:
        assert len(err.strip().splitlines()) == 1, err
    return code


_FLAT = Params().flat()
param_names = st.one_of(st.sampled_from(sorted(_FLAT)),
                        st.sampled_from(["robot.mass", "nosuch.key", "robot"]))


def _near_default(name: str) -> st.SearchStrategy[object]:
    """A parameter's default scaled by a plausible factor (mostly valid files, so that
    runs happen too), else an edge value."""
    default = _FLAT.get(name)
    if isinstance(default, bool) or not isinstance(default, int | float):
        return values
    scaled = st.sampled_from([0.5, 0.9, 1.0, 1.1, 2.0]).map(
        lambda f: type(default)(default * f) if default else f)
    return st.one_of(scaled, scaled, values)


override = param_names.flatmap(lambda n: st.tuples(st.just(n), _near_default(n)))


@settings(FUZZ, max_examples=50)
@given(st.lists(override, min_size=1, max_size=3).map(dict))
def test_fuzzed_parameter_files(tmp_path_factory, capsys, overrides):
    tmp = tmp_path_factory.mktemp("params")
    lines: list[str] = []
    for name, value in overrides.items():
        section, _, key = name.partition(".")
        lines += [f"[{section}]", f"{key or 'x'} = {toml_value(value)}"]
    f = tmp / "p.toml"
    f.write_text("\n".join(lines) + "\n")
    check_twin(["simulate", "--params", str(f), "--seconds", "0.05", "--sensors", "truth",
                "--out", str(tmp), "--no-plot", "--no-progress"], capsys)


def mostly(valid: list[object], edges: st.SearchStrategy[object] = numbers
           ) -> st.SearchStrategy[object]:
    """Two in three draws from ``valid``, the rest from ``edges``."""
    return st.one_of(st.sampled_from(valid), st.sampled_from(valid), edges)


small_times = mostly([0.0, 0.01, 0.02, 0.03])
impulse = st.fixed_dictionaries(
    {"t": small_times, "duration": mostly([0.001, 0.01, 0.05]),
     "magnitude": mostly([1.0, 10.0, 100.0]),
     "direction": mostly([[1, 0, 0], [0, 1, 1], [1.5, -2, 0]], values)},
    optional={"kind": mostly(["force", "torque"], st.sampled_from(["push", 3])),
              "height": mostly([0.1, 0.3, 0.5]), "extra": values})


@settings(FUZZ, max_examples=50)
@given(duration=st.one_of(st.none(), mostly([0.05, 0.1])),
       initial=st.dictionaries(st.sampled_from(["roll_deg", "pitch_deg", "roll_rate",
                                                "pitch_rate", "yaw"]),
                               mostly([-10.0, 0.0, 5.0, 29.0, 2.0], values), max_size=3),
       impulses=st.one_of(st.lists(impulse, max_size=2), numbers, st.text(max_size=4)))
def test_fuzzed_scenario_files(tmp_path_factory, capsys, duration, initial, impulses):
    tmp = tmp_path_factory.mktemp("scenario")
    lines = [] if duration is None else [f"duration = {toml_value(duration)}"]
    if not isinstance(impulses, list):
        lines.append(f"impulse = {toml_value(impulses)}")
    lines += ["[initial]"] + [f"{k} = {toml_value(v)}" for k, v in initial.items()]
    for imp in impulses if isinstance(impulses, list) else []:
        lines.append("[[impulse]]")
        lines += [f"{k} = {toml_value(v)}" for k, v in imp.items()]
    f = tmp / "s.toml"
    f.write_text("\n".join(lines) + "\n")
    # a scenario without a duration runs --seconds 0.05
    check_twin(["simulate", "--scenario", str(f), "--seconds", "0.05", "--sensors", "truth",
                "--out", str(tmp), "--no-plot", "--no-progress"], capsys)


OPTIONS = {"--seconds": mostly([0.01, 0.05]), "--roll0": mostly([-5.0, 10.0, 25.0]),
           "--pitch0": mostly([0.0, 5.0]), "--seed": mostly([0, 1, 2**63 - 1]),
           "--controller": st.sampled_from(["lqr", "pid", "magic"]),
           "--sensors": st.sampled_from(["truth", "ideal", "none"])}
tokens = st.one_of(st.sampled_from(["--json", "--no-such-option", "-x", "", "--seconds"]),
                   st.text(max_size=6))


@settings(FUZZ, max_examples=50)
@given(st.dictionaries(st.sampled_from(sorted(OPTIONS)), st.just(None), max_size=4)
       .flatmap(lambda keys: st.tuples(*(st.tuples(st.just(k), OPTIONS[k]) for k in keys))),
       st.lists(tokens, max_size=2))
def test_fuzzed_simulate_command_lines(tmp_path_factory, capsys, options, extra):
    tmp = tmp_path_factory.mktemp("cli")
    argv = ["simulate", "--out", str(tmp), "--no-plot", "--no-progress"]
    if "--seconds" not in dict(options):
        argv += ["--seconds", "0.05"]
    for key, value in options:
        argv += [key, str(value)]
    with contextlib.suppress(ValueError):
        if dict(options).get("--seconds") is not None and float(
                dict(options)["--seconds"]) > 0.1:
            return  # a long valid run is not what this property is about
    check_twin(argv + extra, capsys)


@settings(FUZZ, max_examples=40)
@given(seeds=mostly([1, 2, [0, 5]], values),
       samples=mostly([1, 2], values),
       seconds=mostly([0.05], values),
       vary=st.one_of(
           st.fixed_dictionaries({"name": st.sampled_from(["robot.rw_mass", "seconds",
                                                           "roll0_deg", "nosuch.x"]),
                                  "values": st.lists(mostly([0.3, 0.5, 0.05]), min_size=1,
                                                     max_size=2)}),
           st.fixed_dictionaries({"name": st.sampled_from(["robot.rw_mass", "imu.dlpf_cfg"]),
                                  "grid": st.fixed_dictionaries(
                                      {"start": mostly([0.3, 1]), "stop": mostly([0.6, 2]),
                                       "num": mostly([1, 2])})}),
           st.fixed_dictionaries({"name": st.sampled_from(["robot.rw_mass"]),
                                  "random": st.fixed_dictionaries(
                                      {"low": mostly([0.3]), "high": mostly([0.6])})})))
def test_fuzzed_study_files(tmp_path_factory, capsys, seeds, samples, seconds, vary):
    tmp = tmp_path_factory.mktemp("study")
    lines = ["[study]", 'name = "fuzz"', 'sensors = "truth"', f"seeds = {toml_value(seeds)}",
             f"samples = {toml_value(samples)}", f"seconds = {toml_value(seconds)}",
             "[[vary]]", f'name = "{vary["name"]}"']
    for key in ("values", "grid", "random"):
        if key in vary:
            v = vary[key]
            body = (toml_value(v) if isinstance(v, list) else
                    "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }")
            lines.append(f"{key} = {body}")
    f = tmp / "study.toml"
    f.write_text("\n".join(lines) + "\n")
    code = check_twin(["study", str(f), "--out", str(tmp / "out"), "--workers", "1",
                       "--no-plot", "--no-progress"], capsys)
    assert code in (twin_cli.EXIT_OK, twin_cli.EXIT_INPUT)


def _sample_csv() -> bytes:
    from twin import runlog

    table = runlog.empty(30)
    table["t_us"] = range(0, 300_000, 10_000)
    table["seq"] = range(30)
    return runlog.to_csv_text(table).encode()


CSV = _sample_csv()
JOURNAL = (ROOT / "examples/logs/perturbed-rw-inertia.journal").read_bytes()[:6000]


def mutated(base: bytes) -> st.SearchStrategy[bytes]:
    """``base`` with a few bytes flipped, inserted (garbage, huge numbers, long fields),
    deleted or cut."""
    inserts = st.one_of(st.binary(max_size=16),
                        st.sampled_from([b"nan", b"inf", b"1" + b"0" * 30, b"x" * 140_000,
                                         b"\n\n", b",,,", b"\x00", b"\xff\xfe"]))

    @st.composite
    def build(draw: st.DrawFn) -> bytes:
        data = bytearray(base)
        for _ in range(draw(st.integers(1, 4))):
            pos = draw(st.integers(0, len(data)))
            op = draw(st.sampled_from(["flip", "insert", "delete", "cut"]))
            if op == "flip" and pos < len(data):
                data[pos] ^= 1 << draw(st.integers(0, 7))
            elif op == "insert":
                data[pos:pos] = draw(inserts)
            elif op == "delete":
                del data[pos:pos + draw(st.integers(1, 64))]
            elif op == "cut":
                del data[pos:]
        return bytes(data)

    return build()


@pytest.mark.parametrize(("name", "base"), [("log.csv", CSV), ("log.journal", JOURNAL)])
def test_fuzzed_log_bytes(tmp_path, capsys, name, base):
    @settings(FUZZ, max_examples=40)
    @given(mutated(base))
    def run(data: bytes) -> None:
        f = tmp_path / name
        f.write_bytes(data)
        with no_hang():
            code = tcli.main(["info", str(f), "--json"])
        err = capsys.readouterr().err
        assert "Traceback" not in err, err
        assert code in TELEMETRY_INFO_CODES, (code, err)
        event(f"exit {code}")

    run()
