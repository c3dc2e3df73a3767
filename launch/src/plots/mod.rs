//! SVG figures: the run folder's plots ([`write_run`]) and what the CLI's figures share
//! with them (font sizes, tick labels, the path figure of a planar team).

mod paths;
mod run;

pub use mpc::team_kind::PlanarPaths;
pub use paths::{draw_paths, PATHS_LEGEND_MAX};
pub use run::write_run;

/// Font sizes of the single-system figure: it is 1680 px wide, so text must read when
/// it is viewed at 1000 px.
pub const CAPTION: u32 = 26;
pub const LABELS: u32 = 17;
pub const AXIS_DESC: u32 = 20;

/// A tick label without a trailing ".0" (whole steps, round positions).
pub fn tick(v: &f64) -> String {
    if *v == 0.0 {
        return "0".into();
    }
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        // a tick a rounding step away from zero
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}
