"""dmpc: robust constrained and decentralized Model Predictive Control.

After A. G. Richards, *Robust Constrained Model Predictive Control*, MIT PhD thesis,
2005. The Rust library behind the ``dmpc`` command, with NumPy arrays in and out.

Scenarios
    ``Scenario.load(path)``, ``Scenario.from_toml(text, name)``: TOML scenario files
    (those of ``deploy/scenarios/``), validated on loading.
Design and control (Chapter 2)
    ``design(scenario)`` -> ``Design``: K(j), L(j), the tightened sets Y(j) (2.8), the
    terminal set, delta_max, alpha and beta.
    ``Controller(scenario_or_design)``: ``step(x) -> (u, plan, info)``, Algorithm 2.1
    with the candidate fallback of Remark 2.4.
Simulation
    ``simulate(scenario, runs=..., nominal=...)``: Monte Carlo of Algorithm 2.1, the
    summary of ``dmpc sim --json``.
    ``simulate_team(scenario, method=...)``: centralized, decentralized (Algorithm 4.1)
    or decoupled MPC of a team (Section 4.5).
    ``run(scenario, ...)``: the team as separate processes, launched as ``dmpc run``
    launches them (the same launcher, in this process); returns its ``summary.json``.
Analysis
    ``sets(scenario)``: C-infinity, X_F, X_feas, X_next (Section 2.5.3).
    ``predict(scenario, wa=, wp=)``: closed-loop RMS prediction (Algorithm 5.2).
    ``bound(z, n=, m=, lam=, sigma_min=, sigma_max=)``: G_NM of Section 3.A.
Sets
    ``Polytope(P, q, E=None, f=None)``, ``Polytope.box(upper, lower=None)``: ``pdiff``
    (``-``), ``minkowski`` (``+``), ``intersect`` (``&``), ``image`` (``M @ p``),
    ``project``, ``contains`` (``in``), ``volume``, ``vertices``, ``minimal``;
    ``mrci(...)``, ``mroa(...)``.
Errors
    ``ValueError`` for arguments of the wrong shape or range; ``ScenarioError``,
    ``DesignError``, ``SetError``, ``SolverError`` (all ``DmpcError``) otherwise, with
    the message the ``dmpc`` command prints.

Long computations (designs, sets, Monte Carlo) release the GIL.
"""

from ._dmpc import (
    CONTAINS_TOL,
    Controller,
    Design,
    DesignError,
    DmpcError,
    Polytope,
    Scenario,
    ScenarioError,
    SetError,
    SolverError,
    __version__,
    bound,
    design,
    mrci,
    mroa,
    predict,
    run,
    sets,
    simulate,
    simulate_team,
)

__all__ = [
    "__version__",
    "CONTAINS_TOL",
    "Controller",
    "Design",
    "DesignError",
    "DmpcError",
    "Polytope",
    "Scenario",
    "ScenarioError",
    "SetError",
    "SolverError",
    "bound",
    "design",
    "mrci",
    "mroa",
    "predict",
    "run",
    "sets",
    "simulate",
    "simulate_team",
]
