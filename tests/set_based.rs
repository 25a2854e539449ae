//! Set-based tasks: activation and deactivation exactly as the paper's eqs. (10)–(12), the mode
//! search order documented in `setik::solver::modes`, the `max_in_band` bound, and the
//! optimization twin of §III.

mod common;
use common::{jaco2, repo};

use std::f64::consts::PI;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use setik::config::SplitMix64;
use setik::set_based::{Band, Side, Thresholds};
use setik::solver::modes::ordered_modes;
use setik::{Composition, Hierarchy, Level, Model, Role, Solver, SolverParams, Target, Task};

fn planar3r() -> Model {
    Model::from_urdf_file(&repo().join("urdf/planar_3r.urdf"), "base", "tip")
        .expect("urdf/planar_3r.urdf loads")
}

/// Kinova's "Home" configuration (shared/reference/JACO2.md).
const HOME: [f64; 7] = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];

fn solver(model: &Model, levels: Vec<Level>, params: SolverParams) -> Solver {
    Solver::new(model.clone(), Hierarchy { levels }, params).expect("valid solver")
}

fn integrate(q: &mut [f64], qdot: &[f64], dt: f64) {
    for (v, qd) in q.iter_mut().zip(qdot) {
        *v += qd * dt;
    }
}

// ---------------------------------------------------------------------------------------------
// Activation and deactivation, eqs. (10)–(12), on the planar 3R.

/// Joint j2 of the planar 3R (physical ±2.5 rad): σ_s = ±2.3, σ_a = ±2.2 (ε = 0.1).
const SAFETY: f64 = 2.3;
const ACTIVATION: f64 = 2.2;
const JOINT: usize = 1;
const K_SET: f64 = 2.0;

fn limit_thresholds() -> Thresholds {
    Thresholds::new(
        -2.5,
        2.5,
        Some(Side {
            safety: -SAFETY,
            activation: -ACTIVATION,
        }),
        Some(Side {
            safety: SAFETY,
            activation: ACTIVATION,
        }),
    )
    .unwrap()
}

/// [joint-limit set-based level on j2, equality joint task on j2 with desired `target`].
fn limit_over_joint_task(target: f64) -> Vec<Level> {
    vec![
        Level::new(
            "limit/j2",
            Task::joint_position(JOINT),
            Role::SetBased(limit_thresholds()),
            K_SET,
        )
        .unwrap(),
        Level::new("push/j2", Task::joint_position(JOINT), Role::Equality, 1.0)
            .unwrap()
            .with_target(Target::Scalar(target))
            .unwrap(),
    ]
}

