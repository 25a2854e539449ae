//! The paper's findings (Di Lillo et al. 2019, §IV), reproduced in closed-loop kinematic
//! simulation on the shipped case-study files, and on nearby paths so that they do not hang on
//! one exact square or line.
//!
//! Case 1: with the joint optimization (the twin of the joint limits) fewer joints reach their
//! limits and the tip tracks the square better (RMS and max error).
//! Case 2: the manipulability never goes below its safety threshold; with the twin the set-based
//! task activates fewer times (none on the way back) and the path tracks better.
//! Every run: no safety threshold passed, no NaN.

use std::path::PathBuf;

use setik::config::waypoints::WaypointFile;
use setik::simulation::{simulate, SimOptions, SimRecord, Summary};

fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config")
}

fn run(config: &str, waypoints: &WaypointFile) -> SimRecord {
    let cfg = setik::config::load_path(&config_dir().join(config)).unwrap();
    simulate(&cfg, waypoints, SimOptions::default(), |_| {}).unwrap()
}

fn waypoints(name: &str) -> WaypointFile {
    WaypointFile::load(&config_dir().join(name)).unwrap()
}

/// Every run: no NaN, no refused state, no sample past a safety threshold beyond the bound.
fn assert_safe(name: &str, s: &Summary) {
    assert!(!s.non_finite, "{name}: NaN in q or q̇");
    assert_eq!(s.step_errors, 0, "{name}: the solver refused a state");
    assert_eq!(
        s.safety_violations, 0,
        "{name}: {} samples past a safety threshold (tolerance {})",
        s.safety_violations, s.safety_tolerance
    );
    if let Some(m) = s.min_margin_to_safety_threshold_rad {
        assert!(
            m >= -s.safety_tolerance,
            "{name}: a joint passed its safety threshold by {} rad",
            -m
        );
    }
}

/// The case-1 square with sides `dy`, `dz` from Home.
fn square(dy: f64, dz: f64) -> WaypointFile {
    let mut w = waypoints("case1_square.yaml");
    let start = [0.2659, -0.2121, 0.5031];
    let corners = [(dy, 0.0), (dy, dz), (0.0, dz), (0.0, 0.0)];
    for (wp, (a, b)) in w.waypoints.iter_mut().zip(corners) {
        wp.position = nalgebra::Vector3::new(start[0], start[1] + a, start[2] + b);
    }
    w
}

fn case1(w: &WaypointFile, label: &str) {
    let without = run("case1_joint_limits.yaml", w).summary;
    let with = run("case1_joint_limits_opt.yaml", w).summary;
    assert_safe(&format!("{label} without twins"), &without);
    assert_safe(&format!("{label} with twins"), &with);
    // The paper: five joints reach their limits without the optimization tasks, two with.
    assert!(
        without.joints_reaching_limits.len() >= 4,
        "{label}: the limits are meant to be reached without twins: {:?}",
        without.joints_reaching_limits
    );
    assert!(
        with.joints_reaching_limits.len() + 2 <= without.joints_reaching_limits.len(),
        "{label}: twins should spare joints: {:?} vs {:?}",
        with.joints_reaching_limits,
        without.joints_reaching_limits
    );
    // "it follows the desired path clearly better given that less higher priority tasks get active"
    assert!(
        with.rms_tracking_error_m < 0.5 * without.rms_tracking_error_m,
        "{label}: RMS {} with vs {} without",
        with.rms_tracking_error_m,
        without.rms_tracking_error_m
    );
    assert!(
        with.max_tracking_error_m < without.max_tracking_error_m,
        "{label}: max {} with vs {} without",
        with.max_tracking_error_m,
        without.max_tracking_error_m
    );
    let act = |s: &Summary| s.activations.values().sum::<usize>();
    assert!(
        act(&with) < act(&without),
        "{label}: activations {:?} vs {:?}",
        with.activations,
        without.activations
    );
}

#[test]
fn case1_twins_spare_joint_limits_and_track_better() {
    case1(&waypoints("case1_square.yaml"), "case1_square.yaml");
}

#[test]
fn case1_holds_on_nearby_squares() {
    for (dy, dz) in [(0.12, 0.17), (0.17, 0.13), (0.14, 0.14)] {
        case1(&square(dy, dz), &format!("square {dy} x {dz}"));
    }
}

/// Activations of `level` that start after time `t0`.
fn activations_after(r: &SimRecord, level: &str, t0: f64) -> usize {
    let t = r.column("t").unwrap();
    let a = r.column(&format!("active.{level}")).unwrap();
    (1..a.len())
        .filter(|&i| a[i] > 0.5 && a[i - 1] < 0.5 && t[i] >= t0)
        .count()
        + usize::from(a[0] > 0.5 && t0 <= 0.0)
}

