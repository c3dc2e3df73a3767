//! Chapter 5's point: prediction instead of simulation. A 21 × 21 (W_a, W_p) grid by
//! Algorithm 5.2 (including building the predictor) against one simulated grid point
//! (robust MPC, 1000 steps) — the full simulated grid costs the number of robust,
//! feasible points times that (`dmpc study --simulate` reports the measured total).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mpc::performance::{simulated_rms, PredictionSpec, Predictor};
use mpc::sets::HPolytope;
use nalgebra::{DMatrix, DVector};

fn spec() -> PredictionSpec {
    PredictionSpec {
        a: DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
        b: DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
        c: DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        d: DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 0.5]),
        e: DMatrix::from_diagonal(&DVector::from_vec(vec![0.5, 1.0])),
        f: DMatrix::zeros(1, 2),
        g: DMatrix::identity(1, 1),
        constraints: HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        q: DMatrix::identity(2, 2),
        r: DMatrix::from_element(1, 1, 100.0),
        horizon: 6,
        power: 4.0,
        sigma: 3.0,
        estimation: None,
    }
}

fn bench(c: &mut Criterion) {
    let s = spec();
    c.bench_function("predict_grid_21x21", |b| {
        b.iter(|| {
            let p = Predictor::new(&s).unwrap();
            let mut total = 0.0;
            for i in 0..21 {
                for j in 0..21 {
                    let r = p.predict(0.025 * i as f64, 0.025 * j as f64);
                    if r.rms.is_finite() {
                        total += r.rms;
                    }
                }
            }
            black_box(total)
        })
    });
    let mut g = c.benchmark_group("simulate");
    g.sample_size(10);
    g.bench_function("point_1000_steps", |b| {
        b.iter(|| black_box(simulated_rms(&s, 0.3, 0.4, 1000, 50, 7).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
