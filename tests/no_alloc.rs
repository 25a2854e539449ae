//! `Solver::step` allocates nothing after construction (dm_robotics'
//! `DoesNotAllocateMemoryAfterConstruction`): its own test binary with a counting global
//! allocator, switched on per thread so that the test harness's own allocations do not count.
// A global allocator must implement the `unsafe` trait `GlobalAlloc`; it only forwards to `System`.
#![allow(unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::PI;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use setik::config::SplitMix64;
use setik::set_based::{Side, Thresholds};
use setik::task::{Gradient, ManipulabilityRows};
use setik::{
    Composition, Hierarchy, Level, Model, Role, Solver, SolverParams, StepError, Target, Task,
};

struct CountingAllocator;

thread_local! {
    /// Count allocations made by this thread (only while a measurement runs).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    /// Allocations (alloc, alloc_zeroed, realloc) counted on this thread.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the thread-locals may already be gone while a thread shuts down.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is a
// const-initialized thread-local `Cell`, which never allocates.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Run `f` and return how many allocations this thread made meanwhile.
fn allocations_during<R>(f: impl FnOnce() -> R) -> (u64, R) {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (ALLOCATIONS.with(|n| n.get()), r)
}

const CANDLE: [f64; 7] = [0.0, PI, 0.0, PI, 0.0, PI, 0.0];
const HOME: [f64; 7] = setik::simulation::JACO2_HOME;

/// The counter itself works (else every "0 allocations" below would be vacuous).
#[test]
fn counter_counts() {
    let (n, v) = allocations_during(|| vec![1.0f64; 100]);
    assert_eq!(v.len(), 100);
    assert!(n >= 1, "a Vec allocation was not counted");
}

/// Inputs for one step, all prepared before counting.
struct Input {
    q: Vec<f64>,
    /// A new pose target for the pose level before this step.
    target: Option<Isometry3<f64>>,
    hold_current: bool,
}

/// Home, random configurations (some with the limited joints in their activation band), the
/// candle (singular: manipulability 0), and joints at and beyond their limits.
fn inputs(model: &Model, n: usize, seed: u64) -> Vec<Input> {
    let mut rng = SplitMix64(seed);
    let mut data = model.data();
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let q: Vec<f64> = match i % 10 {
            0 => CANDLE.to_vec(),
            1 => HOME.to_vec(),
            2 => model
                .joints
                .iter()
                .zip(HOME)
                .map(|(j, h)| {
                    if j.lower.is_finite() {
                        j.lower + 0.06 * rng.next_f64()
                    } else {
                        h
                    }
                })
                .collect(),
            3 => model
                .joints
                .iter()
                .zip(HOME)
                .map(|(j, h)| {
                    if j.upper.is_finite() {
                        j.upper + 0.1 * (rng.next_f64() - 0.5)
                    } else {
                        h
                    }
                })
                .collect(),
            _ => model
                .joints
                .iter()
                .map(|j| {
                    let (lo, hi) = if j.lower.is_finite() {
                        (j.lower, j.upper)
                    } else {
                        (-PI, PI)
                    };
                    lo + (hi - lo) * rng.next_f64()
                })
                .collect(),
        };
        setik::model::forward_kinematics(model, &mut data, &q);
        let target = (i % 3 == 0).then(|| {
            let d = Vector3::new(
                rng.next_f64() - 0.5,
                rng.next_f64() - 0.5,
                rng.next_f64() - 0.5,
            );
            Isometry3::from_parts(
                Translation3::from(data.tip.translation.vector + 0.2 * d),
                UnitQuaternion::from_scaled_axis(0.5 * d) * data.tip.rotation,
            )
        });
        out.push(Input {
            q,
            target,
            hold_current: i % 97 == 5,
        });
    }
    out
}

