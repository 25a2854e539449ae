//! Shared fixtures for the integration tests: the models and a seeded sampler.
//!
//! Each test binary compiles this module separately and uses only part of it, hence the
//! `#[allow(dead_code)]` on every item. The crate's `unreachable_pub` lint (Cargo.toml) also
//! applies to test targets; these items are `pub` for the test files that `mod common;` them.
#![allow(unreachable_pub)]

pub mod rollouts;

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use setik::collision::{Capsule, Cuboid, Obstacle};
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

/// Forward kinematics at `q` into fresh data (`q` checked first).
#[allow(dead_code)]
pub fn fk(model: &Model, q: &[f64]) -> setik::model::Data {
    model.check_q(q).expect("valid q");
    let mut data = model.data();
    setik::model::forward_kinematics(model, &mut data, q);
    data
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

/// The default configuration with one parameter changed while running.
#[allow(dead_code)]
pub fn changed(
    cfg: &setik::config::Config,
    name: &str,
    value: setik::config::params::Value,
) -> setik::config::Config {
    cfg.with_parameters(
        &[(name.to_string(), value)],
        setik::config::params::Phase::Running,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The hierarchy of `cfg`, prepared for [`setik::controller::Controller::switch`].
#[allow(dead_code)]
pub fn prepared(cfg: &setik::config::Config) -> Box<setik::controller::Prepared> {
    use setik::controller::Prepared;
    Box::new(Prepared::new(cfg).unwrap())
}

/// A controller started at Home (one state at t = 0, one tick) with a waypoint 5 cm to the
/// side and 3 cm down queued; with its configuration and command, for a kinematic loop.
#[allow(dead_code)]
pub fn started_controller(
    cfg: &setik::config::Config,
) -> (setik::controller::Controller, Vec<f64>, Vec<f64>) {
    use setik::controller::Controller;
    let mut c = Controller::new(cfg).unwrap();
    let q = setik::simulation::JACO2_HOME.to_vec();
    let mut cmd = vec![0.0; q.len()];
    c.measurement(&q, 0.0).unwrap();
    c.tick(0.0, &mut cmd);
    let goal = setik::trajectory::Waypoint {
        position: c.output().tip.translation.vector + nalgebra::Vector3::new(0.0, 0.05, -0.03),
        orientation: None,
        hold_s: 0.0,
    };
    c.goal(&[goal], false).unwrap();
    (c, q, cmd)
}

/// A random obstacle: its YAML and the shape.
#[allow(dead_code)]
pub fn random_obstacle(
    rng: &mut SplitMix64,
    around: Vector3<f64>,
    spread: f64,
) -> (String, Obstacle) {
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.next_f64();
    let c = around + Vector3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)) * spread;
    let size = u(0.03, 0.08);
    let f = |v: Vector3<f64>| format!("[{}, {}, {}]", v.x, v.y, v.z);
    match u(0.0, 3.0) as usize {
        0 => (
            format!("{{shape: sphere, center: {}, radius: {size}}}", f(c)),
            Obstacle::Capsule(Capsule::sphere(c, size)),
        ),
        1 => {
            let half =
                Vector3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)).normalize() * u(0.03, 0.08);
            let (a, b) = (c - half, c + half);
            (
                format!(
                    "{{shape: capsule, from: {}, to: {}, radius: {size}}}",
                    f(a),
                    f(b)
                ),
                Obstacle::Capsule(Capsule { a, b, radius: size }),
            )
        }
        _ => {
            let half = Vector3::new(size, u(0.03, 0.08), u(0.03, 0.08));
            let pi = std::f64::consts::PI;
            let rpy = [u(-pi, pi), u(-1.5, 1.5), u(-pi, pi)];
            (
                format!(
                    "{{shape: box, center: {}, size: {}, rpy: {rpy:?}}}",
                    f(c),
                    f(half * 2.0)
                ),
                Obstacle::Cuboid(Cuboid {
                    pose: Isometry3::from_parts(
                        Translation3::from(c),
                        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
                    ),
                    half,
                }),
            )
        }
    }
}

/// The tick of the tests' arms [s]: the Jaco² driver's 100 Hz.
#[allow(dead_code)]
pub const DT: f64 = 0.01;