/// One side (`sign` = +1 upper, −1 lower) of the activation/deactivation cycle of Fig. 1.
fn activation_cycle(sign: f64, composition: Composition) {
    let model = planar3r();
    let dt = 0.01;
    let mut params = SolverParams::defaults_for(&model);
    params.composition = composition;
    // Discretization bound: |q̇_i| ≤ q̇_max,i, so one step moves σ by at most max_i q̇_max,i·dt.
    let bound = params.velocity_limits.iter().cloned().fold(0.0, f64::max) * dt;
    let mut s = solver(&model, limit_over_joint_task(sign * 2.8), params);
    let mut out = s.output();
    let mut q = vec![0.3, sign * 1.5, -0.4];
    let (sigma_a, sigma_s) = (sign * ACTIVATION, sign * SAFETY);
    // σ measured outward: how far past a threshold σ is on this side.
    let outward = |sigma: f64, threshold: f64| sign * (sigma - threshold);
    let ctx = format!("{composition:?}, side {sign}");

    // Phase 1: the lower task pushes σ outward (desired 2.8 beyond the physical limit 2.5).
    let mut first_active = None;
    for k in 0..600 {
        let sigma = q[JOINT];
        s.step(&q, &mut out).unwrap();
        let in_band = outward(sigma, sigma_a) >= 0.0;
        assert_eq!(out.in_band[0], in_band, "{ctx} step {k}: σ = {sigma}");
        assert_eq!(out.value[0], sigma);
        if !in_band {
            // Never active while σ is strictly inside the activation thresholds.
            assert!(
                !out.active[0],
                "{ctx} step {k}: active at σ = {sigma} inside σ_a"
            );
            assert_eq!(out.mode, 0);
            assert_eq!(out.error[0], 0.0);
        } else {
            // In band, pushed outward by the rest: active from the first step (eq. 10), then
            // held there (eqs. 11–12 never hold while the lower task pushes outward).
            assert!(
                out.active[0],
                "{ctx} step {k}: in band at σ = {sigma}, pushed outward, but inactive"
            );
            first_active.get_or_insert((k, sigma));
            // Eq. (10): σ_d = σ_s, and the top level gets its rate exactly: σ̇ = K(σ_s − σ).
            let want = K_SET * (sigma_s - sigma);
            assert!(
                (out.qdot[JOINT] - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{ctx} step {k}: σ̇ = {} but K(σ_s − σ) = {want}",
                out.qdot[JOINT]
            );
            assert!((out.error[0] - (sigma_s - sigma).abs()).abs() < 1e-12);
        }
        integrate(&mut q, &out.qdot, dt);
        assert!(
            outward(q[JOINT], sigma_s) <= bound,
            "{ctx} step {k}: σ = {} passed σ_s = {sigma_s} by more than {bound}",
            q[JOINT]
        );
    }
    let (k_on, sigma_on) = first_active.expect("the task activated");
    // The first active step is the first one at or past σ_a, by less than one step's travel.
    assert!(
        outward(sigma_on, sigma_a) >= 0.0 && outward(sigma_on, sigma_a) <= bound,
        "{ctx}: activated at {sigma_on}"
    );
    assert!(k_on > 0);
    // Eq. (10): σ converges to the safety threshold.
    assert!(
        (q[JOINT] - sigma_s).abs() < 1e-3,
        "{ctx}: σ = {} did not converge to σ_s = {sigma_s}",
        q[JOINT]
    );

    // Phase 2: the lower task's target moves back inward. The solution without the set-based
    // task (mode 0) now moves σ inward, so eq. (11)/(12) deactivates it on the very first step.
    s.set_target(1, Target::Scalar(0.0), &[0.0]).unwrap();
    for k in 0..300 {
        let sigma = q[JOINT];
        s.step(&q, &mut out).unwrap();
        assert!(
            !out.active[0],
            "{ctx} phase 2 step {k}: still active at σ = {sigma}"
        );
        assert_eq!(out.mode, 0);
        // Without it, q̇ is the lower task's: inward.
        assert!(sign * out.qdot[JOINT] < 0.0);
        integrate(&mut q, &out.qdot, dt);
    }
    assert!(
        outward(q[JOINT], sigma_a) < -1.0,
        "{ctx}: σ = {} did not go back inward",
        q[JOINT]
    );
}

#[test]
fn activation_and_deactivation_follow_eqs_10_to_12_upper() {
    activation_cycle(1.0, Composition::Nsb);
    activation_cycle(1.0, Composition::Recursive);
}

#[test]
fn activation_and_deactivation_follow_eqs_10_to_12_lower() {
    activation_cycle(-1.0, Composition::Nsb);
    activation_cycle(-1.0, Composition::Recursive);
}

/// A set-based task in its band while the other tasks already move it inward stays out of the
/// hierarchy (mode 0 is accepted at the first try), at every step until it leaves the band;
/// also beyond its safety threshold.
#[test]
fn in_band_moving_inward_stays_inactive() {
    let model = planar3r();
    for composition in [Composition::Nsb, Composition::Recursive] {
        for start in [2.25, 2.2, 2.35, -2.25, -2.2, -2.35] {
            let mut params = SolverParams::defaults_for(&model);
            params.composition = composition;
            let mut s = solver(&model, limit_over_joint_task(0.0), params);
            let mut out = s.output();
            let mut q = vec![0.3, start, -0.4];
            let mut steps_in_band = 0;
            for k in 0..200 {
                s.step(&q, &mut out).unwrap();
                if out.in_band[0] {
                    steps_in_band += 1;
                }
                assert!(
                    !out.active[0],
                    "{composition:?} start {start} step {k}: activated while moving inward"
                );
                assert_eq!(
                    (out.mode, out.modes_tried),
                    (0, 1),
                    "{composition:?} start {start} step {k}"
                );
                assert_eq!(out.in_band_count, usize::from(out.in_band[0]));
                integrate(&mut q, &out.qdot, 0.01);
            }
            assert!(steps_in_band >= 1, "start {start}: never in band");
            assert!(!out.in_band[0], "start {start}: never left the band");
        }
    }
}

/// The strictness of the rule: a task reaching its band with σ̇ = 0 exactly (the rest holds the
/// joint) does not activate; an active task with σ̇ = 0 exactly stays active (eqs. 11–12 need a
/// strictly inward σ̇: J q̇ < 0 upper, > 0 lower).
#[test]
fn tangent_motion_neither_activates_nor_releases() {
    let model = planar3r();
    let params = SolverParams::defaults_for(&model);
    // Not active, σ̇ = 0: the lower task's desired is σ itself.
    let mut s = solver(&model, limit_over_joint_task(2.25), params.clone());
    let mut out = s.output();
    let q = vec![0.3, 2.25, -0.4];
    s.step(&q, &mut out).unwrap();
    assert!(out.in_band[0] && !out.active[0], "{:?}", out.active);
    assert_eq!(out.qdot[JOINT], 0.0);

    // Activate it (pushed outward), then hold: σ̇ = 0 in mode 0 → stays active.
    let mut s = solver(&model, limit_over_joint_task(2.8), params);
    let mut q = vec![0.3, 2.25, -0.4];
    s.step(&q, &mut out).unwrap();
    assert!(out.active[0]);
    integrate(&mut q, &out.qdot, 0.01);
    s.set_target(1, Target::Scalar(q[JOINT]), &[0.0]).unwrap();
    s.step(&q, &mut out).unwrap();
    assert!(
        out.active[0],
        "released although the rest does not move σ strictly inward"
    );
    // Strictly inward by a hair: released.
    integrate(&mut q, &out.qdot, 0.01);
    s.set_target(1, Target::Scalar(q[JOINT] - 1e-9), &[0.0])
        .unwrap();
    s.step(&q, &mut out).unwrap();
    assert!(
        !out.active[0],
        "not released although the rest moves σ inward"
    );
}

// ---------------------------------------------------------------------------------------------
// The mode search (setik::solver::modes).

/// `ordered_modes` is the documented order: all 2^k masks, by increasing number of inserted
/// tasks, and among equal counts the one inserting higher-priority tasks first (lexicographic
/// on priority, bit 0 = highest).
#[test]
fn ordered_modes_is_the_documented_order() {
    for k in 0..=8usize {
        let modes = ordered_modes(k);
        assert_eq!(modes.len(), 1 << k);
        let mut sorted = modes.clone();
        sorted.sort_unstable();
        assert_eq!(
            sorted,
            (0..(1u32 << k) as u16).collect::<Vec<_>>(),
            "k = {k}: not a permutation"
        );
        assert_eq!(modes[0], 0);
        assert_eq!(*modes.last().unwrap() as u32, (1u32 << k) - 1);
        // The priority word: task 0 first ("1" = inserted), compared as strings.
        let word = |m: u16| -> String {
            (0..k)
                .map(|b| if m & (1 << b) != 0 { '1' } else { '0' })
                .collect()
        };
        for w in modes.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(
                a.count_ones() < b.count_ones()
                    || (a.count_ones() == b.count_ones() && word(a) > word(b)),
                "k = {k}: {a:0k$b} before {b:0k$b}"
            );
        }
    }
    assert_eq!(
        ordered_modes(3),
        vec![0b000, 0b001, 0b010, 0b100, 0b011, 0b101, 0b110, 0b111]
    );
}

