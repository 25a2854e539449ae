//! `setik init` on four public arms (tests/fixtures/arms/README.md): the Franka Panda, the
//! UR5e, the Kinova Gen3 and the Jaco², from their vendors' URDFs and meshes. Each generated
//! configuration loads as `setik check` loads it, its bodies enclose every vertex of the
//! geometry they were fitted to, and random closed-loop runs through `setik simulate` keep every
//! safety threshold (no unforced pass) and every body out of another (no penetration).
//!
//! `SETIK_INIT_ROLLOUTS=1000 cargo test --release --test init -- --nocapture` is the long run
//! docs/collisions.md quotes; CI runs fewer.

mod common;

use std::path::PathBuf;

use common::rollouts::{median, rollout_count, rollouts, Batch, Plan, Start};
use setik::config::Config;
use setik::init::{init, Generated, InitError, InitOptions, Packages};

/// An arm of tests/fixtures/arms (its files; `common::Arm` is the simulated arm).
struct ArmFixture {
    dir: &'static str,
    package: &'static str,
    base: &'static str,
    tip: &'static str,
    /// `--max-joint-acceleration`, where the vendor's files give none.
    acceleration: Option<&'static [f64]>,
    /// `--joint-limits`, where the vendor has a ros2_control one.
    joint_limits: bool,
}

/// The Panda: Franka's datasheet accelerations are not in its description; 10 rad/s² for all
/// (below its published 15 for joint 1).
const PANDA: ArmFixture = ArmFixture {
    dir: "panda",
    package: "franka_description",
    base: "fer_link0",
    tip: "fer_link8",
    acceleration: Some(&[10.0]),
    joint_limits: false,
};
/// The UR5e: its joint_limits.yaml has no acceleration limits, so init's default.
const UR5E: ArmFixture = ArmFixture {
    dir: "ur5e",
    package: "ur_description",
    base: "base_link",
    tip: "tool0",
    acceleration: None,
    joint_limits: true,
};
/// The Gen3: Kinova's MoveIt joint_limits.yaml (8.6 rad/s²).
const GEN3: ArmFixture = ArmFixture {
    dir: "gen3",
    package: "kortex_description",
    base: "base_link",
    tip: "end_effector_link",
    acceleration: None,
    joint_limits: true,
};
/// The Jaco²: the hand-made default's accelerations (config/jaco2_default.yaml says why).
const JACO2: ArmFixture = ArmFixture {
    dir: "jaco2",
    package: "kinova_description",
    base: "j2s7s300_link_base",
    tip: "j2s7s300_end_effector",
    acceleration: Some(&[4.0, 4.0, 4.0, 4.0, 6.0, 6.0, 6.0]),
    joint_limits: false,
};

const ARMS: [&ArmFixture; 4] = [&PANDA, &UR5E, &GEN3, &JACO2];

fn fixture(arm: &ArmFixture) -> PathBuf {
    common::repo().join("tests/fixtures/arms").join(arm.dir)
}

fn options(arm: &ArmFixture) -> InitOptions {
    let dir = fixture(arm);
    let mut o = InitOptions::new(dir.join(format!("{}.urdf", arm.dir)), arm.base, arm.tip);
    o.packages = Packages {
        given: vec![(arm.package.to_string(), dir.join(arm.package))],
        ament_prefixes: vec![],
    };
    o.max_joint_acceleration = arm.acceleration.map(<[f64]>::to_vec);
    o.joint_limits = arm.joint_limits.then(|| dir.join("joint_limits.yaml"));
    o
}

/// `setik init --out target/init/<arm>.yaml`, then the file loaded as `setik check` loads it.
fn generated(arm: &ArmFixture) -> (Generated, Config) {
    let out = common::repo().join("target/init");
    std::fs::create_dir_all(&out).unwrap();
    let mut o = options(arm);
    o.out_dir = Some(out.clone());
    let g = init(&o).unwrap_or_else(|e| panic!("{}: {e}", arm.dir));
    let path = out.join(format!("{}.yaml", arm.dir));
    // Written aside and renamed: tests run in parallel, and one must not read the file while
    // another is writing it.
    let aside = out.join(format!(
        "{}.yaml.{:?}",
        arm.dir,
        std::thread::current().id()
    ));
    std::fs::write(&aside, &g.yaml).unwrap();
    std::fs::rename(&aside, &path).unwrap();
    let cfg = setik::config::load_path(&path)
        .unwrap_or_else(|e| panic!("{}: {e}\n{}", path.display(), g.yaml));
    (g, cfg)
}

