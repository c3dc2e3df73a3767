//! Linear systems (eq. 2.1, 2.3): discretisation, standard models and structural checks.

use crate::error::{dim_err, MpcError, Result, StructureDefect};
use crate::linalg::{mat_pow, rank};
use nalgebra::{DMatrix, DVector};

/// Discrete-time linear system `x(k+1) = A x(k) + B u(k) + w(k)`, `y = C x + D u`
/// (eqs. 2.1, 2.3). The disturbance `w` enters the state directly; a disturbance
/// input matrix `E` is expressed through the disturbance set (`W = E·G`).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSystem {
    /// State matrix A, `Nx × Nx`.
    pub a: DMatrix<f64>,
    /// Input matrix B, `Nx × Nu`.
    pub b: DMatrix<f64>,
    /// Output matrix C, `Ny × Nx`.
    pub c: DMatrix<f64>,
    /// Feedthrough matrix D, `Ny × Nu`.
    pub d: DMatrix<f64>,
}

impl LinearSystem {
    /// Builds the system after checking that all dimensions agree.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>, d: DMatrix<f64>) -> Result<Self> {
        let nx = a.nrows();
        if a.ncols() != nx {
            return Err(dim_err(
                "A (must be square)",
                format!("{nx}x{nx}"),
                format!("{}x{}", a.nrows(), a.ncols()),
            ));
        }
        if nx == 0 {
            return Err(dim_err("A", "at least one state", "0x0"));
        }
        if b.nrows() != nx {
            return Err(dim_err("B rows (= rows of A)", nx, b.nrows()));
        }
        if c.ncols() != nx {
            return Err(dim_err("C columns (= rows of A)", nx, c.ncols()));
        }
        if d.nrows() != c.nrows() {
            return Err(dim_err("D rows (= rows of C)", c.nrows(), d.nrows()));
        }
        if d.ncols() != b.ncols() {
            return Err(dim_err("D columns (= columns of B)", b.ncols(), d.ncols()));
        }
        for (name, m) in [("A", &a), ("B", &b), ("C", &c), ("D", &d)] {
            if m.iter().any(|v| !v.is_finite()) {
                return Err(MpcError::Design(format!(
                    "{name} contains a non-finite entry"
                )));
            }
        }
        Ok(Self { a, b, c, d })
    }

    /// Number of states `Nx`.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }
    /// Number of inputs `Nu`.
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }
    /// Number of constrained outputs `Ny`.
    pub fn ny(&self) -> usize {
        self.c.nrows()
    }

    /// Nominal successor `A x + B u` (eq. 2.7a).
    pub fn step(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        &self.a * x + &self.b * u
    }

    /// Output `C x + D u` (eq. 2.3).
    pub fn output(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        &self.c * x + &self.d * u
    }

    /// True when (A, B) is controllable (rank of the controllability matrix is `nx`).
    pub fn is_controllable(&self) -> bool {
        rank(&controllability_matrix(&self.a, &self.b)) == self.nx()
    }

    /// True when (A, C) is observable.
    pub fn is_observable(&self) -> bool {
        rank(&controllability_matrix(
            &self.a.transpose(),
            &self.c.transpose(),
        )) == self.nx()
    }

    /// Error unless (A, B) is controllable; `purpose` says why it is needed.
    pub fn require_controllable(&self, purpose: &str) -> Result<()> {
        let r = rank(&controllability_matrix(&self.a, &self.b));
        if r != self.nx() {
            return Err(MpcError::Structure(StructureDefect::Uncontrollable {
                rank: r,
                states: self.nx(),
                purpose: purpose.to_string(),
            }));
        }
        Ok(())
    }
}

/// `[B, AB, ..., A^{n-1}B]`.
pub fn controllability_matrix(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let m = b.ncols();
    let mut out = DMatrix::zeros(n, n * m);
    let mut blk = b.clone();
    for k in 0..n {
        out.view_mut((0, k * m), (n, m)).copy_from(&blk);
        blk = a * &blk;
    }
    out
}

