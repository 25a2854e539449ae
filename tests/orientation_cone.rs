//! The orientation cone (issue 18's new set-based kind), through the configuration and the
//! node's own controller on a kinematic arm at 100 Hz: `config/jaco2_cup_upright.yaml` keeps a
//! cup within 0.5 rad of upright. A twist that would tilt it further slides along the cone: the
//! tilt stops at the safety threshold, the turn about the vertical goes on at the commanded rate.
//! Bad entries are refused naming the key, the value and what is allowed; its thresholds are
//! parameters like any one-row task's. Its Jacobian is checked in `tests/jacobians.rs`, its
//! 1000 random rollouts in `tests/safety_limits.rs`.

mod common;

use nalgebra::Vector3;
use setik::config::params::{Phase, Value};
use setik::config::Config;
use setik::servo::TwistFrame;
use setik::{Error, Role};

use common::{Arm, DT};

fn cup() -> Config {
    setik::config::load_path(&common::repo().join("config/jaco2_cup_upright.yaml")).unwrap()
}

/// The cup's axis (the tip's y) in the base frame.
fn cup_axis(arm: &Arm) -> Vector3<f64> {
    arm.tip().rotation * Vector3::y()
}

/// θ, the cup's tilt from the vertical [rad].
fn tilt(arm: &Arm) -> f64 {
    cup_axis(arm).angle(&Vector3::z())
}

/// The azimuth of the cup axis's horizontal part [rad].
fn azimuth(arm: &Arm) -> f64 {
    let a = cup_axis(arm);
    a.y.atan2(a.x)
}

#[test]
fn a_twist_that_tilts_the_cup_past_the_cone_slides_along_it() {
    let cfg = cup();
    let k = cfg.hierarchy.index_of("cup_upright").unwrap();
    let t = *cfg.hierarchy.levels[k].thresholds().unwrap();
    let (safety, activation) = (t.upper().unwrap().safety, t.upper().unwrap().activation);
    // Home with the elbow (joint 4) at 1.3 rad instead of 0.75: from Home itself the tilt takes
    // joint 4 to its limit, whose task then leaves the pose task too few joints to turn the cup
    // as well (7 − 1 − 1 < 6): a pass the tasks above force, not the cone's doing.
    let mut arm = Arm::at(&cfg, &[4.71, 2.84, 0.0, 1.3, 4.62, 4.48, 4.88]);
    arm.run(0.5);
    let start = tilt(&arm);
    assert!(start < activation, "Home is inside the cone: θ = {start}");
    let p0 = arm.position();
    // Each tick: tilt the cup away from upright at 0.1 rad/s and turn it about the vertical at
    // 0.2 rad/s (clockwise seen from above), with the tip's origin still.
    let (tilt_rate, turn_rate) = (0.1, -0.2);
    let (mut worst, mut held_from) = (0.0f64, None);
    let mut turned = Vec::new();
    let mut joint_limit_active = false;
    for i in 0..(7.0 / DT) as usize {
        let a = cup_axis(&arm);
        let away = Vector3::z().cross(&a).normalize();
        let w: Vector3<f64> = away * tilt_rate + Vector3::z() * turn_rate;
        arm.c
            .twist([0.0, 0.0, 0.0, w.x, w.y, w.z], TwistFrame::Base, arm.t)
            .unwrap();
        arm.tick();
        let theta = tilt(&arm);
        worst = worst.max(theta);
        if held_from.is_none() && theta > safety - 0.005 {
            held_from = Some(i);
        }
        turned.push((arm.t, azimuth(&arm), theta));
        joint_limit_active |= arm.c.output().active[..k].iter().any(|a| *a);
    }
    // Without the cone the cup would have tilted 0.7 rad, to 0.9; it stops at 0.5.
    let held_from = held_from.expect("the twist reaches the cone");
    assert!(
        worst <= safety + 1e-4 * (safety - activation),
        "θ reached {worst}, past the safety threshold {safety}"
    );
    // Held on the cone, not pushed back in, while the twist goes on...
    let (t_end, phi_end, theta_end) = *turned.last().unwrap();
    assert!(theta_end > safety - 0.01, "θ at the end {theta_end}");
    // ...and turning about the vertical at the commanded rate: the axis slides round the cone.
    let (t_held, phi_held, _) = turned[held_from + 50];
    let mut dphi = phi_end - phi_held;
    dphi -= (dphi / std::f64::consts::TAU).round() * std::f64::consts::TAU;
    let rate = dphi / (t_end - t_held);
    assert!(
        (rate - turn_rate).abs() < 0.05 * turn_rate.abs(),
        "turned at {rate} rad/s on the cone, commanded {turn_rate}"
    );
    // The tip's origin stayed where it was (the twist's linear part is 0).
    let drift = (arm.position() - p0).norm();
    assert!(drift < 0.001, "the tip moved {drift} m");
    assert!(
        arm.worst_step_ratio <= 1.0 + 1e-9,
        "{}",
        arm.worst_step_ratio
    );
    // The cone alone held it: no joint limit above it took part.
    assert!(!joint_limit_active, "a joint limit took part");
}

