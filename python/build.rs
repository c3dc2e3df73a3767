//! Empty: it exists so that `[build-dependencies]` in Cargo.toml can give the host crates
//! (proc macros, build scripts) the features the workspace build gives them, so that the
//! wheel reuses that build (see the comment there).
fn main() {}
