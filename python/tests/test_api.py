"""The polytope calculator, the error paths (each with the message `dmpc` prints), the
array conventions, `help(dmpc)` and `run`."""

import json
import os
import pydoc
import signal
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest

import dmpc
from conftest import ROOT, cli, cli_error, dmpc_binary, scenario


# ---- polytopes ---------------------------------------------------------------------

def test_polytope_round_trip():
    a = dmpc.Polytope.box([2.0, 1.0])
    b = dmpc.Polytope.box([0.5, 0.25])
    assert a.dim == 2 and a.P.shape == (4, 2) and a.q.shape == (4,)
    again = dmpc.Polytope(a.P, a.q)
    assert again.contains(a) and a.contains(again)
    # (a ∼ b) ⊕ b = a for boxes, and a ∼ b is the box of the differences
    d = a - b
    np.testing.assert_allclose(sorted(map(tuple, d.vertices())),
                               sorted([(x, y) for x in (-1.5, 1.5) for y in (-0.75, 0.75)]))
    back = d + b
    assert back.contains(a) and a.contains(back)
    assert a.volume() == pytest.approx(8.0)
    assert d.volume() == pytest.approx(3.0 * 1.5)
    assert (a & dmpc.Polytope.box([1.0, 1.0], [0.0, -5.0])).volume() == pytest.approx(2.0)
    assert [0.0, 0.0] in a and [2.1, 0.0] not in a
    # image and projection
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    r = rot @ a
    assert r.contains([-0.9, 1.9]) and not r.contains([1.9, 0.9])
    cube = dmpc.Polytope.box([1.0, 2.0, 3.0])
    assert cube.vertices().shape == (8, 3)
    assert cube.volume() == pytest.approx(48.0)
    flat = cube.project([0, 2])
    assert flat.dim == 2 and flat.volume() == pytest.approx(12.0)
    c, radius = cube.chebyshev_center()
    np.testing.assert_allclose(c, 0.0, atol=1e-9)
    assert radius == pytest.approx(1.0)
    assert cube.support([0.0, 0.0, 1.0]) == pytest.approx(3.0)
    assert cube.minimal().P.shape[0] == 6


def test_polytope_with_equalities_and_the_empty_set():
    cube = dmpc.Polytope.box([1.0, 1.0, 1.0])
    plane = dmpc.Polytope(cube.P, cube.q, E=[[0.0, 0.0, 1.0]], f=[0.5])
    assert plane.vertices().shape == (4, 3)
    assert plane.E.shape == (1, 3)
    empty = dmpc.Polytope([[1.0], [-1.0]], [-1.0, -1.0])
    assert empty.is_empty()
    assert empty.vertices().shape == (0, 1)
    assert empty.chebyshev_center() is None


def test_invariant_sets_of_the_double_integrator():
    A = [[1.0, 1.0], [0.0, 1.0]]
    B = [[0.5], [1.0]]
    C = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
    D = [[0.0], [0.0], [1.0]]
    Y = dmpc.Polytope.box([1.0, 1.0, 1.0])
    W = dmpc.Polytope.box([0.15, 0.3])  # a box around B·[-0.3, 0.3]
    cinf, it = dmpc.mrci(A, B, C, D, Y, W)
    assert it >= 1 and not cinf.is_empty()
    assert dmpc.Polytope.box([1.0, 1.0]).contains(cinf)
    oa, _ = dmpc.mroa(A, B, C, D, [[-1.0, -1.5]], Y, W)
    assert cinf.contains(oa)  # any admissible invariant set lies in C∞


# ---- arrays --------------------------------------------------------------------------

def test_arrays_in_any_array_like_form_and_out_as_c_contiguous_f64():
    ctl = dmpc.Controller(scenario("robust-feasibility"))
    for x in ([0.1, 0.2], (0.1, 0.2), np.array([0.1, 0.2], dtype=np.float32),
              np.array([[0.1], [0.2]]), np.array([0.1, 0.5, 0.2])[::2]):
        u, plan, _ = ctl.step(x)
        assert u.dtype == np.float64 and u.flags["C_CONTIGUOUS"]
        assert plan["x"].flags["C_CONTIGUOUS"]


# ---- errors: the class and the message the dmpc command prints --------------------