/// A kinematic arm under a controller at 100 Hz, as `setik simulate` runs one: the command
/// integrated by [`setik::sim::Integrator`] (the URDF's limits, no lag or delay), the state
/// measured every tick. Records the events with their times and the worst command change.
#[allow(dead_code)]
pub struct Arm {
    /// The controller.
    pub c: setik::controller::Controller,
    arm: setik::sim::Integrator,
    /// The last command [rad/s].
    pub cmd: Vec<f64>,
    /// The controller's time [s].
    pub t: f64,
    /// Every event so far, with its time.
    pub events: Vec<(f64, setik::controller::Event)>,
    /// Each tick's largest |Δq̇_i| over a_i·dt, worst so far (1 = at the limit).
    pub worst_step_ratio: f64,
    accel: Vec<f64>,
}

#[allow(dead_code)]
impl Arm {
    /// At Kinova's Home on `cfg`.
    pub fn new(cfg: &setik::config::Config) -> Self {
        Self::at(cfg, &setik::simulation::JACO2_HOME)
    }

    /// At `q0` on `cfg`: one state and one tick at t = 0.
    pub fn at(cfg: &setik::config::Config, q0: &[f64]) -> Self {
        let mut c = setik::controller::Controller::new(cfg).unwrap();
        let mut cmd = vec![0.0; q0.len()];
        c.measurement(q0, 0.0).unwrap();
        c.tick(0.0, &mut cmd);
        Self::with(cfg, c, q0, cmd)
    }

    /// [`started_controller`]'s: at Home, its waypoint queued.
    pub fn started(cfg: &setik::config::Config) -> Self {
        let (c, q, cmd) = started_controller(cfg);
        Self::with(cfg, c, &q, cmd)
    }

    /// Controller `c` of `cfg`, ticked at t = 0 with the arm at `q0`, and its command `cmd`.
    fn with(
        cfg: &setik::config::Config,
        c: setik::controller::Controller,
        q0: &[f64],
        cmd: Vec<f64>,
    ) -> Self {
        let arm = setik::sim::Integrator::new(
            &cfg.model,
            &cfg.params.velocity_limits,
            q0,
            setik::sim::IntegratorOptions::default(),
        )
        .unwrap();
        let accel = cfg
            .node
            .max_joint_acceleration
            .clone()
            .unwrap_or(vec![f64::INFINITY; q0.len()]);
        Self {
            c,
            arm,
            cmd,
            t: 0.0,
            events: vec![],
            worst_step_ratio: 0.0,
            accel,
        }
    }

    /// The configuration.
    pub fn q(&self) -> &[f64] {
        self.arm.q()
    }

    /// One tick: the last command over [`DT`], the state measured, the controller ticked.
    pub fn tick(&mut self) -> Option<setik::controller::Event> {
        self.arm.step(&self.cmd, DT);
        self.t += DT;
        self.c.measurement(self.arm.q(), self.t).unwrap();
        let before = self.cmd.clone();
        let event = self.c.tick(self.t, &mut self.cmd);
        for ((c, b), a) in self.cmd.iter().zip(&before).zip(&self.accel) {
            self.worst_step_ratio = self.worst_step_ratio.max((c - b).abs() / (a * DT));
        }
        if let Some(e) = &event {
            self.events.push((self.t, e.clone()));
        }
        event
    }

    /// Tick for `seconds`; the events on the way.
    pub fn run(&mut self, seconds: f64) -> Vec<setik::controller::Event> {
        let ticks = (seconds / DT).round() as usize;
        (0..ticks).filter_map(|_| self.tick()).collect()
    }

    /// The tip pose.
    pub fn tip(&self) -> Isometry3<f64> {
        self.c.output().tip
    }

    /// The tip position.
    pub fn position(&self) -> Vector3<f64> {
        self.tip().translation.vector
    }

    /// The fastest joint's command [rad/s].
    pub fn fastest_joint(&self) -> f64 {
        self.cmd.iter().map(|v| v.abs()).fold(0.0, f64::max)
    }

    /// Whether an event so far is one `f` names.
    pub fn has(&self, f: impl Fn(&setik::controller::Event) -> bool) -> bool {
        self.events.iter().any(|(_, e)| f(e))
    }
}
