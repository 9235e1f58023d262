//! The integration tests, one module a file, built as one test binary (`autotests = false` in
//! Cargo.toml): `cargo test --test all` runs them all, `cargo test --test all hill::` one file.

mod common;

mod base;
mod cli;
mod crank_angle;
mod crank_angle_hb;
mod families;
mod fold_curve;
mod friction;
mod hb;
mod hb_switch;
mod hill;
mod identify;
mod model_properties;
mod network;
mod optimise;
mod rig;
mod robustness;
mod shooting;
mod study_fuzz;
mod subharmonic;
mod sweep;
mod switch;