/// `Solver::new`, one step, then 1000 steps over `inputs` (with new targets through
/// `set_target`, `hold_current`, `reset`) must allocate 0 times.
fn assert_steps_do_not_allocate(name: &str, mut solver: Solver, pose_level: usize) {
    let model = solver.model().clone();
    let ins = inputs(&model, 1000, 0xa110c);
    let mut out = solver.output();
    solver.step(&HOME, &mut out).expect("first step");
    let mut in_band_steps = 0usize;
    let mut max_in_band = 0usize;
    let (n, results) = allocations_during(|| {
        let mut ok = 0usize;
        for (i, input) in ins.iter().enumerate() {
            if let Some(t) = input.target {
                solver
                    .set_target(pose_level, Target::Pose(t), &[0.0; 6])
                    .expect("valid target");
            }
            if input.hold_current {
                solver.hold_current();
            }
            if i % 250 == 249 {
                solver.reset();
            }
            if solver.step(&input.q, &mut out).is_ok() {
                ok += 1;
            }
            in_band_steps += usize::from(out.in_band_count > 0);
            max_in_band = max_in_band.max(out.in_band_count);
        }
        ok
    });
    assert_eq!(n, 0, "{name}: {n} allocations in 1000 steps");
    assert_eq!(results, 1000, "{name}: some steps failed");
    assert!(in_band_steps >= 100 && max_in_band >= 2, "{name}: set-based tasks were rarely in band ({in_band_steps} steps, at most {max_in_band})");
}

#[test]
fn default_hierarchy_steps_do_not_allocate() {
    for composition in [Composition::Nsb, Composition::Recursive] {
        let cfg = setik::config::load_default().expect("default config");
        let mut params = cfg.params.clone();
        params.composition = composition;
        let solver = Solver::new(cfg.model.clone(), cfg.hierarchy.clone(), params).unwrap();
        let pose = solver.level_index("ee_pose").unwrap();
        assert_steps_do_not_allocate(&format!("default, {composition:?}"), solver, pose);
    }
}

/// The obstacle configuration with live obstacles: steps, and swapping a new live set in through
/// the controller (what the node's control loop does with a set prepared off its thread), do not
/// allocate; the old set comes back to be dropped elsewhere.
#[test]
fn obstacle_steps_and_a_live_obstacle_swap_do_not_allocate() {
    use setik::collision::{Capsule, Cuboid, Obstacle, ObstacleTable, Update};
    let cfg = setik::config::load_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/jaco2_table_obstacles.yaml"
    )))
    .expect("the obstacle configuration");
    let solver = cfg.solver().unwrap();
    let pose = solver.level_index("ee_pose").unwrap();
    assert_steps_do_not_allocate("table_obstacles", solver, pose);

    // The live sets, prepared as the node's ~/obstacles subscription prepares them.
    let mut table = ObstacleTable::new(cfg.collision.max_obstacles);
    let put = |id: i32, obstacle: Obstacle| Update::Put {
        ns: "scene".into(),
        id,
        obstacle,
    };
    table
        .apply(vec![
            put(
                1,
                Obstacle::Capsule(Capsule::sphere(Vector3::new(0.45, -0.2, 0.5), 0.04)),
            ),
            put(
                2,
                Obstacle::Cuboid(Cuboid {
                    pose: Isometry3::translation(0.3, 0.2, 0.3),
                    half: Vector3::new(0.05, 0.05, 0.05),
                }),
            ),
        ])
        .unwrap();
    let mut sets: Vec<Box<setik::collision::ObstacleSet>> =
        (0..10).map(|_| Box::new(table.set())).collect();
    let mut c = setik::controller::Controller::new(&cfg).unwrap();
    let mut cmd = vec![0.0; 7];
    c.measurement(&HOME, 0.0).unwrap();
    c.tick(0.0, &mut cmd);
    let (n, swapped) = allocations_during(|| {
        let mut swapped = 0;
        for (k, set) in sets.iter_mut().enumerate() {
            let t = 0.01 * (k + 1) as f64;
            swapped += usize::from(c.set_obstacles(set).is_ok());
            c.measurement(&HOME, t).unwrap();
            c.tick(t, &mut cmd);
        }
        swapped
    });
    assert_eq!(n, 0, "{n} allocations swapping live obstacle sets");
    assert_eq!(swapped, 10);
    assert_eq!(c.solver().obstacles().len(), 2);
}

