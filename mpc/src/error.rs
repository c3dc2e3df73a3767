//! The library's error type. Every variant carries enough context for the person
//! reading it to find the offending matrix, set or design choice.
//!
//! The cases that a caller or a test tells apart have their own variant (or a kind
//! enum inside one), with the interpolated values as fields; the Display text of each
//! is the message the library has always printed. This module imports nothing from the
//! rest of the crate (every module imports it), so the fields are std types only.

use thiserror::Error;

/// Errors from design, set computations and solves.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MpcError {
    /// Two matrices or a matrix and a set do not fit together.
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    Dimension {
        /// What was checked (e.g. "initial state x0").
        what: String,
        /// The size or shape expected, as text.
        expected: String,
        /// The size or shape given, as text.
        found: String,
    },
    /// A one-off design or argument error that no caller or test tells apart from the
    /// others (e.g. a plan of the wrong shape, an unsupported option). Cases that are
    /// told apart have their own variant below; add one rather than matching this text.
    #[error("invalid design: {0}")]
    Design(String),
    /// A count that must be at least one is zero (`what`: "horizon N", "update_every",
    /// "passive-aperture period N_R").
    #[error("invalid design: {what} must be >= 1")]
    MustBeAtLeastOne {
        /// The count that is zero.
        what: &'static str,
    },
    /// A scalar parameter is outside its range: `what` names it (e.g. "UAV force limit F",
    /// "probability λ", "time step"), `requirement` is the range ("finite and > 0",
    /// "finite and >= 0", "> 0", "in (0, 1)", "finite") and `value` the value given.
    #[error("invalid design: {what} must be {requirement}, got {value}")]
    OutOfRange {
        /// The parameter.
        what: String,
        /// The range it must lie in.
        requirement: &'static str,
        /// The value given.
        value: f64,
    },
    /// An argument or specification the request cannot use (see [`InputError`]).
    #[error("invalid design: {0}")]
    InvalidInput(InputError),
    /// A set given in the specification (W, Y or the target set Q) is empty.
    #[error("invalid design: the {0} is empty")]
    EmptyGivenSet(GivenSet),
    /// A tightened set of the design is empty: the disturbance (or the estimation error)
    /// is too large for the constraints (see [`TightenedSet`]).
    #[error("invalid design: {0}")]
    TightenedSetEmpty(TightenedSet),
    /// A terminal set that is only nominally invariant (the origin or the passive
    /// aperture, `terminal`) in a robust design whose candidate policy is not nilpotent
    /// (Remark 2.8): `max_l` = max |L(N)|, `max_lw` = max |L(N) w| over W.
    #[error(
        "invalid design: the {terminal} terminal set is only nominally invariant, so it needs a nilpotent candidate policy \
         with L(N) = 0 (Remark 2.8); this policy has max |L(N)| = {max_l:.3e} and max |L(N) w| = {max_lw:.3e} \
         over W. Use a nilpotent policy (nilpotent, nilpotent-steps, finite-horizon-lqr with M <= N) or a \
         robust invariant polytope"
    )]
    NotNilpotent {
        /// The terminal set: "origin" or "passive-aperture".
        terminal: &'static str,
        /// Largest entry magnitude of L(N).
        max_l: f64,
        /// Largest `‖L(N) w‖∞` over `w ∈ W`.
        max_lw: f64,
    },
    /// A terminal set or terminal law fails its admissibility or invariance check
    /// ((2.14), (4.10b), Prop. 2.1; see [`TerminalCheck`]).
    #[error("invalid design: {0}")]
    TerminalInadmissible(TerminalCheck),
    /// A terminal set came out empty (see [`EmptyTerminal`]).
    #[error("invalid design: {0}")]
    TerminalSetEmpty(EmptyTerminal),
    /// Measurement and application instants, delays or late commands that the delayed
    /// algorithms (3.2, 4.2) cannot use (see [`TimingError`]).
    #[error("invalid design: {0}")]
    Timing(TimingError),
    /// A computation refused because it would be too large (see [`SizeLimit`]).
    #[error("invalid design: {0}")]
    TooLarge(SizeLimit),
    /// The disturbance set is too large for any feasible set to exist (Remark 2.6).
    #[error(
        "disturbance too large: the tightened output set Y({horizon}) is empty; \
         the largest admissible scaling of W is delta_max = {delta_max:.6} \
         (requested scaling 1.0)"
    )]
    DisturbanceTooLarge {
        /// Horizon N: the empty set is Y(N).
        horizon: usize,
        /// δ_max (2.30): the largest scaling of W with a non-empty Y(N).
        delta_max: f64,
    },
    /// A set is empty, unbounded or otherwise unusable for the requested operation
    /// (see [`SetError`]).
    #[error("set error: {0}")]
    Set(SetError),
    /// A true team (the plant's side of a kind) was asked about a step it has not begun:
    /// the runtime's sequence was broken.
    #[error("invalid design: {}plant: step {step} has not begun", vehicle.map_or(String::new(), |v| format!("{v} ")))]
    StepNotBegun {
        /// The vehicles' name (`UAV`, `rover`), if the plant has one.
        vehicle: Option<&'static str>,
        /// The step asked about.
        step: usize,
    },
    /// A subproblem was given the others' plans without subsystem `missing`'s.
    #[error("invalid design: subproblem {subsystem}: the plan of subsystem {missing} is missing")]
    PlanMissing {
        /// The subsystem whose subproblem it is.
        subsystem: usize,
        /// The subsystem whose plan is missing.
        missing: usize,
    },
    /// A subproblem that needs its previous plan (the candidate to fall back on) was
    /// given none.
    #[error("invalid design: subproblem {0}: no previous plan to fall back on")]
    NoPreviousPlan(usize),
    /// A pair (A, B) or (A, C), or a closed loop, lacks a structural property the
    /// request needs (see [`StructureDefect`]).
    #[error("{0}")]
    Structure(StructureDefect),
    /// The numerical solver failed on an offline problem (LP/SOCP).
    #[error("solver failure in {context}: {status}")]
    Solver {
        /// The computation the solve was part of.
        context: String,
        /// What the solver reported.
        status: String,
    },
    /// A numerical routine did not converge.
    #[error("no convergence: {0}")]
    Convergence(String),
    /// The explicit (multi-parametric) solution of an MPC problem cannot be computed
    /// (see [`ExplicitError`]).
    #[error("explicit MPC: {0}")]
    Explicit(ExplicitError),
}

