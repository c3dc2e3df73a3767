//! The scenarios shipped in deploy/scenarios, for the tests that check every one (this
//! crate's and the runtime's closed loops, which include this file).

use mpc::solver::{SolverKind, SolverSettings};
use std::path::{Path, PathBuf};

/// Every shipped scenario file with its text, in name order.
pub fn shipped() -> Vec<(PathBuf, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p, text)
        })
        .collect()
}

/// Clarabel at its tight accuracy (the reference), the other solvers at their defaults.
pub fn settings(kind: SolverKind) -> SolverSettings {
    match kind {
        SolverKind::Clarabel => SolverSettings {
            kind,
            ..SolverSettings::offline()
        },
        _ => SolverSettings {
            kind,
            ..SolverSettings::default()
        },
    }
}