#[test]
fn every_generated_configuration_loads_with_its_bodies_pairs_and_home() {
    let default = setik::config::load_default().unwrap();
    for arm in ARMS {
        let (g, cfg) = generated(arm);
        assert!(!g.bodies.is_empty(), "{}", arm.dir);
        // The solver settings are the embedded default's, at the rate init was given.
        let (p, d) = (&cfg.params, &default.params);
        assert_eq!(
            (
                p.composition,
                p.compensate_under_safety,
                p.damping,
                p.max_in_band
            ),
            (
                d.composition,
                d.compensate_under_safety,
                d.damping,
                d.max_in_band
            ),
            "{}",
            arm.dir
        );
        assert_eq!(cfg.timing.rate_hz, options(arm).rate_hz, "{}", arm.dir);
        assert_eq!(
            cfg.timing.state_timeout_ms, default.timing.state_timeout_ms,
            "{}",
            arm.dir
        );
        let sc = cfg
            .hierarchy
            .index_of("self_collision")
            .map(|k| cfg.hierarchy.levels[k].name().to_string());
        assert_eq!(sc.is_some(), !g.pairs.is_empty(), "{}", arm.dir);
        assert_eq!(
            cfg.home, g.home,
            "{}: robot.home is the chosen home",
            arm.dir
        );
        // The home: every limited joint inside its activation thresholds, no task in its band.
        let mut c = setik::controller::Controller::new(&cfg).unwrap();
        let mut cmd = vec![0.0; cfg.model.dof()];
        c.measurement(&cfg.home, 0.0).unwrap();
        c.tick(0.0, &mut cmd);
        let in_band: Vec<_> = cfg
            .hierarchy
            .levels
            .iter()
            .zip(&c.output().in_band)
            .filter(|(_, b)| **b)
            .map(|(l, _)| l.name().to_string())
            .collect();
        assert!(
            in_band.is_empty(),
            "{}: in band at home: {in_band:?}",
            arm.dir
        );
        // A chain without redundancy (the UR5e) gets no twins: they would only leak through the
        // damped inverse into the pose; a redundant one gets one per safety entry.
        let twins = cfg
            .hierarchy
            .levels
            .iter()
            .filter(|l| {
                matches!(
                    l.role(),
                    setik::hierarchy::Role::Optimization { twin_of: Some(_) }
                )
            })
            .count();
        assert_eq!(twins > 0, cfg.model.dof() > 6, "{}: {twins} twins", arm.dir);
        // Continuous joints are left out of the joint limits, and say how to add them.
        for j in cfg
            .model
            .joints
            .iter()
            .filter(|j| j.kind == setik::model::JointKind::Continuous)
        {
            assert!(cfg
                .hierarchy
                .index_of(&format!("joint_limits/{}", j.name))
                .is_none());
            assert!(
                g.yaml.contains(&format!("{} is continuous", j.name)),
                "{}",
                j.name
            );
        }
        println!(
            "{}: {} bodies, {} pairs, {} limited joints, w thresholds {:?}, home {:?}",
            arm.dir,
            g.bodies.len(),
            g.pairs.len(),
            g.joints.len(),
            g.manipulability,
            g.home
        );
    }
}

