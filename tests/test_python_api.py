"""The Python front doors: docs/python-api.md's code runs, and ``import twin`` stays light.

The page's ```python blocks are run in order in one namespace, from a temporary copy of
the paths they read (examples/) so that what they write stays out of the checkout; a
block that raises fails the test. Their figures are not asserted here (the commands'
tests and docs/replay.md own them); what is: the summary is the ``--json`` dictionary,
and the results have the named fields the page shows.
"""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "python-api.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(encoding="utf-8"), flags=re.S)


@pytest.fixture(scope="module")
def page_namespace(tmp_path_factory, request):
    cwd = tmp_path_factory.mktemp("api")
    shutil.copytree(ROOT / "examples", cwd / "examples")
    namespace: dict = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        for i, code in enumerate(_blocks()):
            exec(compile(code, f"{PAGE.name}, block {i + 1}", "exec"), namespace)
    namespace["__cwd__"] = cwd
    return namespace


def test_the_page_has_the_three_line_paper_scenario():
    first = _blocks()[0]
    statements = [line for line in first.splitlines() if line.strip()]
    assert statements[0] == "import twin"
    assert len(statements) == 4  # the import and three lines: run, report, plot
    assert len(_blocks()) >= 6  # twin: run, table, choices, models; telemetry: replay, fit


def test_every_block_ran_and_wrote_what_it_says(page_namespace):
    cwd = page_namespace["__cwd__"]
    png = (cwd / "runs/api/run.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert (cwd / "runs/api/run.csv").read_text().startswith("t_us,")
    assert (cwd / "runs/api/replay/report.html").exists()
    assert (cwd / "runs/api/replay/metrics.json").exists()


def test_summary_is_the_json_the_command_prints(page_namespace, tmp_path):
    # The same run (defaults, seed 0, 10 s) through `twin simulate --json`: every key
    # and value equal but the wall-clock ones and the paths the command wrote.
    run = page_namespace["run"]
    res = subprocess.run([sys.executable, "-m", "twin", "simulate", "--json", "--no-plot",
                          "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    command = json.loads(res.stdout)
    ours = json.loads(json.dumps(run.summary()))
    for d in (command, ours):
        d.pop("rt_factor")
    assert command.pop("log") == str(tmp_path / "run.csv")
    assert ours == command


def test_results_have_named_fields(page_namespace):
    run, result = page_namespace["run"], page_namespace["result"]
    assert run.table.dtype.names[:2] == ("t_us", "seq")
    assert not run.fell and run.seconds == pytest.approx(10.0)
    assert result.passed is all(m.passed for m in result.metrics.values())
    assert result.metrics["align.lag_ms"].unit == "ms"
    fitted = page_namespace["fitted"]
    # The log's robot has +15 % J_r (docs/replay.md): the fit moves it up from nominal.
    assert fitted.estimates[0].value > fitted.estimates[0].nominal
    # ... and a 0.5 deg gearbox backlash (telemetry/replay/example.py) the nominal
    # parameters lack: the momentum balance warns that its model does not hold
    assert fitted.estimates[0].method == "balance"
    assert any(w.startswith("momentum balance: encoder residual") for w in fitted.warnings)


def test_import_twin_and_telemetry_stay_light():
    # Lazy names (PEP 562): neither the physics engine, python-control nor matplotlib
    # loads on import; the heavy parts come with the first run, design or plot.
    code = ("import sys, twin, telemetry; "
            "twin.Params; twin.Scenario; telemetry.open_log; telemetry.draft_column_map; "
            "print(sorted(m for m in ('pybullet', 'control', 'matplotlib', 'scipy') "
            "if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd=ROOT, check=True)
    assert res.stdout.strip() == "[]"


def test_telemetry_modules_keep_their_paths_and_are_callable():
    import telemetry
    import telemetry.fit as fit_module
    from telemetry.replay import load_log

    assert callable(telemetry.replay) and callable(telemetry.fit)
    assert fit_module.DEFAULT_FREE == ("robot.rw_inertia", "motor_rw.viscous_friction",
                                       "motor_wheel.viscous_friction")
    assert load_log.__module__ == "telemetry.replay.logs"


@pytest.mark.parametrize("first", ["import telemetry", "import telemetry.fit as m",
                                   "from telemetry.replay import load_log",
                                   "import telemetry.replay.api"])
def test_telemetry_replay_and_fit_are_the_modules_and_callable_whatever_comes_first(first):
    # The import system sets telemetry.fit / telemetry.replay to the submodule when it
    # first imports it (telemetry/frontdoor.py says why that rules out exporting two
    # functions under those names). In a new interpreter, whichever import comes first,
    # the attributes are the modules, the full import paths work, and calling one runs
    # telemetry.api's function of that name: a missing log is its InputError.
    code = (f"{first}\n"
            "import telemetry, telemetry.fit as m, telemetry.replay as r\n"
            "from telemetry.fit import DEFAULT_FREE\n"
            "from telemetry.replay import load_thresholds\n"
            "assert m is telemetry.fit and r is telemetry.replay, (m, r)\n"
            "assert m.DEFAULT_FREE == DEFAULT_FREE and callable(load_thresholds)\n"
            "for call in (telemetry.replay, telemetry.fit):\n"
            "    try:\n"
            "        call('no-such-log.journal')\n"
            "    except telemetry.InputError as e:\n"
            "        print(call.__name__, type(e).__name__)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT, check=True)
    assert res.stdout.split() == ["telemetry.replay", "InputError",
                                  "telemetry.fit", "InputError"]
