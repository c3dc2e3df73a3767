"""The thesis's numbers through the Python package: Section 2.5.1 (K, Y(1), Y(2), robust
vs nominal feasibility), Section 4.5 (the energy ordering of Table 4.1), Chapter 5's
prediction, Section 3.A's bound, Section 2.5.3's sets; and agreement with `dmpc`."""

import math

import numpy as np
import pytest

import dmpc
from conftest import cli_json, scenario

FEASIBILITY = scenario("robust-feasibility")


@pytest.fixture(scope="module")
def robust_design():
    return dmpc.design(FEASIBILITY)


def test_section_2_5_1_policy_is_the_nilpotent_gain(robust_design):
    d = robust_design
    assert d.horizon == 10
    assert d.dims == (2, 1, 3)
    assert len(d.K) == 10
    np.testing.assert_allclose(d.K[0], [[-1.0, -1.5]], atol=1e-9)
    # nilpotent: L(2) = (A + B K)^2 = 0, and every later transition too
    assert np.abs(d.L[2]).max() < 1e-9
    assert d.robust


def _half_widths(p: dmpc.Polytope) -> list:
    """Support of Y(j) along +e_i: the bound on |y_i| for a symmetric box."""
    return [p.support(np.eye(3)[i]) for i in range(3)]


def test_section_2_5_1_tightened_sets(robust_design):
    d = robust_design
    np.testing.assert_allclose(_half_widths(d.Y(0)), [1.0, 1.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(_half_widths(d.Y(1)), [0.85, 0.7, 0.4], atol=1e-9)
    for j in range(2, 11):
        np.testing.assert_allclose(_half_widths(d.Y(j)), [0.7, 0.4, 0.1], atol=1e-9)
    assert d.Y_offsets.shape == (11, d.Y_rows.shape[0])
    assert d.Y_offsets.flags["C_CONTIGUOUS"] and d.Y_offsets.dtype == np.float64
    with pytest.raises(ValueError, match="at most the horizon"):
        d.Y(11)


def test_design_matches_dmpc_design_json(robust_design):
    d = robust_design
    v = cli_json("design", str(FEASIBILITY))
    assert d.delta_max == pytest.approx(v["delta_max"], rel=1e-12)
    assert d.alpha == pytest.approx(v["alpha"], rel=1e-12)
    assert d.beta == pytest.approx(v["beta"], rel=1e-12)
    np.testing.assert_array_equal(d.Y_rows, np.array(v["rows"]))
    np.testing.assert_array_equal(d.Y_offsets, np.array(v["offsets"]))
    for k, kv in zip(d.K, v["K"]):
        np.testing.assert_array_equal(k, np.array(kv))


def test_robust_mpc_never_infeasible_nominal_mostly_is():
    robust = dmpc.simulate(FEASIBILITY, runs=100, steps=100, seed=1)
    nominal = dmpc.simulate(FEASIBILITY, runs=100, steps=100, seed=1, nominal=True)
    assert robust["infeasible_runs"] == 0
    assert robust["true_violations"] == 0
    assert robust["mode"] == "robust" and nominal["mode"] == "nominal"
    # the thesis has 98 of 100; the library's own test asserts at least 80
    assert nominal["infeasible_runs"] >= 80, nominal["infeasible_runs"]


def test_simulate_gives_the_summary_of_dmpc_sim_json():
    py = dmpc.simulate(FEASIBILITY, runs=8, steps=30, seed=3)
    cli = cli_json("sim", str(FEASIBILITY), "--runs", "8", "--steps", "30", "--seed", "3")
    assert set(py) == set(cli)
    assert set(py["solve_time_us"]) == set(cli["solve_time_us"])
    for key in ["runs", "steps", "infeasible_runs", "infeasible_steps", "true_violations",
                "fallbacks", "scenario", "mode", "seed", "solver", "infeasible_at_start"]:
        assert py[key] == cli[key], key
    for key in ["mean_cost", "mean_fuel", "min_true_margin"]:
        assert py[key] == pytest.approx(cli[key], rel=1e-9), key


def test_simulate_records_are_arrays():
    r = dmpc.simulate(FEASIBILITY, runs=2, steps=20, seed=5, records=True)
    assert len(r["records"]) == 2
    rec = r["records"][0]
    assert rec["x"].shape == (20, 2) and rec["u"].shape == (20, 1)
    assert np.all(np.abs(rec["u"]) <= 1.0 + 1e-6)
    assert np.all(rec["margin"] >= -1e-6)
    assert rec["infeasible_at"] is None


def test_controller_step_follows_the_tightened_sets(robust_design):
    ctl = dmpc.Controller(robust_design)
    x = np.array([0.5, -0.2])
    u, plan, info = ctl.step(x)
    assert info["feasible"] and info["status"] == "solved" and info["fallback"] is None
    assert u.shape == (1,)
    assert plan["u"].shape == (11, 1) and plan["x"].shape == (12, 2)
    assert plan["y"].shape == (11, 3)
    np.testing.assert_allclose(plan["x"][0], x)
    np.testing.assert_allclose(plan["u"][0], u)
    # the plan's outputs lie in the tightened sets Y(j)
    for j in range(11):
        assert robust_design.Y(j).contains(plan["y"][j], 1e-6), j
    # the candidate of the next step exists, so a second step is feasible too
    x1 = robust_design.A @ x + robust_design.B @ u
    u1, _, info1 = ctl.step(x1)
    assert info1["feasible"] and u1 is not None


def test_controller_from_a_path_equals_one_from_a_design(robust_design):
    a = dmpc.Controller(str(FEASIBILITY))
    b = dmpc.Controller(robust_design)
    for x in ([0.3, 0.1], [-0.6, 0.4]):
        ua, _, _ = a.step(x)
        ub, _, _ = b.step(x)
        np.testing.assert_allclose(ua, ub, atol=1e-9)


def test_infeasible_state_gives_no_input():
    ctl = dmpc.Controller(FEASIBILITY, nominal=False)
    u, plan, info = ctl.step([0.99, 0.99])
    assert u is None and plan is None
    assert not info["feasible"]


def test_two_mass_energy_ordering_of_table_4_1():
    energy = {}
    for method in ["centralized", "decentralized", "decoupled"]:
        s = dmpc.simulate_team(scenario("two-mass"), method=method)
        assert s["method"] == method
        assert s["infeasible_runs"] == 0 and s["true_violations"] == 0, s
        assert s["max_coupled"] <= 1.0 + 1e-6
        energy[method] = s["control_energy"]["mean_per_run"]
    assert energy["centralized"] <= energy["decentralized"] * (1 + 1e-6), energy
    assert energy["decentralized"] < energy["decoupled"], energy


def test_simulate_team_gives_the_summary_of_dmpc_sim_json():
    args = ["--runs", "2", "--steps", "20", "--seed", "4"]
    cli = cli_json("sim", str(scenario("two-mass")), "--method", "decentralized", *args)
    py = dmpc.simulate_team(scenario("two-mass"), method="decentralized", runs=2, steps=20, seed=4)
    assert set(py) == set(cli)
    assert len(py["per_subsystem"]) == 2
    for key in ["method", "runs", "steps", "infeasible_runs", "true_violations", "fallbacks",
                "centralized_solves_after_start"]:
        assert py[key] == cli[key], key
    assert py["control_energy"]["total"] == pytest.approx(cli["control_energy"]["total"], rel=1e-6)


def test_prediction_values_of_section_5_6():
    path = scenario("predict-a1-control")
    p = dmpc.predict(path, wa=0.05, wp=0.3)
    assert p["region"] == "unconstrained"
    assert p["w_max"] == pytest.approx(0.5, abs=1e-3)  # the end of Fig. 5-2's axes
    assert p["rms"] == pytest.approx(0.05 * p["g_kl"], abs=1e-12)
    assert dmpc.predict(path, wa=0.4, wp=0.3)["region"] == "not_robust"
    assert dmpc.predict(path, wa=0.1, wp=0.6)["region"] == "infeasible"
    assert dmpc.predict(path, wa=0.49, wp=0.5)["region"] == "transition"
    cli = cli_json("predict", str(path), "--wa", "0.05", "--wp", "0.3")
    assert set(cli) == set(p) | {"predict_time_us"}
    for key in ["w_max", "w_c", "g_kl", "g_kh", "lambda", "rms"]:
        assert p[key] == pytest.approx(cli[key], rel=1e-12), key


def test_bound_of_section_3_a():
    g = dmpc.bound(1.0, n=100, m=100, lam=0.95, sigma_min=1.0, sigma_max=3.0)
    assert 3.0 <= g < 3.7
    cli = cli_json("bound", "1.0", "--n", "100", "--m", "100", "--lambda", "0.95",
                   "--sigma-min", "1", "--sigma-max", "3")
    assert g == pytest.approx(cli["g"], rel=1e-12)
    # a higher confidence needs a higher level
    assert dmpc.bound(1.0, n=100, m=100, lam=0.99, sigma_min=1.0, sigma_max=3.0) > g


def test_sets_prove_robust_feasibility():
    s = dmpc.sets(FEASIBILITY)
    assert s["x_next_subset_x_feas"] is True
    assert s["x_feas_subset_c_inf"] is True
    assert s["x_next"].contains(s["x_f"])
    assert s["x_feas"].contains(s["x_next"])
    # X_feas within the state limits |x| <= 1
    v = s["x_feas"].vertices()
    assert v.shape[1] == 2 and np.abs(v).max() <= 1.0 + 1e-9
    assert 0.0 < s["x_feas"].volume() <= s["c_inf"].volume() + 1e-9
    assert not math.isnan(s["c_inf"].volume())