/// Why the explicit solution of an MPC problem (Section 6.1, mp-LP / mp-QP) failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ExplicitError {
    /// The problem has second-order-cone constraints: the explicit law is piecewise
    /// affine only for polytopic constraints.
    #[error("the problem has {cones} second-order cone(s); the explicit law needs linear constraints (polytopic Y, box or polytope terminal set)")]
    NotLinear {
        /// Second-order cones in the problem (with the state-only cones).
        cones: usize,
    },
    /// The problem was built with output offsets (a DMPC subproblem).
    #[error("the problem was built with output offsets (a DMPC subproblem); explicit laws are made for single systems")]
    Offsets,
    /// The quadratic cost is not strictly convex and not an LP.
    #[error("the cost is neither linear (mp-LP) nor strictly convex quadratic (mp-QP): {0}")]
    Cost(String),
    /// No state is feasible.
    #[error("no state is feasible: the feasible set of the MPC problem is empty")]
    NoFeasibleState,
    /// The feasible set is unbounded along a direction.
    #[error("the feasible set is unbounded along state {axis}; bound the states (output constraints on every state) or give explicit.box")]
    Unbounded {
        /// Index of the state along which it is unbounded.
        axis: usize,
    },
    /// The exploration would exceed the region limit.
    #[error("more than {limit} regions; raise explicit.max_regions if this is expected")]
    TooManyRegions {
        /// The limit.
        limit: usize,
    },
    /// A point of the feasible set next to a region's facet lies in no region and none
    /// could be computed there (numerical trouble).
    #[error("could not cover the feasible set next to the facet point {point:?} ({reason})")]
    Gap {
        /// The facet point.
        point: Vec<f64>,
        /// What went wrong there.
        reason: String,
    },
    /// The feasible set is not empty, but no full-dimensional region was found near a
    /// feasible state.
    #[error("no full-dimensional region found near the feasible state {point:?}: the law's regions are thinner than the tolerance there, or the solves break down (typical of large, highly degenerate LPs)")]
    NoRegion {
        /// The feasible state explored from.
        point: Vec<f64>,
    },
    /// A KKT system of a working set was singular.
    #[error("the working set {rows:?} at {point:?} gives a singular KKT system")]
    Singular {
        /// The working set (inequality rows).
        rows: Vec<usize>,
        /// The parameter at which it was found.
        point: Vec<f64>,
    },
}