/// Thresholds putting `q` in the upper (`upper = true`) or lower band: σ_s at `q ± a`,
/// ε = 0.1, the other side far away.
fn in_band_thresholds(q: f64, upper: bool, a: f64) -> Thresholds {
    let eps = 0.1;
    let (lower, upper_side) = if upper {
        (
            Side {
                safety: q - 2.0,
                activation: q - 2.0 + eps,
            },
            Side {
                safety: q + a,
                activation: q + a - eps,
            },
        )
    } else {
        (
            Side {
                safety: q - a,
                activation: q - a + eps,
            },
            Side {
                safety: q + 2.0,
                activation: q + 2.0 - eps,
            },
        )
    };
    Thresholds::new(q - 3.0, q + 3.0, Some(lower), Some(upper_side)).unwrap()
}

struct Scenario {
    q: Vec<f64>,
    /// Set-based joint-limit levels: (joint, thresholds), priority order, all in band.
    set_based: Vec<(usize, Thresholds)>,
    /// Levels below them.
    lower: Vec<Level>,
}

impl Scenario {
    fn random(model: &Model, rng: &mut SplitMix64, k: usize) -> Self {
        let q: Vec<f64> = model
            .joints
            .iter()
            .map(|j| {
                let (lo, hi) = if j.lower.is_finite() {
                    (j.lower + 0.3, j.upper - 0.3)
                } else {
                    (-PI, PI)
                };
                lo + (hi - lo) * rng.next_f64()
            })
            .collect();
        let mut joints: Vec<usize> = (0..model.dof()).collect();
        let mut set_based = Vec::new();
        for _ in 0..k {
            let j = joints.remove((rng.next_u64() % joints.len() as u64) as usize);
            let upper = rng.next_u64() % 2 == 0;
            let a = -0.05 + 0.13 * rng.next_f64();
            set_based.push((j, in_band_thresholds(q[j], upper, a)));
        }
        let mut data = model.data();
        setik::model::forward_kinematics(model, &mut data, &q);
        let dp = Vector3::new(
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
        ) * 0.3;
        let dr = Vector3::new(
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
        ) * 0.8;
        let target = Isometry3::from_parts(
            Translation3::from(data.tip.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dr) * data.tip.rotation,
        );
        let mut lower = vec![Level::new("pose", Task::pose(), Role::Equality, 2.0)
            .unwrap()
            .with_target(Target::Pose(target))
            .unwrap()];
        if rng.next_u64() % 2 == 0 {
            let j = (rng.next_u64() % model.dof() as u64) as usize;
            lower.push(
                Level::new("joint", Task::joint_position(j), Role::Equality, 1.0)
                    .unwrap()
                    .with_target(Target::Scalar(q[j] + rng.next_f64() - 0.5))
                    .unwrap(),
            );
        }
        Self {
            q,
            set_based,
            lower,
        }
    }

