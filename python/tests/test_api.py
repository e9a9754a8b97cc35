"""The package's API on every example, and its errors."""

import json
import pickle
import subprocess

import pytest

import cellc
from conftest import EXAMPLES, ROOT


def without_seconds(report):
    assert isinstance(report.pop("train_s"), float)
    for p in report["properties"]:
        assert isinstance(p.pop("seconds"), float)
    return report


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_the_api_on_every_example(path, cellc_bin):
    cell = cellc.compile(path)
    assert cell.name and cell.robots and cell.tasks
    assert cell.path == str(path)
    assert len(cell.properties) >= 1
    model, props = cell.prism()
    assert "mdp" in model and "module" in model
    dtmc, _ = cell.prism(model="dtmc")
    assert "dtmc" in dtmc
    assert all(name in props for name, _ in cell.properties if name)
    # verify() is `cellc verify --json`, number for number.
    r = cell.verify(width=0.1, seed=4, check=True)
    out = subprocess.run(
        [cellc_bin, "verify", path, "--json", "--width", "0.1", "--seed", "4", "--check"],
        capture_output=True,
        text=True,
    )
    assert out.returncode in (0, 1), out.stderr
    assert without_seconds(r) == without_seconds(json.loads(out.stdout))
    assert [p["name"] for p in r["properties"]] == [n for n, _ in cell.properties]
    s = cell.simulate(scheduler="greedy", cycles=20, seed=1, check=True)
    assert s["cycles"] == 20 and s["completed"] == 20 and s["violations"] == 0
    assert 0 < s["min_s"] <= s["avg_s"] <= s["max_s"]
    # The path names the text: the model files it names (the URDF example's robots
    # and meshes) are read next to it, as when a pickled cell is compiled again.
    again = cellc.compile(path=path, text=cell.text, interrupt=0.0)
    assert again.robots == cell.robots
    if "urdf =" in cell.text:
        # Unnamed, the text reads them from the working directory: not there.
        with pytest.raises(cellc.CellError, match="E0404"):
            cellc.compile(text=cell.text)
    else:
        assert cellc.compile(text=cell.text, interrupt=0.0).robots == cell.robots
    back = pickle.loads(pickle.dumps(cell))
    assert back.tasks == cell.tasks and back.text == cell.text


def test_explore_and_optimal_match_the_command_line(cellc_bin):
    path = ROOT / "examples" / "small_glue.cell"
    cell = cellc.compile(path)
    e = cell.explore()
    out = json.loads(
        subprocess.run([cellc_bin, "explore", path, "--json"], capture_output=True, text=True).stdout
    )
    for k in ("states", "transitions", "choices", "deadlocks", "optimal_cycle_s", "random_cycle_s",
              "max_collision_probability", "model_bytes"):
        assert e[k] == out[k], k
    assert set(e) == set(out)
    o = cell.optimal(budget_s=5.0)
    cli = json.loads(
        subprocess.run(
            [cellc_bin, "optimal", path, "--json", "--budget", "5s"], capture_output=True, text=True
        ).stdout
    )
    for k in ("cycle_s", "lower_bound_s", "proven", "method", "schedule_cycle_s", "schedule"):
        assert o[k] == cli[k], k
    assert o["proven"] and o["lower_bound_s"] <= o["cycle_s"] + 1e-9
    # Without interruptions the optimum can only be faster.
    det = cellc.compile(path, interrupt=0.0).optimal(budget_s=5.0)
    assert det["cycle_s"] <= o["cycle_s"] + 1e-9

def test_overrides_change_the_cell():
    path = ROOT / "examples" / "small_glue.cell"
    base = cellc.compile(path, interrupt=0.0)
    slow = base.with_overrides(speed=0.5)
    fast = base.with_overrides(speed=2.0)
    t = [c.simulate(cycles=5)["avg_s"] for c in (slow, base, fast)]
    assert t[0] > t[1] > t[2]
    assert slow.overrides == {"interrupt": 0.0, "repair_s": None, "speed": 0.5}
    rare = cellc.compile(path, interrupt=0.0).simulate(cycles=200, seed=3)
    often = cellc.compile(path, interrupt=0.2, repair_s=30).simulate(cycles=200, seed=3)
    assert often["avg_s"] > rare["avg_s"] + 1.0
    with pytest.raises(cellc.CellError, match="interrupt"):
        cellc.compile(path, interrupt=1.5)


def test_errors_on_a_bad_file(tmp_path):
    bad = tmp_path / "bad.cell"
    bad.write_text(
        "cell demo {\n  tick = 100 ms;\n  task t1 at (0, 0, 1) m { after = {t0}; }\n}\n"
    )
    with pytest.raises(cellc.CellError) as err:
        cellc.compile(bad)
    e = err.value
    assert "error[" in str(e) and "bad.cell:3" in str(e)
    assert e.diagnostics and all(d["severity"] in ("error", "warning") for d in e.diagnostics)
    assert any(d["code"] == "E0102" for d in e.diagnostics)
    with pytest.raises(cellc.CellError, match="cannot read|No such file"):
        cellc.compile(tmp_path / "missing.cell")
    with pytest.raises(cellc.CellError):
        cellc.compile(text="cell {")
    with pytest.raises(TypeError):
        cellc.compile()
    cell = cellc.compile(ROOT / "examples" / "small_glue.cell")
    with pytest.raises(ValueError, match="width"):
        cell.verify(width=0)
    with pytest.raises(ValueError, match="method"):
        cell.verify(method="nope")
    with pytest.raises(ValueError, match="mdp or dtmc"):
        cell.prism(model="ctmc")
    with pytest.raises(ValueError, match="scheduler|unknown"):
        cell.simulate(scheduler="nope")