def test_dimension_errors_are_value_errors_with_the_library_message():
    ctl = dmpc.Controller(scenario("robust-feasibility"))
    with pytest.raises(ValueError, match=r"dimension mismatch in measured state x: expected a vector of 2 entries, found shape \(3,\)"):
        ctl.step([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="entries must be finite"):
        ctl.step([float("nan"), 0.0])
    with pytest.raises(ValueError, match="dimension mismatch in the operands of pdiff"):
        dmpc.Polytope.box([1.0]) - dmpc.Polytope.box([1.0, 1.0])
    with pytest.raises(ValueError, match="dimension mismatch in q"):
        dmpc.Polytope([[1.0, 0.0]], [1.0, 2.0])
    with pytest.raises(ValueError, match="not an array of numbers"):
        dmpc.Polytope([["a", "b"]], [1.0])
    with pytest.raises(ValueError, match="half-widths must be >= 0"):
        dmpc.Polytope.box([1.0, -1.0])
    with pytest.raises(ValueError, match=r"lower\[0\] = 2 is above upper\[0\] = 1"):
        dmpc.Polytope.box([1.0], [2.0])
    with pytest.raises(ValueError, match="at least one dimension"):
        dmpc.Polytope.box([])
    with pytest.raises(ValueError, match="probability"):
        dmpc.bound(1.0, n=100, m=100, lam=1.5, sigma_min=1.0, sigma_max=3.0)


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_FIELD = """name = "bad"
horizon = 10
[system]
A = [[1.0, 1.0], [0.0, 1.0]]
B = [[0.5], [1.0]]
C = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
D = [[0.0], [0.0], [1.0]]
[constraints]
bound = [1.0, 1.0]
[disturbance]
kind = "box-image"
bound = [0.3]
[policy]
kind = "nilpotent"
[terminal]
kind = "origin"
[cost]
kind = "quadratic"
Q = 0.001
R = 100.0
"""


def test_scenario_errors_name_the_file_and_field_as_the_cli_does(tmp_path):
    path = _write(tmp_path, "bad.toml", BAD_FIELD)
    with pytest.raises(dmpc.ScenarioError) as e:
        dmpc.Scenario.load(path)
    assert str(e.value) == cli_error("design", str(path))
    assert str(path) in str(e.value) and "constraints" in str(e.value)
    # the same text from a string names the name given
    with pytest.raises(dmpc.ScenarioError, match="^inline.toml: "):
        dmpc.Scenario.from_toml(BAD_FIELD, "inline.toml")
    broken = _write(tmp_path, "broken.toml", "name = \n")
    with pytest.raises(dmpc.ScenarioError) as e:
        dmpc.design(broken)
    assert str(e.value) == cli_error("design", str(broken))


def test_a_disturbance_too_large_is_a_design_error_with_delta_max(tmp_path):
    text = BAD_FIELD.replace("bound = [1.0, 1.0]", "bound = [1.0, 1.0, 1.0]").replace(
        "bound = [0.3]", "bound = [0.9]")
    path = _write(tmp_path, "big-w.toml", text)
    with pytest.raises(dmpc.DesignError, match="delta_max") as e:
        dmpc.design(path)
    assert isinstance(e.value, dmpc.DmpcError)
    assert str(e.value) == cli_error("design", str(path))


def test_missing_files_wrong_kinds_and_bad_options():
    with pytest.raises(OSError, match="cannot read"):
        dmpc.Scenario.load(ROOT / "no-such-file.toml")
    with pytest.raises(dmpc.ScenarioError, match=r"design\(\) needs a single scenario; this is a team scenario"):
        dmpc.design(scenario("two-mass"))
    with pytest.raises(dmpc.ScenarioError, match=r"simulate\(\) needs a single scenario; this is a uav-team"):
        dmpc.simulate(scenario("uav-team"))
    with pytest.raises(dmpc.ScenarioError, match="needs a team scenario"):
        dmpc.simulate_team(scenario("robust-feasibility"))
    with pytest.raises(dmpc.ScenarioError, match="unknown method `sideways`"):
        dmpc.simulate_team(scenario("two-mass"), method="sideways")
    with pytest.raises(dmpc.ScenarioError, match="unknown solver `fast`"):
        dmpc.simulate(scenario("robust-feasibility"), solver="fast")
    with pytest.raises(dmpc.ScenarioError, match="must be >= 1"):
        dmpc.simulate(scenario("robust-feasibility"), runs=0)
    with pytest.raises(dmpc.ScenarioError, match=r"\[delay\]"):
        dmpc.simulate(scenario("time-delay"))
    with pytest.raises(dmpc.ScenarioError, match="give a finite level"):
        dmpc.predict(scenario("predict-a1-control"), wa=-1.0, wp=0.3)


def test_set_errors():
    slab = dmpc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0])
    with pytest.raises(dmpc.SetError, match="unbounded"):
        slab.vertices()
    assert issubclass(dmpc.SetError, dmpc.DmpcError)