    fn levels(&self) -> Vec<Level> {
        let mut levels: Vec<Level> = self
            .set_based
            .iter()
            .enumerate()
            .map(|(b, (j, t))| {
                Level::new(
                    format!("limit{b}"),
                    Task::joint_position(*j),
                    Role::SetBased(*t),
                    2.0,
                )
                .unwrap()
            })
            .collect();
        levels.extend(self.lower.iter().cloned());
        levels
    }

    /// q̇ of the hierarchy with exactly the set-based levels of `inserted` present, each as an
    /// equality task with σ_d = its safety threshold (eq. 10), the others left out.
    fn qdot_with(&self, model: &Model, params: &SolverParams, inserted: &[bool]) -> Vec<f64> {
        let mut levels = Vec::new();
        for (b, (j, t)) in self.set_based.iter().enumerate() {
            if inserted[b] {
                let sd = match t.band(self.q[*j]) {
                    Band::Upper => t.upper().unwrap().safety,
                    Band::Lower => t.lower().unwrap().safety,
                    Band::Free => unreachable!("every set-based level is in band"),
                };
                levels.push(
                    Level::new(
                        format!("limit{b}"),
                        Task::joint_position(*j),
                        Role::Equality,
                        2.0,
                    )
                    .unwrap()
                    .with_target(Target::Scalar(sd))
                    .unwrap(),
                );
            }
        }
        levels.extend(self.lower.iter().cloned());
        let mut s = solver(model, levels, params.clone());
        let mut out = s.output();
        s.step(&self.q, &mut out).unwrap();
        out.qdot
    }
}