/// The sets of a specification that [`MpcError::EmptyGivenSet`] names.
#[derive(Debug, Error, Clone, Copy, PartialEq, Eq)]
pub enum GivenSet {
    /// The disturbance set W.
    #[error("disturbance set W")]
    Disturbance,
    /// The output constraint set Y.
    #[error("output constraint set Y")]
    OutputConstraints,
    /// The target set Q of variable-horizon MPC.
    #[error("target set Q")]
    Target,
}

/// The tightened sets whose emptiness [`MpcError::TightenedSetEmpty`] reports.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TightenedSet {
    /// `Y_k(j)` of the team recursion (4.7), for the subsystem at planning position
    /// `position` (0-based; the set is printed with index `position + 1`).
    #[error(
        "the tightened set Y_{}(j = {step}) of (4.7) is empty: the disturbances are too large for this team \
         (planning position {position}, subsystem {subsystem})",
        .position + 1
    )]
    Team {
        /// Plan step j of the empty set.
        step: usize,
        /// Planning position, 0-based.
        position: usize,
        /// The subsystem at that position, 0-based.
        subsystem: usize,
    },
    /// The variable-horizon target set `Q(j)` of (2.51).
    #[error(
        "the tightened target set Q({step}) of (2.51) is empty: the disturbance is too large for this target"
    )]
    Target {
        /// Plan step j of the empty `Q(j)`.
        step: usize,
    },
    /// The variable-horizon constraint set `Y(j)` of (2.8).
    #[error(
        "the tightened constraint set Y({step}) of (2.8) is empty: the disturbance is too large for these constraints"
    )]
    Constraints {
        /// Plan step j of the empty `Y(j)`.
        step: usize,
    },
    /// Output feedback: a second-order cone is smaller than the estimation error.
    #[error("a cone constraint is smaller than the estimation error")]
    ConeBelowEstimationError,
}