/// Manipulability with the paper's finite-difference gradient (Algorithm 1), set-based and as
/// an optimization level, plus joint-limit levels, with damping off (the exact path).
#[test]
fn finite_difference_manipulability_steps_do_not_allocate() {
    let model = common::jaco2();
    let manip = Task::manipulability(
        ManipulabilityRows::Pose,
        Gradient::FiniteDifference { step: 1e-6 },
    );
    let mut levels = Vec::new();
    for j in [1usize, 3, 5] {
        let (lo, hi) = (model.joints[j].lower, model.joints[j].upper);
        let t = Thresholds::new(
            lo,
            hi,
            Some(Side {
                safety: lo + 0.05,
                activation: lo + 0.15,
            }),
            Some(Side {
                safety: hi - 0.05,
                activation: hi - 0.15,
            }),
        )
        .unwrap();
        levels.push(
            Level::new(
                format!("limit{j}"),
                Task::joint_position(j),
                Role::SetBased(t),
                2.0,
            )
            .unwrap(),
        );
    }
    let wt = Thresholds::new(
        0.0,
        f64::INFINITY,
        Some(Side {
            safety: 0.01,
            activation: 0.015,
        }),
        None,
    )
    .unwrap();
    levels.push(Level::new("manip", manip.clone(), Role::SetBased(wt), 2.0).unwrap());
    levels.push(Level::new("pose", Task::pose(), Role::Equality, 2.0).unwrap());
    levels.push(
        Level::new(
            "manip/twin",
            manip,
            Role::Optimization { twin_of: Some(3) },
            0.5,
        )
        .unwrap()
        .with_target(Target::Scalar(1.2))
        .unwrap(),
    );
    levels.push(
        Level::new(
            "j1",
            Task::joint_position(0),
            Role::Optimization { twin_of: None },
            0.5,
        )
        .unwrap()
        .with_target(Target::Scalar(0.0))
        .unwrap(),
    );
    for composition in [Composition::Nsb, Composition::Recursive] {
        let mut params = SolverParams::defaults_for(&model);
        params.composition = composition;
        params.damping.max = 0.0;
        params.max_in_band = 4;
        let solver = Solver::new(
            model.clone(),
            Hierarchy {
                levels: levels.clone(),
            },
            params,
        )
        .unwrap();
        assert_steps_do_not_allocate(&format!("finite differences, {composition:?}"), solver, 4);
    }
}

/// A failing step (NaN or infinite q, wrong length) allocates nothing, returns the error and
/// zeroes `out.qdot` (a caller that publishes it anyway sends a safe command).
#[test]
fn failing_steps_do_not_allocate_and_zero_qdot() {
    let cfg = setik::config::load_default().unwrap();
    let mut solver = cfg.solver().unwrap();
    let mut out = solver.output();
    let pose = solver.level_index("ee_pose").unwrap();
    solver.step(&HOME, &mut out).unwrap();
    let mut far = HOME;
    far[0] += 0.5;
    let mut nan = HOME;
    nan[2] = f64::NAN;
    let mut inf = HOME;
    inf[6] = f64::NEG_INFINITY;
    let short = &HOME[..6];
    let long = [0.0; 8];
    let target = {
        let mut d = cfg.model.data();
        setik::model::forward_kinematics(&cfg.model, &mut d, &far);
        d.tip
    };
    let cases: [(&[f64], StepError); 4] = [
        (&nan, StepError::NonFinite { joint: 2 }),
        (&inf, StepError::NonFinite { joint: 6 }),
        (
            short,
            StepError::InputLen {
                expected: 7,
                got: 6,
            },
        ),
        (
            &long,
            StepError::InputLen {
                expected: 7,
                got: 8,
            },
        ),
    ];
    for (q, want) in cases {
        // A moving command first, so that zeroing is visible.
        solver
            .set_target(pose, Target::Pose(target), &[0.0; 6])
            .unwrap();
        solver.step(&HOME, &mut out).unwrap();
        assert!(out.qdot.iter().any(|v| *v != 0.0));
        let (n, r) = allocations_during(|| {
            let mut r = Ok(());
            for _ in 0..100 {
                r = solver.step(q, &mut out);
            }
            r
        });
        assert_eq!(n, 0, "failing step {want:?}: {n} allocations");
        assert_eq!(r, Err(want));
        assert!(
            out.qdot.iter().all(|v| *v == 0.0),
            "{want:?}: q̇ = {:?}",
            out.qdot
        );
        assert_eq!(out.qdot.len(), 7);
    }
    // And the solver still works afterwards.
    solver.step(&HOME, &mut out).unwrap();
    assert!(out.qdot.iter().all(|v| v.is_finite()));
}