/// The accepted mode is the first acceptable one in the documented order (rule 3: no left-out
/// in-band task is moved outward; a task that was not active may move tangentially), checked
/// against an oracle that composes every candidate mode as a plain equality hierarchy. Also:
/// `modes_tried` = its position + 1 ≤ 2^min(k, max_in_band), tasks beyond `max_in_band` are
/// inserted unconditionally, and q̇ is that of the accepted mode.
#[test]
fn mode_search_accepts_first_acceptable_mode_in_documented_order() {
    let model = jaco2();
    let mut rng = SplitMix64(0x0de5);
    let mut accepted_histogram = [[0usize; 8]; 4];
    let mut ties = 0;
    let mut not_trivial = 0;
    let mut scenarios = 0;
    'scenario: for trial in 0..300 {
        let k = 2 + (trial % 2);
        let sc = Scenario::random(&model, &mut rng, k);
        for max_in_band in [3usize, 2, 1, 0] {
            let mut params = SolverParams::defaults_for(&model);
            params.velocity_limits = vec![f64::INFINITY; 7];
            params.max_in_band = max_in_band;
            params.composition = if trial % 3 == 0 {
                Composition::Recursive
            } else {
                Composition::Nsb
            };
            let k_search = k.min(max_in_band);
            let modes = ordered_modes(k_search);
            // The oracle.
            let mut expected = None;
            let mut acceptable_modes = Vec::new();
            for (i, &mode) in modes.iter().enumerate() {
                let inserted: Vec<bool> = (0..k)
                    .map(|b| b >= k_search || mode & (1 << b) != 0)
                    .collect();
                let qd = sc.qdot_with(&model, &params, &inserted);
                let mut ok = true;
                for (b, (j, t)) in sc.set_based.iter().enumerate().take(k_search) {
                    if inserted[b] {
                        continue;
                    }
                    if qd[*j].abs() < 1e-12 {
                        continue 'scenario; // too close to tangent to tell the sign robustly
                    }
                    ok &= !t.pushes_outward(t.band(sc.q[*j]), qd[*j], false);
                }
                if ok {
                    acceptable_modes.push(mode);
                    if expected.is_none() {
                        expected = Some((i, mode, qd));
                    }
                }
            }
            let (i, mode, qd) = expected.expect("the all-inserted mode is always acceptable");
            assert_eq!(mode as u32, *acceptable_modes.first().unwrap() as u32);

            let mut s = solver(&model, sc.levels(), params.clone());
            let mut out = s.output();
            s.step(&sc.q, &mut out).unwrap();
            let ctx = format!("trial {trial}, k = {k}, max_in_band = {max_in_band}, acceptable {acceptable_modes:?}");
            assert_eq!(out.in_band_count, k, "{ctx}");
            assert_eq!(
                out.mode, mode,
                "{ctx}: accepted {:03b}, the first acceptable is {mode:03b}",
                out.mode
            );
            assert_eq!(out.modes_tried, i + 1, "{ctx}");
            assert!(out.modes_tried <= 1 << max_in_band, "{ctx}");
            for b in 0..k {
                let want = b >= k_search || mode & (1 << b) != 0;
                assert_eq!(
                    out.active[b], want,
                    "{ctx}: level {b} active = {}",
                    out.active[b]
                );
                assert!(out.in_band[b]);
            }
            for (a, b) in out.qdot.iter().zip(&qd) {
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                    "{ctx}: q̇ {:?} ≠ oracle {qd:?}",
                    out.qdot
                );
            }
            if max_in_band >= k {
                scenarios += 1;
                accepted_histogram[k][mode.count_ones() as usize] += 1;
                if mode != 0 && mode as u32 != (1 << k) - 1 {
                    not_trivial += 1;
                }
                // A later mode with the same count is acceptable too: the priority tie-break decided.
                if acceptable_modes
                    .iter()
                    .any(|&m| m != mode && m.count_ones() == mode.count_ones())
                {
                    ties += 1;
                }
            }
        }
    }
    eprintln!("scenarios {scenarios}, accepted-count histogram {accepted_histogram:?}, not trivial {not_trivial}, ties {ties}");
    assert!(scenarios >= 150, "too few scenarios: {scenarios}");
    assert!(
        not_trivial >= 20,
        "too few scenarios with a partial mode: {not_trivial}"
    );
    assert!(
        ties >= 5,
        "too few scenarios decided by the priority tie-break: {ties}"
    );
}