/// The terminal checks behind [`MpcError::TerminalInadmissible`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TerminalCheck {
    /// The origin terminal set: output 0 is outside Y(N).
    #[error("origin terminal set is not admissible: output 0 violates Y(N) by {violation:.3e}")]
    OriginViolates {
        /// By how much output 0 violates Y(N).
        violation: f64,
    },
    /// (2.14a): inequality row `row` of R reaches `reach` > `bound` under K_f.
    #[error(
        "terminal polytope R is not robustly invariant under K_f: row {row} reaches {reach:.6} > {bound:.6} (2.14a)"
    )]
    NotInvariant {
        /// Inequality row of R, 0-based.
        row: usize,
        /// The row's largest value over the successors `(A + B K_f) R ⊕ L(N) W`.
        reach: f64,
        /// The row's offset in R.
        bound: f64,
    },
    /// (2.14a): equality row `row` of R ranges over `[lo, hi]` instead of `value`.
    #[error(
        "terminal polytope R is not robustly invariant under K_f: equality row {row} ranges over [{lo:.6}, {hi:.6}], not {value:.6} (2.14a)"
    )]
    NotInvariantEquality {
        /// Equality row of R, 0-based.
        row: usize,
        /// Smallest value of the row over the successors.
        lo: f64,
        /// Largest value of the row over the successors.
        hi: f64,
        /// The value the equality requires.
        value: f64,
    },
    /// (2.14b): cone `cone` of Y(N) is exceeded over R under K_f.
    #[error(
        "terminal polytope R is not admissible under K_f: cone {cone} of Y(N) reaches {reach:.6} > {radius:.6} (2.14b; \
         for R in more than 2 dimensions this is a conservative bound)"
    )]
    Cone {
        /// Cone of Y(N), 0-based.
        cone: usize,
        /// Largest `‖S (C + D K_f) x‖₂` over R (or a bound on it).
        reach: f64,
        /// The cone's radius in Y(N).
        radius: f64,
    },
    /// (2.14b): output row `row` of Y(N) is exceeded over R under K_f.
    #[error(
        "terminal polytope R is not admissible under K_f: output row {row} reaches {reach:.6} > {bound:.6} in Y(N) (2.14b)"
    )]
    OutputRow {
        /// Output row of Y(N), 0-based.
        row: usize,
        /// The row's largest value of `(C + D K_f) x` over R.
        reach: f64,
        /// The row's offset in Y(N).
        bound: f64,
    },
    /// (4.10b): row `row` of the summed terminal output of a team exceeds Y_Np(N).
    #[error(
        "terminal sets are not jointly admissible (4.10b): row {row} of the summed output reaches {reach:.6} > {bound:.6} in Y_Np(N)"
    )]
    JointRow {
        /// Row of the team polytope, 0-based.
        row: usize,
        /// The row's largest value of the summed terminal outputs.
        reach: f64,
        /// The row's offset in `Y_Np(N)`.
        bound: f64,
    },
    /// (4.10b): cone `cone` of the summed terminal output of a team exceeds Y_Np(N).
    #[error(
        "terminal sets are not jointly admissible (4.10b): cone {cone} of the summed output reaches {reach:.6} > {radius:.6} in Y_Np(N)"
    )]
    JointCone {
        /// Cone of the team constraints, 0-based.
        cone: usize,
        /// Largest norm of the summed terminal outputs in the cone (or a bound on it).
        reach: f64,
        /// The cone's radius in `Y_Np(N)`.
        radius: f64,
    },
    /// Passive aperture: `A^period − I` has a singular value near the rank cut-off, so
    /// `period` is not cleanly a period of the free motion.
    #[error(
        "passive aperture: A^{period} - I has a singular value {singular_value:.3e} (relative {relative:.1e}) near the rank cut-off; \
         N_R = {period} is not cleanly a period of the free motion"
    )]
    AperturePeriod {
        /// The period N_R, steps.
        period: usize,
        /// The singular value of `A^{N_R} − I` near the cut-off.
        singular_value: f64,
        /// That singular value relative to the largest one.
        relative: f64,
    },
    /// No terminal control keeps the state in X_F (R is not control invariant).
    #[error(
        "no terminal control keeps the state in X_F: the terminal polytope R is not control invariant"
    )]
    NotControlInvariant,
}

/// The empty terminal sets behind [`MpcError::TerminalSetEmpty`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EmptyTerminal {
    /// `X_F = R ∼ L(N)W` is empty: R is too small for the disturbance.
    #[error("terminal set X_F = R ∼ L(N)W is empty: R is too small for the disturbance")]
    TooSmall,
    /// The passive-aperture set: row `row` of Y(N) excludes a zero output.
    #[error("passive-aperture set is empty: Y(N) row {row} excludes a zero output")]
    ApertureRow {
        /// Row of Y(N), 0-based.
        row: usize,
    },
    /// The passive-aperture set is empty.
    #[error("passive-aperture terminal set is empty")]
    Aperture,
}