/// `e^{Ac τ}` and `Γ(τ) = ∫_0^τ e^{Ac s} ds · Bc`, both from one matrix exponential of
/// the augmented matrix `[[Ac, Bc], [0, 0]] τ`. These are the zero-order-hold terms of
/// eq. (3.23) (τ = T) and the delay-prediction terms of eq. (3.26) (τ = D).
pub fn zoh_terms(
    ac: &DMatrix<f64>,
    bc: &DMatrix<f64>,
    tau: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let n = ac.nrows();
    if ac.ncols() != n {
        return Err(dim_err(
            "continuous A (must be square)",
            format!("{n}x{n}"),
            format!("{}x{}", ac.nrows(), ac.ncols()),
        ));
    }
    if bc.nrows() != n {
        return Err(dim_err("continuous B rows", n, bc.nrows()));
    }
    if !tau.is_finite() || tau < 0.0 {
        return Err(MpcError::OutOfRange {
            what: "time interval".into(),
            requirement: "finite and >= 0",
            value: tau,
        });
    }
    let m = bc.ncols();
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(ac * tau));
    aug.view_mut((0, n), (n, m)).copy_from(&(bc * tau));
    let e = aug.exp();
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// A continuous-time model `ẋ = A_c x + B_c u` sampled with zero-order hold at `dt`,
/// which lets a realtime plant apply a late command part-way through a step.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousModel {
    /// Continuous state matrix `A_c`, `Nx × Nx`.
    pub ac: DMatrix<f64>,
    /// Continuous input matrix `B_c`, `Nx × Nu`.
    pub bc: DMatrix<f64>,
    /// Sampling period T of the discrete model (`A = e^{A_c T}`), in the model's time unit.
    pub dt: f64,
}

/// Exact propagation of `ẋ = A_c x + B_c u` over consecutive segments `(duration, u)`,
/// each input held constant (zero-order hold): `x ← e^{A_c τ} x + ∫₀^τ e^{A_c s} ds B_c u`.
/// This is how a command that arrives part-way through a step acts on the true plant.
pub fn propagate_piecewise(
    ac: &DMatrix<f64>,
    bc: &DMatrix<f64>,
    x: &DVector<f64>,
    segments: &[(f64, &DVector<f64>)],
) -> Result<DVector<f64>> {
    let mut x = x.clone();
    for &(tau, u) in segments {
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(MpcError::OutOfRange {
                what: "segment length".into(),
                requirement: "finite and >= 0",
                value: tau,
            });
        }
        if tau == 0.0 {
            continue;
        }
        let (phi, gamma) = zoh_terms(ac, bc, tau)?;
        x = &phi * &x + &gamma * u;
    }
    Ok(x)
}

/// Zero-order-hold discretisation (eq. 3.23) with period `dt > 0`: returns
/// `A = e^{A_c T}`, `B = ∫_0^T e^{A_c s} ds B_c`.
pub fn discretize_zoh(
    ac: &DMatrix<f64>,
    bc: &DMatrix<f64>,
    dt: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    if dt <= 0.0 {
        return Err(MpcError::OutOfRange {
            what: "time step".into(),
            requirement: "> 0",
            value: dt,
        });
    }
    zoh_terms(ac, bc, dt)
}

/// Impulsive-input discretisation (eq. 2.45): the input is a velocity change applied at
/// the start of the step, `A = e^{Ac Δt}`, `B = e^{Ac Δt} [0; I]`. `ac` must have the
/// second-order form (positions then velocities, `nx` even); `u` has `nx/2` entries.
pub fn discretize_impulsive(ac: &DMatrix<f64>, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let n = ac.nrows();
    if ac.ncols() != n || !n.is_multiple_of(2) || n == 0 {
        return Err(dim_err(
            "continuous A for impulsive input (square, even order: positions then velocities)",
            "2m x 2m",
            format!("{}x{}", ac.nrows(), ac.ncols()),
        ));
    }
    if dt <= 0.0 {
        return Err(MpcError::OutOfRange {
            what: "time step".into(),
            requirement: "> 0",
            value: dt,
        });
    }
    let a = (ac * dt).exp();
    let mut sel = DMatrix::zeros(n, n / 2);
    for i in 0..n / 2 {
        sel[(n / 2 + i, i)] = 1.0;
    }
    let b = &a * sel;
    Ok((a, b))
}