/// The node's per-tick logic: measurements, ticks along a path, and a live hierarchy switch
/// blended in and promoted, allocate nothing (the prepared hierarchy is built before, and the
/// retired one is taken out to be dropped elsewhere).
#[test]
fn controller_ticks_and_a_switch_do_not_allocate() {
    use setik::controller::Event;
    let cfg = setik::config::load_default().unwrap();
    let next = common::changed(
        &cfg,
        "tasks.ee_pose.gain",
        setik::config::params::Value::Double(4.0),
    );
    let prepared = common::prepared(&next);
    let (mut c, mut q, mut cmd) = common::started_controller(&cfg);
    let mut retired = None;
    let mut prepared = Some(prepared);
    let (n, switched) = allocations_during(|| {
        let mut switched = false;
        for k in 1..300 {
            let t = k as f64 * 0.01;
            for (qi, v) in q.iter_mut().zip(&cmd) {
                *qi += v * 0.01;
            }
            let _ = c.measurement(&q, t);
            if k == 50 {
                if let Some(p) = prepared.take() {
                    let _ = c.switch(p);
                }
            }
            if c.tick(t, &mut cmd) == Some(Event::SwitchDone) {
                switched = true;
            }
            if let Some(r) = c.take_retired() {
                retired = Some(r);
            }
        }
        switched
    });
    assert!(switched, "the switch completed");
    assert!(retired.is_some(), "the old hierarchy was handed back");
    assert_eq!(
        n, 0,
        "{n} allocations in 300 controller ticks with a switch"
    );
}

/// A recording controller (`Controller::recorded`, its storage allocated at start) records
/// measurements, twists, jogs, pauses and ticks without allocating; what it recorded replays.
#[test]
fn a_recording_controller_records_ticks_and_servo_commands_without_allocating() {
    use setik::servo::TwistFrame;
    let cfg = setik::config::load_default().unwrap();
    let mut c = setik::controller::Controller::recorded(&cfg, 1000).unwrap();
    let mut q = setik::simulation::JACO2_HOME.to_vec();
    let mut cmd = vec![0.0; 7];
    let (n, ()) = allocations_during(|| {
        for k in 0..500 {
            let t = k as f64 * 0.01;
            for (qi, v) in q.iter_mut().zip(&cmd) {
                *qi += v * 0.01;
            }
            let _ = c.measurement(&q, t);
            match k {
                10..=100 => {
                    let _ = c.twist([0.0, 0.02, 0.0, 0.0, 0.0, 0.0], TwistFrame::Base, t);
                }
                150..=200 => {
                    let _ = c.jog(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], t);
                }
                250 => {
                    c.pause();
                }
                300 => {
                    c.resume();
                }
                _ => {}
            }
            c.tick(t, &mut cmd);
        }
    });
    assert_eq!(n, 0, "{n} allocations in 500 recorded ticks");
    let recording = c.take_recording().unwrap();
    assert!(!recording.full());
    let replayed = recording.replay().unwrap().unwrap();
    assert_eq!(replayed.ticks, 500);
}