/// The timing errors behind [`MpcError::Timing`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TimingError {
    /// Algorithm 4.2: the instants of `subsystem` (at planning position `position`) are
    /// out of order (`measure` = t_p, `apply` = t̄_p, `period` = T).
    #[error(
        "timing of subsystem {subsystem} (position {position}): need t̄_prev ≤ t_p < t̄_p < T, got t_p = {measure}, t̄_p = {apply}, t̄_prev = {prev_apply}, T = {period}"
    )]
    SubsystemOrder {
        /// The subsystem, 0-based.
        subsystem: usize,
        /// Planning position, 0-based.
        position: usize,
        /// Its measurement instant `t_p`.
        measure: f64,
        /// Its application instant `t̄_p`.
        apply: f64,
        /// The application instant of the subsystem before it in the order (0 for the first).
        prev_apply: f64,
        /// The step length T.
        period: f64,
    },
    /// UAV teams: the instants of `uav` are out of order.
    #[error(
        "timing of UAV {uav}: need t̄_(p−1) ≤ t_p < t̄_p < T (UAVs plan in index order), \
         got t_p = {measure}, t̄_p = {apply}, t̄_(p−1) = {prev_apply}, T = {period}"
    )]
    UavOrder {
        /// The UAV, 0-based.
        uav: usize,
        /// Its measurement instant `t_p`.
        measure: f64,
        /// Its application instant `t̄_p`.
        apply: f64,
        /// The application instant of the UAV before it (0 for the first).
        prev_apply: f64,
        /// The step length T.
        period: f64,
    },
    /// UAV teams: the measurement noise is not 4 finite half-widths >= 0.
    #[error(
        "UAV measurement noise needs 4 finite half-widths >= 0 (r_x, r_y, v_x, v_y), got {noise:?}"
    )]
    UavNoise {
        /// The half-widths given.
        noise: Vec<f64>,
    },
    /// Algorithm 3.2: the delay is not in `[0, T)`.
    #[error("Algorithm 3.2 needs a delay 0 <= D < T (D = {delay}, T = {period})")]
    Delay {
        /// The delay D given.
        delay: f64,
        /// The step length T.
        period: f64,
    },
    /// Algorithm 4.2: a command late by `late` is outside the step.
    #[error("a command late by {late} is outside the step of {period}")]
    CommandTooLate {
        /// How late the command is, model time after its application instant.
        late: f64,
        /// The step length T.
        period: f64,
    },
    /// Algorithm 4.2: the map `e^{A_c D}` of a subsystem is singular.
    #[error("singular e^{{A_c D}}")]
    SingularTeamDelayMap,
    /// Algorithm 3.2: the map `e^{A_c D}` is singular.
    #[error("e^{{A_c D}} is singular")]
    SingularDelayMap,
}

/// The size limits behind [`MpcError::TooLarge`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SizeLimit {
    /// The dense MPC problem for horizon `horizon` would need `entries` coefficients,
    /// more than `limit`.
    #[error(
        "the MPC problem for horizon N = {horizon} ({variables} variables, about {rows} constraint rows) needs about {entries} dense coefficients ({:.1} GB) to build, more than the {limit} allowed: shorten the horizon",
        *.entries as f64 * 8e-9
    )]
    Problem {
        /// Horizon N.
        horizon: usize,
        /// Decision variables of the problem.
        variables: u128,
        /// Constraint rows, approximately.
        rows: u128,
        /// Dense coefficients the build would hold.
        entries: u128,
        /// The most allowed ([`crate::problem::MAX_BUILD_ENTRIES`]).
        limit: u128,
    },
    /// β (2.36): too many weighted rows for the sign-pattern enumeration.
    #[error("beta (2.36): {rows} weighted rows give too many sign patterns")]
    BetaSignPatterns {
        /// Non-zero rows of the weighted map (more than 16).
        rows: usize,
    },
    /// The X_C polytope: too many weighted rows.
    #[error("X_C polytope: too many weighted rows")]
    XcRows,
    /// W_max by enumeration: `2^bits` vertex combinations.
    #[error("2^{bits} vertex combinations are too many to enumerate")]
    VertexCombinations {
        /// `N·N_w`: one bit per disturbance input and step (more than 20).
        bits: usize,
    },
}

/// The argument errors behind [`MpcError::InvalidInput`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InputError {
    /// Variable-horizon MPC: the constraints Y do not bound input `input`, so no big-M
    /// can be sized from them.
    #[error(
        "variable-horizon MPC sizes its big-M from the input limits, but the constraints Y do not bound input {input} (add rows on u alone)"
    )]
    BigMUnbounded {
        /// The unbounded input, 0-based.
        input: usize,
    },
    /// A planning order that is not a permutation of the subsystems.
    #[error("planning order {order:?} is not a permutation of 0..{subsystems}")]
    PlanningOrder {
        /// The order given.
        order: Vec<usize>,
        /// Number of subsystems.
        subsystems: usize,
    },
    /// A planning-order change at step 0, which is the initial centralized solve.
    #[error(
        "reorder at step 0: a planning-order change applies from step 1 on (step 0 is the initial centralized solve)"
    )]
    ReorderAtStart,
    /// A library loop asked for what only the protocol runs (the runtime's simulator).
    #[error("{what} runs in the protocol's machines: use dmpc_runtime::closed_loop")]
    NotTheProtocol {
        /// The method asked for.
        what: &'static str,
    },
}

