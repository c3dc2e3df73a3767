//! One warm-started step of robust variable-horizon MPC (Algorithm 2.2) on the shipped
//! scenarios: `rendezvous.toml` (Section 2.7.1, 21 binaries) and `uav-obstacles.toml`
//! (Section 2.7.2, 181 binaries). The step after the first: HiGHS starts from the
//! candidate (2.52). Also the first (cold) solve.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use dmpc_scenario::vh_scenario;
use mpc::variable_horizon::{VhController, VhDesign};
use std::path::Path;

fn load(name: &str) -> (vh_scenario::VhLoaded, VhDesign) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(name);
    let text = std::fs::read_to_string(&path).expect("scenario");
    let loaded = vh_scenario::parse(&text, &path).expect("parses");
    let design = VhDesign::new(&loaded.spec).expect("designs");
    (loaded, design)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("variable_horizon");
    g.sample_size(20);
    for name in ["rendezvous.toml", "uav-obstacles.toml"] {
        let (loaded, design) = load(name);
        let mut ctl = VhController::new(design.clone(), loaded.first);
        let first = ctl.step(&loaded.x0).expect("feasible start");
        // the state after one step with no disturbance
        let sys = &design.spec.system;
        let x1 = &sys.a * &loaded.x0 + &sys.b * &first.plan.u[0];
        g.bench_function(format!("{name}/warm_step"), |b| {
            b.iter_batched(
                || {
                    let mut c = VhController::with_first(
                        design.clone(),
                        loaded.settings,
                        loaded.x0.clone(),
                        first.clone(),
                    );
                    c.step(&loaded.x0).expect("the shared first step");
                    c
                },
                |mut c| c.step(&x1).expect("feasible"),
                BatchSize::SmallInput,
            )
        });
        g.bench_function(format!("{name}/first_solve"), |b| {
            b.iter(|| {
                VhController::new(design.clone(), loaded.first)
                    .step(&loaded.x0)
                    .expect("feasible")
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