/// Discrete double integrator with force input held over the step:
/// `A = [[1, dt], [0, 1]]`, `B = [[dt²/2], [dt]]` (Section 2.5.1 uses dt = 1).
pub fn double_integrator(dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.5 * dt * dt, dt]),
    )
}

/// Hill's (Clohessy–Wiltshire) equations, eq. (2.44): state (radial, in-track,
/// out-of-plane displacement, then the three velocities) for a circular reference
/// orbit of angular rate `omega`.
pub fn hill_equations(omega: f64) -> DMatrix<f64> {
    let w2 = omega * omega;
    let mut ac = DMatrix::zeros(6, 6);
    ac[(0, 3)] = 1.0;
    ac[(1, 4)] = 1.0;
    ac[(2, 5)] = 1.0;
    ac[(3, 0)] = 3.0 * w2;
    ac[(3, 4)] = 2.0 * omega;
    ac[(4, 3)] = -2.0 * omega;
    ac[(5, 2)] = -w2;
    ac
}

/// Hill's equations discretised with impulsive ΔV inputs (eqs. 2.44–2.45) for an orbit of
/// the given period and time step (same time unit for both).
pub fn hill_impulsive(orbit_period: f64, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    if !(orbit_period.is_finite() && orbit_period > 0.0) {
        return Err(MpcError::OutOfRange {
            what: "orbit period".into(),
            requirement: "> 0",
            value: orbit_period,
        });
    }
    discretize_impulsive(
        &hill_equations(2.0 * std::f64::consts::PI / orbit_period),
        dt,
    )
}

/// The in-plane part of [`hill_impulsive`] (radial, in-track, their velocities; ΔV in
/// radial and in-track): the out-of-plane motion is decoupled (eq. 2.44).
pub fn hill_in_plane_impulsive(orbit_period: f64, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    if !(orbit_period.is_finite() && orbit_period > 0.0) {
        return Err(MpcError::OutOfRange {
            what: "orbit period".into(),
            requirement: "> 0",
            value: orbit_period,
        });
    }
    let full = hill_equations(2.0 * std::f64::consts::PI / orbit_period);
    let keep = [0usize, 1, 3, 4];
    let ac = DMatrix::from_fn(4, 4, |r, c| full[(keep[r], keep[c])]);
    discretize_impulsive(&ac, dt)
}

/// Observability helper for later chapters: `[C; CA; ...; CA^{n-1}]`.
pub fn observability_matrix(a: &DMatrix<f64>, c: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let p = c.nrows();
    let mut out = DMatrix::zeros(n * p, n);
    for k in 0..n {
        out.view_mut((k * p, 0), (p, n))
            .copy_from(&(c * mat_pow(a, k)));
    }
    out
}

#[cfg(test)]
mod tests {

