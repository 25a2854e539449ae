//! Criterion bench of `setik simulate`'s loop: the Jaco² default hierarchy at 1 kHz following
//! the case-1 square stretched to a 60 s trajectory (solver, trajectory, integrator, recording).
//! Goal: ≥ 100× faster than real time, i.e. under 0.6 s per run.
//!
//! `cargo bench --bench simulate`

use criterion::{criterion_group, criterion_main, Criterion};
use setik::config::waypoints::WaypointFile;
use setik::simulation::{simulate, SimOptions};

fn bench(c: &mut Criterion) {
    let mut cfg = setik::config::load_default().unwrap();
    cfg.timing.rate_hz = 1000.0;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let w = WaypointFile::load(&dir.join("case1_square.yaml")).unwrap();
    let options = SimOptions {
        duration_s: Some(60.0),
        ..Default::default()
    };
    let mut group = c.benchmark_group("simulate");
    group.sample_size(10);
    group.bench_function("jaco2_default_1khz_60s", |b| {
        b.iter(|| {
            let r = simulate(&cfg, &w, options, |_| {}).unwrap();
            assert_eq!(r.summary.steps, 60_001);
            r
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