# ---- the GIL, help(), run() ----------------------------------------------------------

def test_monte_carlo_releases_the_gil():
    """A Python thread keeps running while simulate() works in another."""
    ticks = []
    done = threading.Event()

    def ticker():
        while not done.is_set():
            ticks.append(1)
            done.wait(0.001)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        dmpc.simulate(scenario("robust-feasibility"), runs=200, steps=100, seed=2)
    finally:
        done.set()
        t.join()
    assert len(ticks) > 5, len(ticks)


def test_help_lists_the_api():
    text = pydoc.render_doc(dmpc, renderer=pydoc.plaintext)
    for name in ["Scenario", "design", "Design", "Controller", "simulate", "simulate_team",
                 "sets", "predict", "bound", "Polytope", "mrci", "mroa", "run",
                 "DmpcError", "Algorithm 2.1"]:
        assert name in text, name
    assert "Pontryagin" in pydoc.render_doc(dmpc.Polytope.pdiff, renderer=pydoc.plaintext)
    assert "(u, plan, info)" in (dmpc.Controller.step.__doc__ or "")
    assert dmpc.__version__.count(".") == 2


def test_run_launches_the_process_team_and_returns_its_summary(tmp_path, monkeypatch):
    bins = dmpc_binary().parent
    out = tmp_path / "run"
    s = dmpc.run(scenario("two-mass"), out=out, steps=6, bin_dir=bins)
    assert s["run_dir"] == str(out)
    assert (out / "summary.json").is_file() and (out / "trajectories.svg").is_file()
    assert s["status"] == "ok" and s["steps"] == 6 and s["agents"] == 2, s
    assert s["infeasible_subproblems"] == 0 and s["true_violations"] == 0, s
    # the summary the CLI computes from the same folder (`dmpc report`)
    again = json.loads(cli("report", str(out), "--json").stdout)
    assert {k: v for k, v in s.items() if k != "run_dir"} == again
    with pytest.raises(dmpc.DmpcError, match="cannot read"):
        dmpc.run(ROOT / "nope.toml", out=tmp_path / "r2", bin_dir=bins)
    with pytest.raises(dmpc.DmpcError, match="unexpected argument '--no-such-flag'"):
        dmpc.run(scenario("two-mass"), out=tmp_path / "r4", extra_args=["--no-such-flag"])
    with pytest.raises(ValueError, match="timeout"):
        dmpc.run(scenario("two-mass"), out=tmp_path / "r5", timeout=0, bin_dir=bins)
    # the default folder: a new temporary one
    tmp = dmpc.run(scenario("two-mass"), steps=2, bin_dir=bins)
    assert Path(tmp["run_dir"]).name.startswith("dmpc-run-"), tmp["run_dir"]
    assert (Path(tmp["run_dir"]) / "summary.json").is_file()
    shutil.rmtree(tmp["run_dir"])
    # found on PATH, as the CLI finds them beside itself
    monkeypatch.delenv("DMPC_BIN_DIR", raising=False)
    monkeypatch.setenv("PATH", f"{tmp_path}:{bins}")
    assert dmpc.run(scenario("two-mass"), out=tmp_path / "r6", steps=2)["steps"] == 2
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(dmpc.DmpcError, match="process binaries not found"):
        dmpc.run(scenario("two-mass"), out=tmp_path / "r3")


def test_run_timeout_stops_the_team_and_raises(tmp_path):
    """A run longer than its timeout is stopped; its folder still holds the summary."""
    out = tmp_path / "slow"
    with pytest.raises(dmpc.DmpcError, match="timed out after 1.5 s"):
        dmpc.run(scenario("two-mass"), out=out, steps=400, extra_args=["--pace-ms", "50"],
                 bin_dir=dmpc_binary().parent, timeout=1.5)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"].startswith("timed out after 1.5 s: the team was stopped"), summary
    assert 0 < summary["steps"] < 400, summary["steps"]


def test_run_ctrl_c_stops_the_team_and_raises_keyboard_interrupt(tmp_path):
    """SIGINT during run() reaches Python (the launcher installs no handler of its own):
    the team is stopped, the folder written, then KeyboardInterrupt is raised."""
    out = tmp_path / "interrupted"
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            dmpc.run(scenario("two-mass"), out=out, steps=400, extra_args=["--pace-ms", "50"],
                     bin_dir=dmpc_binary().parent, timeout=60)
    finally:
        timer.cancel()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"].startswith("interrupted from Python: the team was stopped"), summary