    /// Splitting a step into held segments: one segment is the ZOH step; a late command
    /// (previous input for 0.4 of the step) is exact against the double integrator's
    /// closed form.
    #[test]
    fn piecewise_propagation_matches_zoh() {
        let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let bc = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let (a, b) = double_integrator(1.0);
        let x = DVector::from_vec(vec![0.3, -0.2]);
        let (u0, u1) = (DVector::from_vec(vec![0.5]), DVector::from_vec(vec![-1.0]));
        let one = propagate_piecewise(&ac, &bc, &x, &[(1.0, &u1)]).unwrap();
        assert!((one - (&a * &x + &b * &u1)).amax() < 1e-12);
        let two = propagate_piecewise(&ac, &bc, &x, &[(0.4, &u0), (0.6, &u1)]).unwrap();
        // v(1) = v + 0.4 u0 + 0.6 u1; p(1) = p + v + 0.4²/2 u0 + 0.4·0.6 u0 + 0.6²/2 u1
        let v = -0.2 + 0.4 * 0.5 - 0.6;
        let p = 0.3 - 0.2 + 0.08 * 0.5 + 0.24 * 0.5 - 0.18;
        assert!((two[0] - p).abs() < 1e-12 && (two[1] - v).abs() < 1e-12);
        assert!(propagate_piecewise(&ac, &bc, &x, &[(-1.0, &u0)]).is_err());
    }
    use super::*;

    #[test]
    fn zoh_of_double_integrator_matches_closed_form() {
        let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let bc = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let (a, b) = discretize_zoh(&ac, &bc, 1.0).unwrap();
        let (a2, b2) = double_integrator(1.0);
        assert!((a - a2).abs().max() < 1e-12);
        assert!((b - b2).abs().max() < 1e-12);
    }

    #[test]
    fn delay_terms_integrate_the_input_over_tau() {
        // (3.26): ∫_0^D e^{Ac s} ds Bc for the double integrator is [D²/2; D]
        let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let bc = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let (e, g) = zoh_terms(&ac, &bc, 0.8).unwrap();
        assert!(
            (e[(0, 1)] - 0.8).abs() < 1e-14
                && (g[(0, 0)] - 0.32).abs() < 1e-14
                && (g[(1, 0)] - 0.8).abs() < 1e-14
        );
        assert!(zoh_terms(&ac, &bc, -1.0).is_err());
        assert!(zoh_terms(&ac, &DMatrix::zeros(3, 1), 1.0).is_err());
    }

    #[test]
    fn hill_in_plane_motion_is_periodic_without_drift() {
        // A passive aperture: x1 = a cos, x2 = -2a sin, x4 = -a w sin, x5 = -2 a w cos.
        let period = 90.0;
        let (a, _) = hill_impulsive(period, 1.0).unwrap();
        let w = 2.0 * std::f64::consts::PI / period;
        let x = DVector::from_vec(vec![1.0, 0.0, 0.5, 0.0, -2.0 * w, 0.0]);
        let x90 = mat_pow(&a, 90) * &x;
        assert!((x90 - &x).abs().max() < 1e-9);
        // A radial offset without the matching velocity drifts in-track.
        let y = DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((mat_pow(&a, 90) * &y - &y).abs().max() > 1.0);
    }

    #[test]
    fn impulsive_b_is_propagated_velocity_kick() {
        let (a, b) = hill_impulsive(90.0, 1.0).unwrap();
        assert_eq!(b.shape(), (6, 3));
        assert!((b.column(0) - a.column(3)).abs().max() < 1e-15);
    }

    #[test]
    fn controllability_and_observability() {
        let (a, b) = double_integrator(1.0);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let s = LinearSystem::new(a.clone(), b, c, DMatrix::zeros(1, 1)).unwrap();
        assert!(s.is_controllable());
        assert!(s.is_observable());
        let s2 = LinearSystem::new(
            a,
            DMatrix::from_row_slice(2, 1, &[1.0, 0.0]),
            DMatrix::from_row_slice(1, 2, &[0.0, 1.0]),
            DMatrix::zeros(1, 1),
        )
        .unwrap();
        assert!(!s2.is_controllable());
        assert!(!s2.is_observable());
        assert!(s2.require_controllable("a nilpotent policy").is_err());
    }

    #[test]
    fn dimension_mismatch_is_an_error() {
        let e = LinearSystem::new(
            DMatrix::identity(2, 2),
            DMatrix::zeros(3, 1),
            DMatrix::identity(2, 2),
            DMatrix::zeros(2, 1),
        );
        assert!(matches!(e, Err(MpcError::Dimension { .. })));
    }
}
