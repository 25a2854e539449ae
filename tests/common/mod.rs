//! Shared fixtures for the integration tests: the models and a seeded sampler.
//!
//! Each test binary compiles this module separately and uses only part of it, hence the
//! `#[allow(dead_code)]` on every item. The crate's `unreachable_pub` lint (Cargo.toml) also
//! applies to test targets; these items are `pub` for the test files that `mod common;` them.
#![allow(unreachable_pub)]

use std::path::PathBuf;

use setik::config::SplitMix64;
use setik::Model;

/// The repository root (`CARGO_MANIFEST_DIR`).
#[allow(dead_code)]
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The project's Jaco² model, `urdf/j2s7s300.urdf`, from `j2s7s300_link_base` to
/// `j2s7s300_end_effector`.
#[allow(dead_code)]
pub fn jaco2() -> Model {
    Model::from_urdf_file(
        &repo().join("urdf/j2s7s300.urdf"),
        "j2s7s300_link_base",
        "j2s7s300_end_effector",
    )
    .expect("urdf/j2s7s300.urdf loads")
}

/// Path of Kinova's own description (the test oracle), outside the crate.
#[allow(dead_code)]
pub fn kinova_reference_path() -> PathBuf {
    repo().join("../shared/reference/j2s7s300_kinova_reference.urdf")
}

/// Kinova's reference URDF loaded by the project's own parser, chain `base -> tip`.
#[allow(dead_code)]
pub fn kinova_reference(base: &str, tip: &str) -> Model {
    Model::from_urdf_file(&kinova_reference_path(), base, tip)
        .unwrap_or_else(|e| panic!("the Kinova reference URDF loads ({base} -> {tip}): {e}"))
}

/// The planar 3R arm, `urdf/planar_3r.urdf`: links 1.0, 0.8, 0.5 m along x, all axes +z,
/// chain `base -> tip`.
#[allow(dead_code)]
pub fn planar3r() -> Model {
    Model::from_urdf_file(&repo().join("urdf/planar_3r.urdf"), "base", "tip")
        .expect("urdf/planar_3r.urdf loads")
}

/// Link lengths of [`planar3r`] [m].
#[allow(dead_code)]
pub const PLANAR3R_LINKS: [f64; 3] = [1.0, 0.8, 0.5];

/// A seeded random configuration: uniform within each joint's position limits, and in [-π, π]
/// for a joint without finite limits (continuous joints).
#[allow(dead_code)]
pub fn random_q(model: &Model, rng: &mut SplitMix64) -> Vec<f64> {
    model
        .joints
        .iter()
        .map(|j| {
            let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() {
                (j.lower, j.upper)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            lo + (hi - lo) * rng.next_f64()
        })
        .collect()
}