#[test]
fn the_cone_is_a_set_based_level_with_a_twin_towards_upright() {
    let cfg = cup();
    let h = &cfg.hierarchy;
    let k = h.index_of("cup_upright").unwrap();
    assert!(matches!(h.levels[k].role(), Role::SetBased(_)));
    let t = h.levels[k].thresholds().unwrap();
    assert_eq!(
        (t.physical_min(), t.physical_max()),
        (0.0, std::f64::consts::PI)
    );
    assert!(t.lower().is_none());
    let twin = h.index_of("cup_upright/twin").unwrap();
    assert_eq!(
        h.levels[twin].role(),
        &Role::Optimization { twin_of: Some(k) }
    );
    assert_eq!(
        h.levels[twin].target(),
        Some(setik::task::Target::Scalar(0.0))
    );
}

/// The cup configuration with its cone entry's `key: value` lines replaced by `lines`.
fn with_cone(lines: &[(&str, &str)]) -> Result<Config, Error> {
    let path = common::repo().join("config/jaco2_cup_upright.yaml");
    let mut text = std::fs::read_to_string(&path).unwrap();
    for (key, line) in lines {
        let at = text.find("task: orientation_cone").unwrap();
        let start = at + text[at..].find(&format!("    {key}:")).unwrap();
        let end = start + text[start..].find('\n').unwrap();
        text.replace_range(start..end, line);
    }
    setik::config::load_str(&text, "cup.yaml", path.parent().unwrap())
}

fn refused(lines: &[(&str, &str)], expect: &[&str]) {
    let e = with_cone(lines).expect_err("refused").to_string();
    for x in expect {
        assert!(e.contains(x), "{e:?} does not contain {x:?}");
    }
}

#[test]
fn bad_cone_entries_are_refused_naming_the_key_the_value_and_what_is_allowed() {
    refused(
        &[("axis", "    axis: [0, 0, 0]")],
        &["hierarchy[1].axis", "[0.0, 0.0, 0.0]", "not all 0"],
    );
    refused(
        &[("direction", "    direction: [0, .nan, 1]")],
        &["hierarchy[1].direction", "finite"],
    );
    refused(
        &[("direction", "    # no direction")],
        &["hierarchy[1].direction", "is required"],
    );
    // Past the physical range of an angle, [0, π].
    refused(
        &[
            ("safety_max", "    safety_max: 3.5"),
            ("activation_max", "    activation_max: 3.4"),
        ],
        &["hierarchy[1]", "3.5"],
    );
    // Another kind's key, and a key no kind has.
    refused(
        &[("axis", "    axis: [0, 1, 0]\n    links: [j2s7s300_link_7]")],
        &[
            "hierarchy[1].links",
            "does not apply to a orientation_cone task",
            "axis, direction",
        ],
    );
    refused(
        &[("axis", "    axis: [0, 1, 0]\n    apex: 1")],
        &[
            "hierarchy[1].apex",
            "unknown key for a orientation_cone task",
        ],
    );
    // As any set-based one-row task: no desired value.
    refused(
        &[("axis", "    axis: [0, 1, 0]\n    desired: 0.1")],
        &["hierarchy[1]", "desired"],
    );
}

#[test]
fn the_cones_thresholds_are_parameters_and_a_change_is_validated_whole() {
    let cfg = cup();
    let p = cfg.parameter("tasks.cup_upright.safety_max").unwrap();
    assert_eq!(p.value, Value::Double(0.5));
    let set = |pairs: &[(&str, f64)]| {
        let pairs: Vec<(String, Value)> = pairs
            .iter()
            .map(|(k, v)| (format!("tasks.cup_upright.{k}"), Value::Double(*v)))
            .collect();
        cfg.with_parameters(&pairs, Phase::Running)
    };
    let narrower = set(&[("safety_max", 0.3), ("activation_max", 0.25)]).unwrap();
    let k = narrower.hierarchy.index_of("cup_upright").unwrap();
    let t = narrower.hierarchy.levels[k].thresholds().unwrap();
    assert_eq!(t.upper().unwrap().safety, 0.3);
    // The activation threshold past the safety one is refused, naming both.
    let e = set(&[("activation_max", 0.6)]).unwrap_err().to_string();
    assert!(e.contains("activation_max") && e.contains("0.6"), "{e}");
}
