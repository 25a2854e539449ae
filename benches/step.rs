//! Criterion bench of `Solver::step` on the embedded Jaco² default hierarchy (FK, every task
//! value and Jacobian including the analytic manipulability gradient, the mode search, the
//! composition and the saturation), in the two situations of the performance goal:
//! no set-based task in its activation band, and three in their band. Also the planar 3R.
//!
//! `cargo bench --bench step`; `setik bench` gives the same figures as percentiles, with the
//! allocation count.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use setik::{Solver, Target};

const HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

fn solver() -> Solver {
    setik::config::load_default().unwrap().solver().unwrap()
}

fn bench_case(c: &mut Criterion, name: &str, q: [f64; 7]) {
    let mut s = solver();
    let mut out = s.output();
    s.step(&q, &mut out).unwrap();
    let pose = s.level_index("ee_pose").unwrap();
    let target = Isometry3::from_parts(
        Translation3::from(out.tip.translation.vector + Vector3::new(0.03, -0.02, 0.01)),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1, 0.05)) * out.tip.rotation,
    );
    s.set_target(pose, Target::Pose(target), &[0.0; 6]).unwrap();
    s.step(&q, &mut out).unwrap();
    let in_band = out.in_band_count;
    // Free: nothing in band; else at least the three joints put there (with them, the hand
    // comes within the self-collision and manipulability bands too: 5 in all).
    if name.ends_with("free") {
        assert_eq!(in_band, 0, "{name}");
    } else {
        assert!(in_band >= 3, "{name}: {in_band} in band");
    }
    c.bench_function(&format!("{name} ({in_band} in band)"), |b| {
        b.iter_batched_ref(
            || (),
            |_| {
                s.reset();
                s.step(std::hint::black_box(&q), &mut out).unwrap();
            },
            BatchSize::SmallInput,
        )
    });
}

fn steps(c: &mut Criterion) {
    bench_case(c, "jaco2_default/free", HOME);
    // Joints 2, 4, 6 between their activation and safety thresholds (config/jaco2_default.yaml:
    // σ_s = limit ∓ 0.05, σ_a = σ_s ∓ 0.03).
    let mut q = HOME;
    q[1] = 0.885;
    q[3] = 5.695;
    q[5] = 1.20;
    bench_case(c, "jaco2_default/joints_in_band", q);
}

criterion_group!(benches, steps);
criterion_main!(benches);