/// With every in-band task pushed outward, the search runs to the end: exactly
/// 2^min(k, max_in_band) modes tried, all tasks inserted; the ones beyond `max_in_band` are
/// inserted even in mode 0.
#[test]
fn max_in_band_bounds_the_search() {
    let model = planar3r();
    // Three joint-limit levels in their upper band, each pushed outward by a joint task below.
    let q = vec![2.25, 2.25, 2.25];
    let thresholds = |j: usize| {
        let (lo, hi) = (model.joints[j].lower, model.joints[j].upper);
        Thresholds::new(
            lo,
            hi,
            Some(Side {
                safety: -2.3,
                activation: -2.2,
            }),
            Some(Side {
                safety: 2.3,
                activation: 2.2,
            }),
        )
        .unwrap()
    };
    for max_in_band in 0..=4usize {
        let mut levels: Vec<Level> = (0..3)
            .map(|j| {
                Level::new(
                    format!("limit{j}"),
                    Task::joint_position(j),
                    Role::SetBased(thresholds(j)),
                    2.0,
                )
                .unwrap()
            })
            .collect();
        for j in 0..3 {
            levels.push(
                Level::new(
                    format!("push{j}"),
                    Task::joint_position(j),
                    Role::Equality,
                    1.0,
                )
                .unwrap()
                .with_target(Target::Scalar(2.9))
                .unwrap(),
            );
        }
        let mut params = SolverParams::defaults_for(&model);
        params.max_in_band = max_in_band;
        let mut s = solver(&model, levels, params);
        let mut out = s.output();
        s.step(&q, &mut out).unwrap();
        let k_search = max_in_band.min(3);
        assert_eq!(out.in_band_count, 3);
        assert_eq!(
            out.modes_tried,
            1 << k_search,
            "max_in_band = {max_in_band}"
        );
        assert_eq!(out.mode as usize, (1 << k_search) - 1);
        assert!(
            out.active[..3].iter().all(|a| *a),
            "max_in_band = {max_in_band}: {:?}",
            out.active
        );
        assert!(
            out.qdot.iter().all(|v| *v > 0.0 && *v < 2.0 * 0.3),
            "{:?}",
            out.qdot
        );
    }
    // Beyond max_in_band: inserted unconditionally, even when nothing pushes it outward.
    let mut levels: Vec<Level> = (0..3)
        .map(|j| {
            Level::new(
                format!("limit{j}"),
                Task::joint_position(j),
                Role::SetBased(thresholds(j)),
                2.0,
            )
            .unwrap()
        })
        .collect();
    for j in 0..3 {
        levels.push(
            Level::new(
                format!("pull{j}"),
                Task::joint_position(j),
                Role::Equality,
                1.0,
            )
            .unwrap()
            .with_target(Target::Scalar(0.0))
            .unwrap(),
        );
    }
    let mut params = SolverParams::defaults_for(&model);
    params.max_in_band = 1;
    let mut s = solver(&model, levels, params);
    let mut out = s.output();
    s.step(&q, &mut out).unwrap();
    assert_eq!((out.mode, out.modes_tried), (0, 1));
    assert_eq!(
        &out.active[..3],
        &[false, true, true],
        "levels 1 and 2 are beyond max_in_band = 1"
    );
    // Inserted with σ_d = σ_s = 2.3 (joints 1, 2), while joint 0 follows its pull inward.
    assert!(
        out.qdot[0] < 0.0 && out.qdot[1] > 0.0 && out.qdot[2] > 0.0,
        "{:?}",
        out.qdot
    );
}