/// The structural defects behind [`MpcError::Structure`]. The kinds that were design
/// errors before print their own "invalid design: " prefix.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StructureDefect {
    /// (A, B) is not controllable, which `purpose` requires.
    #[error(
        "(A, B) is not controllable (controllability matrix rank {rank} < {states} states), \
         which {purpose} requires"
    )]
    Uncontrollable {
        /// Rank of the controllability matrix.
        rank: usize,
        /// Number of states Nx.
        states: usize,
        /// What needs controllability.
        purpose: String,
    },
    /// (A, B) is not controllable, so no nilpotent gain exists.
    #[error("(A, B) is not controllable (rank {rank} < {states}), so no nilpotent gain exists")]
    NoNilpotentGain {
        /// Independent controllability columns found.
        rank: usize,
        /// Number of states Nx.
        states: usize,
    },
    /// The controllability basis of the nilpotent-gain construction is singular.
    #[error("controllability basis is singular")]
    SingularControllabilityBasis,
    /// The controllability-form transform of the nilpotent-gain construction is singular.
    #[error("controllability form transform is singular")]
    SingularControllabilityTransform,
    /// No `steps`-step nilpotent policy acting at `act_at` (sorted, deduplicated): the
    /// inputs reach only rank `rank` of `states` (eq. 2.31).
    #[error(
        "no {steps}-step nilpotent policy acting at steps {act_at:?}: the inputs at those steps reach only rank {rank} of {states} states (eq. 2.31)"
    )]
    NilpotentStepsRank {
        /// M: steps to reach the origin.
        steps: usize,
        /// J: the steps the policy acts at (sorted, deduplicated).
        act_at: Vec<usize>,
        /// Rank of `[A^{M−j−1} B]_{j∈J}`.
        rank: usize,
        /// Number of states Nx.
        states: usize,
    },
    /// The nilpotent inputs are not state feedback at `step`.
    #[error(
        "the nilpotent inputs cannot be written as state feedback at step {step}: x({step}) does not determine x(0)"
    )]
    NotStateFeedback {
        /// Step j of the policy, 0-based.
        step: usize,
    },
    /// Pole placement: (A, B) is not controllable.
    #[error("invalid design: (A, B) is not controllable: poles cannot be placed")]
    PolesNotPlaceable,
    /// The finite-memory estimator: (A, F) is not observable from `measurements`
    /// measurements (R has rank `rank` < `states`).
    #[error(
        "invalid design: (A, F) is not observable from N_m = {measurements} measurements (R has rank {rank} < {states}): use more measurements or another F"
    )]
    Unobservable {
        /// N_m: the measurements per estimate.
        measurements: usize,
        /// Rank of R (3.13).
        rank: usize,
        /// Number of states Nx.
        states: usize,
    },
    /// The closed loop A + BK is not stable (no steady-state covariance, 5.14).
    #[error(
        "invalid design: the closed loop A + BK is not stable: no steady-state covariance (5.14)"
    )]
    ClosedLoopUnstable,
    /// The Lyapunov equation (5.14) is singular.
    #[error("invalid design: the Lyapunov equation (5.14) is singular")]
    SingularLyapunov,
    /// The unconstrained problem with x(N+1) = 0 has no unique solution.
    #[error(
        "invalid design: the unconstrained problem with x(N+1) = 0 has no unique solution: is (A, B) controllable in N+1 steps, and Q, R positive definite?"
    )]
    NoUniqueUnconstrained,
}

