//! The MILPs we give HiGHS raise no warning. HiGHS warns (through the `log` facade the
//! `highs` crate uses) when a model has matrix entries below 1e-9, which it drops: the
//! UAV polygons' `cos(π/2) = 6e-17` did that on every subproblem, and the agents' logs
//! were flooded with `HiGHS emitted a warning: Highs_passMip`.

use crate::simulate_uav_team;
use mpc::milp::MilpSettings;
use mpc::sets::SampleMode;
use mpc::uav_team::{UavMethod, UavRunSettings};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::common;

static WARNINGS: AtomicUsize = AtomicUsize::new(0);
static FIRST: Mutex<String> = Mutex::new(String::new());

struct Capture;
static CAPTURE: Capture = Capture;

impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }
    fn log(&self, record: &log::Record) {
        if record.level() <= log::Level::Warn {
            WARNINGS.fetch_add(1, Ordering::SeqCst);
            let mut f = FIRST.lock().unwrap();
            if f.is_empty() {
                *f = record.args().to_string();
            }
        }
    }
    fn flush(&self) {}
}

#[test]
fn uav_team_milps_raise_no_highs_warning() {
    log::set_logger(&CAPTURE).unwrap();
    log::set_max_level(log::LevelFilter::Trace);
    let d = common::uav_team(3, 2, 0.6);
    let first = MilpSettings {
        first_feasible: true,
        ..MilpSettings::default()
    };
    let run = simulate_uav_team(
        &d,
        UavMethod::Decentralized,
        &UavRunSettings {
            max_steps: 6,
            mode: SampleMode::Uniform,
            seed: 1,
            first,
            settings: MilpSettings::default(),
            goal_changes: &[],
        },
    )
    .unwrap();
    assert!(run.infeasible_at.is_none());
    assert!(run.solve_times.iter().flatten().count() >= 6);
    assert_eq!(
        WARNINGS.load(Ordering::SeqCst),
        0,
        "HiGHS warned: {}",
        FIRST.lock().unwrap()
    );
}