fn case2(w: &WaypointFile, label: &str) {
    let without = run("case2_manipulability.yaml", w);
    let with = run("case2_manipulability_opt.yaml", w);
    for (name, r) in [("without twin", &without), ("with twin", &with)] {
        let s = &r.summary;
        assert_safe(&format!("{label} {name}"), s);
        let threshold = s.manipulability_safety_threshold.unwrap();
        let min_w = s.min_manipulability.unwrap();
        // Discretisation bound: w can drop at most one step's change past the threshold.
        assert!(
            min_w >= threshold - s.safety_tolerance.max(1e-4),
            "{label} {name}: w fell to {min_w} below the safety threshold {threshold}"
        );
    }
    let (a, b) = (&without.summary, &with.summary);
    // The return leg starts when the first waypoint's hold ends.
    let back = w.waypoints[0].position - w.waypoints[1].position;
    let forward_s = back.norm() / w.limits.linear_speed + w.waypoints[0].hold_s;
    let t_back = forward_s + 0.5;
    assert!(
        a.activations["manipulability"] >= 2,
        "{label}: without the twin the set-based task should activate going and coming back: {:?}",
        a.activations
    );
    assert!(
        b.activations["manipulability"] < a.activations["manipulability"],
        "{label}: the twin should reduce activations: {:?} vs {:?}",
        b.activations,
        a.activations
    );
    assert_eq!(
        activations_after(&with, "manipulability", t_back),
        0,
        "{label}: with the twin, no activation on the way back"
    );
    assert!(
        b.rms_tracking_error_m < a.rms_tracking_error_m
            && b.max_tracking_error_m < a.max_tracking_error_m,
        "{label}: tracking with twin rms {} max {} vs without rms {} max {}",
        b.rms_tracking_error_m,
        b.max_tracking_error_m,
        a.rms_tracking_error_m,
        a.max_tracking_error_m
    );
    assert!(b.min_manipulability.unwrap() > a.min_manipulability.unwrap());
}

#[test]
fn case2_manipulability_twin_avoids_activations_and_tracks_better() {
    case2(&waypoints("case2_line.yaml"), "case2_line.yaml");
}

#[test]
fn case2_holds_on_nearby_lines() {
    for (dx, dy) in [(0.01, 0.0), (-0.01, 0.0), (0.0, 0.01), (0.0, -0.01)] {
        let mut w = waypoints("case2_line.yaml");
        w.waypoints[0].position += nalgebra::Vector3::new(dx, dy, 0.0);
        case2(&w, &format!("line end shifted by ({dx}, {dy})"));
    }
}

#[test]
fn case2_line_is_near_singular_without_the_set_based_task() {
    // The pose task alone on the same line: w falls far below its value at the start.
    let text = std::fs::read_to_string(config_dir().join("case2_manipulability.yaml")).unwrap();
    let pose_only = text.replace(
        "    role: set_based\n    jacobian: pose\n    gain: 2.0\n    safety_min: 0.004\n    activation_min: 0.005\n    release_rate: 0.0005\n",
        "    role: optimization\n    jacobian: pose\n    gain: 0.0\n    desired: 0.0\n",
    );
    assert_ne!(text, pose_only, "the substitution must apply");
    // Put the passive manipulability level below the pose task so that it takes no DOF.
    let cfg = setik::config::load_str(&pose_only, "pose_only", &config_dir()).unwrap();
    let mut cfg = cfg;
    cfg.hierarchy.levels.swap(0, 1);
    let r = simulate(
        &cfg,
        &waypoints("case2_line.yaml"),
        SimOptions::default(),
        |_| {},
    )
    .unwrap();
    // The passive level is an optimization level: switched off (NaN) while the arm is idle,
    // before the goal's first tick (`idle_null_space: hold`).
    let w: Vec<f64> = r
        .column("manipulability")
        .unwrap()
        .into_iter()
        .filter(|w| w.is_finite())
        .collect();
    let min = w.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        min < 1e-3,
        "the line should pass close to a singularity: min w = {min}"
    );
    assert!(w[0] > 20.0 * min, "w starts at {} and falls to {min}", w[0]);
    assert!(!r.summary.non_finite);
}

#[test]
fn unreachable_waypoint_ends_bounded_and_reported() {
    // 2 m away: beyond the Jaco²'s 0.985 m reach.
    let mut w = waypoints("case1_square.yaml");
    w.waypoints.truncate(1);
    w.waypoints[0].position = nalgebra::Vector3::new(1.5, 1.2, 0.9);
    let cfg = setik::config::load_default().unwrap();
    let r = simulate(
        &cfg,
        &w,
        SimOptions {
            duration_s: Some(60.0),
            ..Default::default()
        },
        |_| {},
    )
    .unwrap();
    let s = &r.summary;
    assert!(!s.non_finite, "no NaN");
    assert_eq!(s.step_errors, 0);
    assert_eq!(s.safety_violations, 0, "the safety tasks still hold");
    // Reported: the final error is large but bounded by the distance to the target.
    assert!(
        s.final_position_error_m > 0.5,
        "the target is out of reach: {}",
        s.final_position_error_m
    );
    assert!(s.final_position_error_m < 2.2);
    // Every value is finite, but a distance with nothing to measure: the live obstacle task
    // with no obstacle is +∞ away.
    for (c, name) in r.header.iter().enumerate() {
        for v in r.column(name).unwrap().iter().filter(|v| !v.is_nan()) {
            let distance = name.starts_with("distance.") || name.starts_with("sigma.obstacles");
            let nothing_there = distance && *v == f64::INFINITY;
            assert!(v.is_finite() || nothing_there, "column {c} {name}: {v}");
        }
    }
}