// ---------------------------------------------------------------------------------------------
// The optimization twin (§III).

fn twin_config(twin: bool) -> setik::config::Config {
    let yaml = format!(
        r#"
robot:
  urdf: ../urdf/j2s7s300.urdf
  base: j2s7s300_link_base
  tip: j2s7s300_end_effector
solver:
  rate_hz: 100
hierarchy:
  - name: joint_limits
    task: joint_limits
    role: set_based
    gain: 2.0
    safety_margin_rad: 0.05
    activation_margin_rad: 0.1
    joints:
      j2s7s300_joint_6: {{}}
    twin: {twin}
  - name: ee_pose
    task: pose
    role: equality
    gain: 2.0
"#
    );
    let yaml = if twin {
        yaml.replace("    twin: true\n", "    twin: true\n    twin_gain: 1.0\n")
    } else {
        yaml
    };
    setik::config::load_str(&yaml, "<twin test>", &repo().join("config"))
        .expect("twin config loads")
}

/// With the twin (an optimization level with σ_d = the mid-point of the safety thresholds, at
/// the lowest priority), joint 6 drifts from Home (4.48 rad) towards the mid-point π of its
/// limits [1.13, 5.15] through the arm's self-motion, while the pose task holds the end effector
/// (error < 1e-3 m, rad); without the twin it stays where it is. (Joint 6, not joint 4: the
/// Jaco²'s self-motion at fixed pose leaves its elbow, joint 4, nearly unchanged.)
#[test]
fn twin_drifts_joint_to_midpoint_while_pose_holds() {
    let dt = 0.01;
    let mut drift = [0.0; 2];
    for (c, twin) in [true, false].into_iter().enumerate() {
        let cfg = twin_config(twin);
        let levels = &cfg.hierarchy.levels;
        assert_eq!(levels.len(), if twin { 3 } else { 2 });
        let t = *levels[0].thresholds().unwrap();
        let mid = 0.5 * (t.lower().unwrap().safety + t.upper().unwrap().safety);
        assert!((mid - PI).abs() < 1e-9, "mid-point {mid}");
        if twin {
            // The twin sits at the lowest priority and serves level 0 (its desired value, the
            // mid-point, is checked by behaviour below).
            assert!(levels[2].name().ends_with("/twin"), "{}", levels[2].name());
            assert_eq!(levels[2].role(), &Role::Optimization { twin_of: Some(0) });
        }
        let mut s = cfg.solver().unwrap();
        let mut out = s.output();
        let mut q = HOME.to_vec();
        let mut start_tip = None;
        let mut worst = (0.0f64, 0.0f64);
        for _ in 0..1000 {
            s.step(&q, &mut out).unwrap();
            let tip0 = *start_tip.get_or_insert(out.tip);
            let dp = (out.tip.translation.vector - tip0.translation.vector).norm();
            let dr = (out.tip.rotation * tip0.rotation.inverse()).angle();
            worst = (worst.0.max(dp), worst.1.max(dr));
            assert!(!out.active[0], "the joint limit should not activate here");
            integrate(&mut q, &out.qdot, dt);
        }
        // Remaining distance to the mid-point, as a fraction of the start's.
        drift[c] = (q[5] - mid).abs() / (HOME[5] - mid).abs();
        assert!(
            worst.0 < 1e-3 && worst.1 < 1e-3,
            "twin {twin}: pose error reached {worst:?}"
        );
        eprintln!(
            "twin {twin}: joint 6 {} -> {} (mid {mid}), worst pose error {worst:?}",
            HOME[5], q[5]
        );
    }
    assert!(
        drift[0] < 0.5,
        "with the twin, joint 6 should close most of its distance to π: {} left",
        drift[0]
    );
    assert!(
        (drift[1] - 1.0).abs() < 1e-6,
        "without the twin, joint 6 should stay: {} left",
        drift[1]
    );
}