/// Each body, as the loaded configuration has it (padded, in its moving frame), holds every
/// vertex of the mesh (or every corner of the box) it was fitted to, less the padding: the
/// radius written is the geometry's own.
#[test]
fn the_written_bodies_enclose_every_vertex_of_the_geometry() {
    for arm in ARMS {
        let (g, cfg) = generated(arm);
        let mut vertices = 0;
        for b in &g.bodies {
            let l = cfg.model.chain_link(&b.link).unwrap();
            let bodies: Vec<_> = cfg
                .collision
                .bodies
                .iter()
                .filter(|c| c.link == b.link)
                .collect();
            assert!(!bodies.is_empty(), "{}: no body on {}", arm.dir, b.link);
            for p in &b.points {
                let p = l.frame_from_link.transform_point(&(*p).into()).coords;
                let inside = bodies.iter().any(|c| {
                    let cap = c.local;
                    let ab = cap.b - cap.a;
                    let t = if ab.norm_squared() > 0.0 {
                        ((p - cap.a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    (p - cap.axis_point(t)).norm() <= cap.radius - g.padding + 1e-9
                });
                assert!(
                    inside,
                    "{}: a vertex of {} ({}) at {p:?} is outside its bodies",
                    arm.dir, b.link, b.source
                );
                vertices += 1;
            }
        }
        println!("{}: {vertices} vertices enclosed", arm.dir);
        assert!(
            vertices > 1000,
            "{}: the meshes were read ({vertices} vertices)",
            arm.dir
        );
    }
}

/// An independent oracle for the mesh reading and the fit: the Jaco²'s hand-made capsules
/// (config/jaco2_default.yaml) were measured over Kinova's STL meshes of the same links, with
/// their actuator rings, and checked to enclose them (tests/collision_model_check.py). The
/// capsules fitted here to the COLLADA meshes are no larger than those (the rings, in the
/// hand-made ones and not in the URDF's collision, and the hand-made axes, joint to joint and
/// not the mesh's own, make the difference), and no thinner than the actuator shells measured
/// there: Ø82.6 mm for joints 1-4, Ø63 mm for 5-7.
#[test]
fn the_jaco2_capsules_fitted_to_kinovas_meshes_are_no_larger_than_the_hand_measured_ones() {
    let (g, _) = generated(&JACO2);
    let hand = setik::config::load_default().unwrap();
    let padding = 0.01;
    for k in 1..=6 {
        let link = format!("j2s7s300_link_{k}");
        let volume = |c: &setik::collision::Capsule, pad: f64| {
            let r = c.radius - pad;
            std::f64::consts::PI * r * r * ((c.b - c.a).norm() + 4.0 / 3.0 * r)
        };
        let fitted: f64 = g
            .bodies
            .iter()
            .filter(|b| b.link == link)
            .map(|b| volume(&b.capsule, 0.0))
            .sum();
        let made: f64 = hand
            .collision
            .bodies
            .iter()
            .filter(|b| b.link == link)
            .map(|b| volume(&b.local, padding))
            .sum();
        let radius = g
            .bodies
            .iter()
            .filter(|b| b.link == link)
            .map(|b| b.capsule.radius)
            .fold(0.0, f64::max);
        println!(
            "{link}: fitted {:.3} l (r {radius:.4}), hand-made {:.3} l",
            fitted * 1e3,
            made * 1e3
        );
        assert!(
            fitted <= made,
            "{link}: fitted {fitted} m³ > hand-made {made} m³"
        );
        let shell = if k <= 4 { 0.0826 / 2.0 } else { 0.063 / 2.0 };
        assert!(
            (shell..=0.056).contains(&radius),
            "{link}: fitted radius {radius}, shell {shell}"
        );
    }
}

/// From the arm's home, as `setik simulate` starts, to far reachable poses at 0.03–0.3 m/s.
const FROM_HOME: Plan = Plan {
    speeds: (0.03, 0.3),
    scene: None,
    start: Start::Home,
};

/// The rollouts of one arm: from its home, as `setik simulate` starts, three far reachable
/// poses (the tips of random configurations) at 0.03–0.3 m/s.
fn rolled(cfg: &Config, seed: u64) -> Batch {
    let n = rollout_count("SETIK_INIT_ROLLOUTS", 24);
    rollouts(cfg, n, seed, FROM_HOME)
}

#[test]
fn random_rollouts_of_every_generated_configuration_keep_every_threshold() {
    // SETIK_INIT_ARMS=gen3,jaco2: those arms alone.
    let only = std::env::var("SETIK_INIT_ARMS").unwrap_or_default();
    for (k, arm) in ARMS.iter().enumerate() {
        if !only.is_empty() && !only.split(',').any(|a| a == arm.dir) {
            continue;
        }
        let (_, cfg) = generated(arm);
        let t = std::time::Instant::now();
        let b = rolled(&cfg, 20_000 + 1000 * k as u64);
        println!(
            "{}: {} runs in {:.1} s",
            arm.dir,
            b.runs,
            t.elapsed().as_secs_f64()
        );
        println!("{}: {b:#?}", arm.dir);
        // The safety issue's definition: no pass that neither the tasks above nor braking
        // forced, and no body inside another (the table is off, no obstacle is placed).
        assert_eq!(b.unforced, 0, "{}: {b:#?}", arm.dir);
        assert_eq!(b.penetrations, 0, "{}: {b:#?}", arm.dir);
        assert_eq!(b.physical, 0, "{}: {b:#?}", arm.dir);
        assert_eq!(b.step_errors, 0, "{}: {b:#?}", arm.dir);
        assert!(b.worst_step_ratio <= 1.0 + 1e-9, "{}: {b:#?}", arm.dir);
    }
}

/// Run `run` of the UR5e's rollouts in `random_rollouts_of_every_generated_…` (seed 21000 + run).
fn ur5e_run(run: usize) -> Batch {
    let (_, cfg) = generated(&UR5E);
    common::rollouts::rollouts_from(&cfg, run..run + 1, 21_000, FROM_HOME)
}

/// A regression run of the UR5e (run 312 of `random_rollouts_of_every_generated_…`, seed
/// 21312): the elbow at its 3.14 rad/s brings the forearm and the wrist together at 6 mm a tick
/// while the closest self-collision pair moves away. The second pair, 3 cm beyond, weighed 5 %
/// in the soft minimum, so the task's row showed no approach and the braking envelope looked
/// ahead only once the pair was inside its 6.6 cm braking distance: 2.2 cm through the padded
/// bodies. The look-ahead now runs wherever the fastest a pair can close, over the brake,
/// reaches the band (`Distance::closing_speed_bound`), and brakes in time.
#[test]
fn a_second_self_collision_pair_closing_fast_is_braked_for_in_time() {
    let b = ur5e_run(312);
    let closest = b.closest_safety["self_collision"];
    assert_eq!(b.penetrations, 0, "{b:#?}");
    assert!(closest > -1e-3, "self_collision {closest} past σ_s: {b:#?}");
}

/// A regression run of the UR5e (run 746 of `random_rollouts_of_every_generated_…`, seed
/// 21746): an unreachable pose stretches the elbow out at 3 rad/s towards its singularity. A
/// 6-joint arm's w is |det J|, with a kink there; the brake's path ended past the singularity,
/// where w is positive again, so the look-ahead saw nothing and w went from 0.02 to 2·10⁻⁶
/// against σ_s = 4.8·10⁻⁴, a pass forced by braking for 2.4 s. The look-ahead now takes w with
/// the sign of det J relative to the step's (`solver/probe.rs`), and brakes in time.
#[test]
fn a_six_joint_arm_braking_across_its_elbow_singularity_is_braked_for_in_time() {
    let b = ur5e_run(746);
    let closest = b.closest_safety["manipulability"];
    assert_eq!(b.braking, 0, "{b:#?}");
    assert_eq!(b.unforced, 0, "{b:#?}");
    // σ_s is 4.8e-4: the envelope's slack (10⁻⁴ of the band) and no more.
    assert!(closest > -1e-7, "manipulability {closest} past σ_s: {b:#?}");
}

/// The sign the look-ahead gives w by: det J changes sign across the UR5e's elbow singularity
/// and w = |det J| on both sides; a redundant arm's J has no determinant, and no side.
#[test]
fn the_side_of_the_singularity_is_the_sign_of_det_j_for_a_square_jacobian_alone() {
    use setik::model::forward_kinematics;
    use setik::task::manipulability::{singularity_side, value};
    use setik::task::ManipulabilityRows::{Pose, Position};
    let (_, cfg) = generated(&UR5E);
    let m = &cfg.model;
    let elbow = m
        .joints
        .iter()
        .position(|j| j.name == "elbow_joint")
        .unwrap();
    let mut data = m.data();
    let side = |data: &mut setik::model::Data, e: f64| {
        let mut q = cfg.home.clone();
        q[elbow] = e;
        forward_kinematics(m, data, &q);
        (singularity_side(data, Pose), value(data, Pose))
    };
    let (bent, w_bent) = side(&mut data, 0.05);
    let (other, w_other) = side(&mut data, -0.05);
    assert!(bent.is_some() && other.is_some());
    assert_ne!(
        bent, other,
        "det J keeps its sign across the elbow singularity"
    );
    // w is symmetric about the straight elbow to first order, and positive on both sides.
    assert!(w_bent > 0.0 && w_other > 0.0);
    assert!(
        (w_bent - w_other).abs() < 0.1 * w_bent,
        "{w_bent} vs {w_other}"
    );
    // Position rows of a 6-joint arm, and any rows of the 7-joint Jaco², are not square.
    assert_eq!(singularity_side(&data, Position), None);
    let (_, jaco) = generated(&JACO2);
    let mut jd = jaco.model.data();
    forward_kinematics(&jaco.model, &mut jd, &jaco.home);
    assert_eq!(singularity_side(&jd, Pose), None);
}

/// The generated Jaco² configuration against the hand-made default on the same runs: the same
/// start (Kinova's Home) and the same waypoints (the seeds draw them from the same chain). Both
/// keep every threshold; the generated one tracks as well (its median RMS error within 10 %).
#[test]
fn the_generated_jaco2_does_as_well_as_the_hand_made_default_on_the_same_rollouts() {
    let (_, generated) = generated(&JACO2);
    let hand = setik::config::load_default().unwrap();
    let n = rollout_count("SETIK_INIT_ROLLOUTS", 24);
    let plan = Plan {
        speeds: (0.03, 0.3),
        scene: None,
        start: Start::At(&setik::simulation::JACO2_HOME),
    };
    let g = rollouts(&generated, n, 24_000, plan);
    let h = rollouts(&hand, n, 24_000, plan);
    let (mg, mh) = (median(&g.rms_tracking.0), median(&h.rms_tracking.0));
    println!(
        "{n} runs from Home: generated: unforced {}, braking {}, penetrations {}, median RMS {:.2} mm, activations {:?}; \
         hand-made: unforced {}, braking {}, penetrations {}, median RMS {:.2} mm, activations {:?}",
        g.unforced, g.braking, g.penetrations, mg * 1e3, g.activated, h.unforced, h.braking, h.penetrations, mh * 1e3, h.activated
    );
    assert_eq!(
        g.unforced + g.penetrations + g.physical + g.step_errors,
        0,
        "{g:#?}"
    );
    assert_eq!(
        h.unforced + h.penetrations + h.physical + h.step_errors,
        0,
        "{h:#?}"
    );
    assert!(
        mg <= 1.1 * mh,
        "generated median RMS {mg} m against the hand-made {mh} m"
    );
}

#[test]
fn errors_name_the_link_the_file_and_what_to_do() {
    // A package not found.
    let mut o = options(&PANDA);
    o.packages = Packages::default();
    let e = init(&o).unwrap_err().to_string();
    assert!(
        e.contains("fer_link0") && e.contains("franka_description") && e.contains("--package"),
        "{e}"
    );
    // A mesh that cannot be read.
    let dir = common::repo().join("target/init_errors");
    std::fs::create_dir_all(dir.join("franka_description/meshes/robot_arms/fer/collision"))
        .unwrap();
    let src = fixture(&PANDA).join("franka_description/meshes/robot_arms/fer/collision");
    for f in std::fs::read_dir(&src).unwrap() {
        let f = f.unwrap();
        std::fs::copy(
            f.path(),
            dir.join("franka_description/meshes/robot_arms/fer/collision")
                .join(f.file_name()),
        )
        .unwrap();
    }
    std::fs::write(
        dir.join("franka_description/meshes/robot_arms/fer/collision/link3.stl"),
        b"solid broken\nfacet normal",
    )
    .unwrap();
    let mut o = options(&PANDA);
    o.packages.given = vec![("franka_description".into(), dir.join("franka_description"))];
    let e = init(&o).unwrap_err();
    assert!(matches!(e, InitError::Mesh { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("fer_link3") && e.contains("link3.stl") && e.contains("<collision> primitive"),
        "{e}"
    );
    // A link without geometry.
    let urdf = std::fs::read_to_string(fixture(&PANDA).join("panda.urdf")).unwrap();
    let start = urdf.find("<link name=\"fer_link4\">").unwrap();
    let end = start + urdf[start..].find("</link>").unwrap() + "</link>".len();
    let bare = format!(
        "{}<link name=\"fer_link4\"/>{}",
        &urdf[..start],
        &urdf[end..]
    );
    let path = dir.join("bare.urdf");
    std::fs::write(&path, &bare).unwrap();
    let mut o = options(&PANDA);
    o.urdf = path.clone();
    let e = init(&o).unwrap_err().to_string();
    assert!(
        e.contains("fer_link4") && e.contains("bare.urdf") && e.contains("--skip-link fer_link4"),
        "{e}"
    );
    o.skip_links = vec!["fer_link4".into()];
    assert!(init(&o).is_ok(), "--skip-link leaves it bare on purpose");
    // A floating joint on the chain.
    let floating = urdf.replacen(
        "<joint name=\"fer_joint4\" type=\"revolute\">",
        "<joint name=\"fer_joint4\" type=\"floating\">",
        1,
    );
    assert_ne!(floating, urdf);
    let path = dir.join("floating.urdf");
    std::fs::write(&path, &floating).unwrap();
    let mut o = options(&PANDA);
    o.urdf = path;
    let e = init(&o).unwrap_err().to_string();
    assert!(
        e.contains("fer_joint4") && e.contains("floating") && e.contains("floating.urdf"),
        "{e}"
    );
    // A count of accelerations that fits no chain.
    let mut o = options(&PANDA);
    o.max_joint_acceleration = Some(vec![1.0, 2.0]);
    let e = init(&o).unwrap_err().to_string();
    assert!(
        e.contains("--max-joint-acceleration") && e.contains("fer_joint7"),
        "{e}"
    );
}

/// `setik init` → `setik check` from the command line, as a user runs them.
#[test]
fn the_command_line_writes_a_file_setik_check_accepts() {
    let dir = fixture(&UR5E);
    let out = common::repo().join("target/init_cli/ur5e.yaml");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let setik = env!("CARGO_BIN_EXE_setik");
    let run = std::process::Command::new(setik)
        .args(["init", "--urdf"])
        .arg(dir.join("ur5e.urdf"))
        .args([
            "--base",
            "base_link",
            "--tip",
            "tool0",
            "--force",
            "--package",
        ])
        .arg(format!(
            "ur_description={}",
            dir.join("ur_description").display()
        ))
        .arg("--joint-limits")
        .arg(dir.join("joint_limits.yaml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let check = std::process::Command::new(setik)
        .arg("check")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(
        text.contains("self_collision") && text.contains("shoulder_pan_joint"),
        "{text}"
    );
}

/// `setik demo --config` on a generated configuration: the node and the loopback over DDS (run
/// under ../shared/netns-run, as the whole suite is), the case-1 square from the arm's home,
/// every waypoint reached.
/// `setik check | head -3`: the reader is gone before setik writes. Rust ignores SIGPIPE, so
/// the write fails with EPIPE, on which `println!` panics; the commands end quietly with
/// success instead. The pipe's read end is closed before the command starts, so every write
/// meets it.
#[test]
fn a_command_whose_reader_has_gone_ends_quietly() {
    let dir = fixture(&PANDA);
    let commands: [Vec<std::ffi::OsString>; 2] = [
        vec!["check".into()],
        vec![
            "init".into(),
            "--urdf".into(),
            dir.join("panda.urdf").into(),
            "--base".into(),
            "fer_link0".into(),
            "--tip".into(),
            "fer_link8".into(),
            "--samples".into(),
            "200".into(),
            "--package".into(),
            format!(
                "franka_description={}",
                dir.join("franka_description").display()
            )
            .into(),
        ],
    ];
    for args in commands {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_setik"))
            .args(&args)
            .stdout(writer)
            .stderr(std::process::Stdio::piped())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{args:?}: {:?}\n{err}", run.status);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// `setik demo --config FILE` on each generated configuration: the square in front of the
/// arm's home, its four corners reached, the tracking figure printed. The four run at once,
/// each on a DDS domain of its own (the demo takes it from its process id).
#[test]
fn the_demo_runs_the_square_from_a_generated_home() {
    let files: Vec<PathBuf> = ARMS
        .iter()
        .map(|arm| {
            let _ = generated(arm);
            common::repo().join(format!("target/init/{}.yaml", arm.dir))
        })
        .collect();
    let runs: Vec<_> = files
        .iter()
        .map(|f| {
            std::process::Command::new(env!("CARGO_BIN_EXE_setik"))
                .args(["demo", "--timeout", "60", "--config"])
                .arg(f)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (run, arm) in runs.into_iter().zip(ARMS) {
        let out = run.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let dir = arm.dir;
        assert!(
            out.status.success(),
            "{dir}: {text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(text.matches("reached").count(), 4, "{dir}: {text}");
        let rms: f64 = text
            .split("tracking over the square: RMS ")
            .nth(1)
            .and_then(|r| r.split(" mm").next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{dir}: no tracking figure: {text}"));
        println!("{dir}: the demo's square at RMS {rms} mm");
        assert!(rms < 2.0, "{dir}: RMS {rms} mm over the square");
    }
}