/// The set errors behind [`MpcError::Set`]: the empty sets and the volume limit have
/// their own kinds, the remaining one-off messages are [`SetError::Other`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SetError {
    /// A fixed-point iteration (admissible, MRCI or MRPI set) emptied `what` after
    /// `iterations` iterations.
    #[error(
        "{what} is empty (after {iterations} iterations): no state can be kept admissible under this disturbance"
    )]
    InvariantEmpty {
        /// The set being computed.
        what: String,
        /// Iterations done when it emptied.
        iterations: usize,
    },
    /// A Pontryagin difference is empty: the subtracted set spreads `spread` along
    /// equality row `row`.
    #[error(
        "Pontryagin difference is empty: the subtracted set spreads {spread:.3e} along equality row {row}"
    )]
    PontryaginEmpty {
        /// Width of the subtracted set along the row.
        spread: f64,
        /// Equality row, 0-based.
        row: usize,
    },
    /// Redundancy removal: zero row `row` reads `0 <= offset` with a negative offset.
    #[error("set is empty: row {row} reads 0 <= {offset}")]
    EmptyRow {
        /// The zero row, 0-based.
        row: usize,
        /// Its (negative) offset.
        offset: f64,
    },
    /// Redundancy removal found no feasible point.
    #[error("set is empty (redundancy removal found no feasible point)")]
    EmptyAfterRedundancy,
    /// Projection: a zero row reads `0 ≤ offset` with a negative offset.
    #[error("the set is empty (a row reads 0 ≤ {offset:.3e})")]
    ProjectionEmptyRow {
        /// The row's (negative) offset.
        offset: f64,
    },
    /// Projection: a zero equality reads `0 = offset` with a nonzero offset.
    #[error("the set is empty (an equality reads 0 = {offset:.3e})")]
    ProjectionEmptyEquality {
        /// The equality's (nonzero) right-hand side.
        offset: f64,
    },
    /// A Minkowski sum of no sets, converted to a polytope.
    #[error("empty Minkowski sum")]
    EmptyMinkowski,
    /// Sampling from an empty polytope.
    #[error("cannot sample from an empty polytope")]
    SampleEmpty,
    /// Drawing vertices of an empty set.
    #[error("cannot draw vertices of an empty set")]
    VerticesOfEmpty,
    /// The exact volume is computed up to `limit` dimensions only (the two runs of
    /// spaces are part of the message as it has always been printed).
    #[error(
        "volume in {dim} dimensions: the exact facet recursion used here grows like n!·rows^n                  (7 dimensions took 38 s), so it is computed up to {limit} dimensions;                  axis-aligned boxes in any dimension"
    )]
    VolumeDimension {
        /// Dimension of the set.
        dim: usize,
        /// The most dimensions computed exactly.
        limit: usize,
    },
    /// A one-off set error that no caller or test tells apart (unbounded sets, bad box
    /// or ball data, vertex-count limits, unsupported operations).
    #[error("{0}")]
    Other(String),
}

impl SetError {
    /// Whether this error reports an empty set.
    pub fn is_empty_set(&self) -> bool {
        matches!(
            self,
            SetError::InvariantEmpty { .. }
                | SetError::PontryaginEmpty { .. }
                | SetError::EmptyRow { .. }
                | SetError::EmptyAfterRedundancy
                | SetError::ProjectionEmptyRow { .. }
                | SetError::ProjectionEmptyEquality { .. }
                | SetError::EmptyMinkowski
                | SetError::SampleEmpty
                | SetError::VerticesOfEmpty
        )
    }
}

/// Shorthand result type.
pub type Result<T> = std::result::Result<T, MpcError>;

pub(crate) fn dim_err(
    what: impl Into<String>,
    expected: impl ToString,
    found: impl ToString,
) -> MpcError {
    MpcError::Dimension {
        what: what.into(),
        expected: expected.to_string(),
        found: found.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The variants promoted from `Design(String)` say what the text said, byte for byte.
    #[test]
    fn promoted_variants_keep_their_messages() {
        let cases = [
            (
                MpcError::StepNotBegun {
                    vehicle: Some("UAV"),
                    step: 3,
                },
                "invalid design: UAV plant: step 3 has not begun",
            ),
            (
                MpcError::StepNotBegun {
                    vehicle: None,
                    step: 0,
                },
                "invalid design: plant: step 0 has not begun",
            ),
            (
                MpcError::PlanMissing {
                    subsystem: 2,
                    missing: 4,
                },
                "invalid design: subproblem 2: the plan of subsystem 4 is missing",
            ),
            (
                MpcError::NoPreviousPlan(1),
                "invalid design: subproblem 1: no previous plan to fall back on",
            ),
        ];
        for (e, text) in cases {
            assert_eq!(e.to_string(), text);
        }
    }
}