/// Servoing: twists in both frames, a timeout and its deceleration, a jog, pause, resume and
/// cancel, all at the command rate, allocate nothing (the jog reference is sized at setup).
#[test]
fn servo_commands_and_their_ticks_do_not_allocate() {
    use setik::servo::TwistFrame;
    let cfg = setik::config::load_default().unwrap();
    let (mut c, mut q, mut cmd) = common::started_controller(&cfg);
    let mut jog = [0.0; 7];
    jog[0] = 0.1;
    jog[3] = -0.2;
    let (n, moved) = allocations_during(|| {
        for k in 1..400 {
            let t = k as f64 * 0.01;
            for (qi, v) in q.iter_mut().zip(&cmd) {
                *qi += v * 0.01;
            }
            let _ = c.measurement(&q, t);
            match k {
                1..=80 => {
                    let _ = c.twist([0.0, 0.03, 0.0, 0.0, 0.0, 0.1], TwistFrame::Base, t);
                }
                100..=150 => {
                    let _ = c.twist([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], TwistFrame::Tip, t);
                }
                200..=260 => {
                    let _ = c.jog(&jog, t);
                }
                300 => {
                    c.pause();
                }
                320 => {
                    let _ = c.twist([0.0; 6], TwistFrame::Base, t);
                    c.resume();
                }
                350 => {
                    c.cancel();
                }
                _ => {}
            }
            c.tick(t, &mut cmd);
        }
        q[3]
    });
    assert!(
        moved < setik::simulation::JACO2_HOME[3] - 0.05,
        "the jog moved joint 4"
    );
    assert_eq!(n, 0, "{n} allocations in 400 ticks of servoing");
}

/// A timed trajectory (the action's goal) taken by the controller, its ticks through the
/// points, a path tolerance on each tick, and a second goal replacing it: nothing allocates on
/// the control thread (the points come allocated, and go back to be freed elsewhere).
#[test]
fn timed_trajectories_and_their_ticks_do_not_allocate() {
    use setik::trajectory::{TimedOptions, TimedPoint, Tolerance};
    let cfg = setik::config::load_default().unwrap();
    let (mut c, mut q, mut cmd) = common::started_controller(&cfg);
    let tip = c.output().tip;
    let points: Vec<TimedPoint> = (1..=200)
        .map(|k| TimedPoint {
            time_s: k as f64 * 0.5,
            pose: nalgebra::Isometry3::from_parts(
                (tip.translation.vector + nalgebra::Vector3::new(0.0, 0.005 * k as f64, 0.0))
                    .into(),
                tip.rotation,
            ),
            twist: None,
        })
        .collect();
    let options = TimedOptions {
        frame: nalgebra::UnitQuaternion::identity(),
        path: Some(Tolerance([0.05; 6])),
        goal: Some(Tolerance([0.0, 0.003, 0.0, 0.0, 0.0, 0.0])),
        time_tolerance_s: Some(2.0),
        posture: Some([
            0.1,
            f64::NAN,
            0.2,
            f64::NAN,
            f64::NAN,
            f64::NAN,
            f64::NAN,
            f64::NAN,
        ]),
    };
    // The second goal goes on from where the first is at its 4th point (t = 2 s).
    let later: Vec<TimedPoint> = points
        .iter()
        .map(|p| TimedPoint {
            pose: nalgebra::Isometry3::from_parts(
                (p.pose.translation.vector + nalgebra::Vector3::new(0.0, 0.02, 0.0)).into(),
                p.pose.rotation,
            ),
            ..*p
        })
        .collect();
    let (n, started) = allocations_during(|| {
        let mut started = 0;
        for k in 1..400 {
            let t = k as f64 * 0.01;
            for (qi, v) in q.iter_mut().zip(&cmd) {
                *qi += v * 0.01;
            }
            let _ = c.measurement(&q, t);
            if k == 1 || k == 200 {
                let r = c.trajectory(k, if k == 1 { &points } else { &later }, 0.0, options);
                started += usize::from(r.is_ok());
            }
            c.tick(t, &mut cmd);
        }
        started
    });
    assert_eq!(started, 2);
    assert_eq!(n, 0, "{n} allocations in 400 ticks of timed trajectories");
}
