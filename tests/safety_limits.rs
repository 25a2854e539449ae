//! Safety thresholds under the acceleration limit (issue 17), through `setik simulate`, so
//! through the node's own `Controller`: the braking envelope (`src/controller/limits.rs`) keeps
//! every set-based task's safety threshold while the command never changes by more than a·dt.
//!
//! `SETIK_ROLLOUTS=10000 cargo test --release --test safety_limits -- --nocapture` is the long
//! run docs/reliability.md quotes; CI runs 200.

mod common;

use common::rollouts::{at_start, held, rollout_count, rollouts, worst_step_ratio, Plan, Start};

/// Issue 17's rollouts: waypoints at 0.03–0.3 m/s, starts with w ≥ 0.007, no obstacles.
const ISSUE_17: Plan = Plan {
    speeds: (0.03, 0.3),
    scene: None,
    start: Start::Fair { min_w: 0.007 },
};

use setik::config::waypoints::WaypointFile;
use setik::config::{Config, SplitMix64};
use setik::controller::Controller;
use setik::simulation::{simulate, SimOptions};

/// Issue 17's reproducer: joint 4 reaches its activation threshold at its velocity limit.
fn reproducer() -> WaypointFile {
    WaypointFile::load(&common::repo().join("tests/fixtures/joint4_braking_waypoints.yaml"))
        .expect("the reproducer's waypoints")
}

#[test]
fn the_reproducer_holds_joint_4_at_its_safety_threshold_within_the_acceleration_limit() {
    let cfg = setik::config::load_default().unwrap();
    let rec = simulate(&cfg, &reproducer(), SimOptions::default(), |_| {}).unwrap();
    let s = &rec.summary;
    let th = cfg.hierarchy.levels[cfg
        .hierarchy
        .index_of("joint_limits/j2s7s300_joint_4")
        .unwrap()]
    .thresholds()
    .copied()
    .unwrap();
    let safety = th.lower().unwrap().safety;
    let q4 = rec.column("q.j2s7s300_joint_4").unwrap();
    let min_q4 = q4.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        s.activations["joint_limits/j2s7s300_joint_4"] > 0,
        "the reproducer must reach joint 4's band: {s:?}"
    );
    // Before the envelope: 0.5521, 0.0215 rad past.
    assert!(
        min_q4 >= safety - 1e-5,
        "q4 reached {min_q4}, safety threshold {safety}"
    );
    // Joint 4's approach and hold (it reaches its band at 8.2 s) is braked within a·dt, and so
    // is the rest of the run, where the hand slides along the table.
    let ratio = worst_step_ratio(&rec, &cfg);
    assert!(ratio <= 1.0 + 1e-9, "a command step of {ratio} × a·dt");
    assert_eq!(s.step_errors, 0);
    assert!(
        s.envelope_ticks > 0,
        "the envelope braked before the band: {s:?}"
    );
}

/// Random closed-loop runs of the embedded default at 0.03–0.3 m/s (issue 17's "done when"): no
/// safety threshold of any kind passed unless the tasks above force it, none forced by braking
/// (none can be, with no obstacles and fair starts), no physical limit passed, no solver error,
/// and the command within a·dt on every tick (docs/how-it-works.md, "The acceleration limit
/// and the braking envelope").
#[test]
fn random_rollouts_of_the_default_keep_every_safety_threshold_within_the_acceleration_limit() {
    let cfg = setik::config::load_default().unwrap();
    let b = rollouts(&cfg, rollout_count("SETIK_ROLLOUTS", 200), 17_000, ISSUE_17);
    held(&b);
}

/// A sphere dropped inside the hand's braking distance: the hand moves at the default's twist
/// speed towards where a sphere appears, so close (0.3 mm inside the live obstacle task's
/// safety threshold) that no command within the acceleration limit can keep it. (Just outside
/// it the envelope steers round: 0.3 mm outside, the hand stops 1 µm from σ_s.) The pass is
/// reported as forced by braking (`Controller::braking_pass`, naming the level), and σ goes
/// past σ_s by no more than predicted. Nothing penetrates.
#[test]
fn a_sphere_dropped_inside_the_braking_distance_is_a_forced_pass_no_deeper_than_predicted() {
    use nalgebra::Vector3;
    use setik::collision::{Capsule, Obstacle, ObstacleSet};
    use setik::servo::TwistFrame;

    const DT: f64 = 0.01;
    let cfg = setik::config::load_default().unwrap();
    let level = cfg
        .hierarchy
        .index_of("obstacles")
        .expect("the live obstacle task");
    let safety = cfg.hierarchy.levels[level]
        .thresholds()
        .and_then(|t| t.lower())
        .unwrap()
        .safety;
    let speed = cfg.node.limits.linear_speed;
    let twist = [0.0, speed, 0.0, 0.0, 0.0, 0.0];
    let radius = 0.03;
    // σ of the live obstacle task at `q` with a sphere at `center`, from a controller of its own.
    let sigma = |q: &[f64], center: Vector3<f64>| {
        let mut probe = Controller::new(&cfg).unwrap();
        let mut cmd = vec![0.0; q.len()];
        let mut set = ObstacleSet::with_capacity(cfg.collision.max_obstacles);
        set.copy_from(&[Obstacle::Capsule(Capsule::sphere(center, radius))])
            .unwrap();
        probe.set_obstacles(&mut set).unwrap();
        probe.measurement(q, 0.0).unwrap();
        probe.tick(0.0, &mut cmd);
        probe.output().value[level]
    };

    // The hand at full twist speed along +y, from Home.
    let mut c = Controller::new(&cfg).unwrap();
    let mut q = setik::simulation::JACO2_HOME.to_vec();
    let mut cmd = vec![0.0; 7];
    let mut t = 0.0;
    c.measurement(&q, t).unwrap();
    c.tick(t, &mut cmd);
    let step = |c: &mut Controller, q: &mut Vec<f64>, cmd: &mut Vec<f64>, t: &mut f64| {
        for (qi, v) in q.iter_mut().zip(cmd.iter()) {
            *qi += v * DT;
        }
        *t += DT;
        c.measurement(q, *t).unwrap();
        let _ = c.twist(twist, TwistFrame::Base, *t);
        c.tick(*t, cmd);
    };
    for _ in 0..150 {
        step(&mut c, &mut q, &mut cmd, &mut t);
    }
    // Where the sphere goes: ahead of the tip along y, moved until σ is 0.3 mm inside σ_s
    // (σ moves with the sphere almost one for one along the closest pair's normal).
    // Placed for the state of the next tick, the first that sees it.
    let tip = c.output().tip.translation.vector;
    let next: Vec<f64> = q.iter().zip(&cmd).map(|(q, v)| q + v * DT).collect();
    let mut center = tip + Vector3::new(0.0, 0.2, 0.0);
    for _ in 0..6 {
        let s = sigma(&next, center);
        center.y -= s - (safety - 3e-4);
    }
    let start = sigma(&next, center);
    assert!(
        (start - safety + 3e-4).abs() < 5e-5,
        "placed at σ = {start}"
    );
    let mut set = ObstacleSet::with_capacity(cfg.collision.max_obstacles);
    set.copy_from(&[Obstacle::Capsule(Capsule::sphere(center, radius))])
        .unwrap();
    c.set_obstacles(&mut set).unwrap();

    let mut predicted = 0.0f64;
    let mut reported = 0;
    let mut lowest = f64::INFINITY;
    for _ in 0..300 {
        step(&mut c, &mut q, &mut cmd, &mut t);
        let sigma = c.output().value[level];
        lowest = lowest.min(sigma);
        assert!(
            sigma >= safety || c.braking_pass().is_some(),
            "σ − σ_s = {} mm at {t} s without a forced pass",
            (sigma - safety) * 1e3
        );
        if let Some(b) = c.braking_pass() {
            assert_eq!(b.level, level, "the pass names the live obstacle task");
            predicted = predicted.max(b.predicted_past);
            reported += 1;
        }
    }
    println!(
        "sphere at σ − σ_s = −0.3 mm, the hand at {speed} m/s: lowest σ − σ_s {:.3} mm, braking predicted {:.3} mm past, reported on {reported} ticks",
        (lowest - safety) * 1e3,
        predicted * 1e3
    );
    assert!(reported > 0, "the pass is reported as forced by braking");
    assert!(predicted > 0.0);
    assert!(
        lowest >= safety - predicted - 1e-5,
        "σ went {} mm past σ_s, more than the {} mm the brake predicted",
        (safety - lowest) * 1e3,
        predicted * 1e3
    );
    assert!(lowest > 0.0, "no contact with the padded bodies");
}

/// Issue 17: where an rclpy robot's arm had drifted in the null space while it waited 5 s at
/// Home (before `idle_null_space: hold`), the case-1 square activated the manipulability task
/// at its first corner and the command jumped by 0.36 rad/s on joint 6 in one cycle. From that
/// start the command now stays within a·dt on every tick, and no threshold is passed. The
/// tracking is worse than from Home (0.09 mm), as it was offline before (1.1 mm RMS, 6.5 mm
/// max): the drifted arm is near a singularity, the manipulability task (above the pose task)
/// activates at the first corner, and while it holds w at its safety threshold the tip gives
/// way (2026-12-21: 0.97 mm RMS, 5.8 mm max).
#[test]
fn the_case_1_square_from_the_drifted_start_keeps_the_command_within_a_dt() {
    let cfg = setik::config::load_default().unwrap();
    let mut square = WaypointFile::load(&common::repo().join("config/case1_square.yaml")).unwrap();
    square.initial_q = Some(vec![4.033, 2.797, 0.46, 0.748, 4.618, 4.199, 4.919]);
    let rec = simulate(&cfg, &square, SimOptions::default(), |_| {}).unwrap();
    let s = &rec.summary;
    println!(
        "drifted start: RMS {:.3} mm, max {:.3} mm, activations {:?}, envelope ticks {}",
        s.rms_tracking_error_m * 1e3,
        s.max_tracking_error_m * 1e3,
        s.activations,
        s.envelope_ticks
    );
    let ratio = worst_step_ratio(&rec, &cfg);
    assert!(ratio <= 1.0 + 1e-9, "a command step of {ratio} × a·dt");
    assert_eq!(s.safety_violations, 0, "{s:?}");
    assert_eq!(s.braking_passes, 0, "{s:?}");
    assert_eq!(s.step_errors, 0);
    // Today's figure with a margin: 2026-12-21 gave the RMS docs/reliability.md quotes.
    assert!(s.rms_tracking_error_m < 5e-3, "{s:?}");
}

/// The default with `obstacles` (YAML list items) added to the configuration's fixed obstacles,
/// which its `obstacles` task counts beside the live ones.
fn default_with_obstacles(items: &[String]) -> Config {
    let mut text = setik::config::DEFAULT_CONFIG_YAML.to_string();
    text.push_str("\nobstacles:\n");
    for o in items {
        text.push_str(&format!("  - {o}\n"));
    }
    setik::config::load_with_urdf_text(&text, "safety_limits.yaml", setik::config::JACO2_URDF)
        .unwrap_or_else(|e| panic!("{e}\n--- the YAML:\n{text}"))
}

/// 1–4 spheres, capsules and boxes near the paths from the start's tip to the waypoints, none
/// over the start: each is kept only if, with it, no set-based task is in its band at `q0`
/// (so σ ≥ σ_a for the obstacle task too: a fair start, from which braking can always keep
/// σ_s).
/// The default with [`obstacles_near`] the run's path.
fn scene_near_the_path(
    cfg: &Config,
    q0: &[f64],
    wp: &WaypointFile,
    rng: &mut SplitMix64,
) -> (Config, usize) {
    let items = obstacles_near(cfg, q0, wp, rng);
    (default_with_obstacles(&items), items.len())
}

fn obstacles_near(
    cfg: &Config,
    q0: &[f64],
    wp: &WaypointFile,
    rng: &mut SplitMix64,
) -> Vec<String> {
    let mut data = cfg.model.data();
    setik::model::forward_kinematics(&cfg.model, &mut data, q0);
    let tip = data.tip.translation.vector;
    let want = 1 + (rng.next_f64() * 4.0) as usize;
    let mut items = Vec::new();
    for _ in 0..want {
        for _attempt in 0..20 {
            let k = ((rng.next_f64() * wp.waypoints.len() as f64) as usize).min(2);
            let t = 0.2 + 0.6 * rng.next_f64();
            let around = tip * (1.0 - t) + wp.waypoints[k].position * t;
            let (text, _) = common::random_obstacle(rng, around, 0.15);
            items.push(text);
            let scene = default_with_obstacles(&items);
            let mut c = Controller::new(&scene).unwrap();
            let mut cmd = vec![0.0; scene.model.dof()];
            if !at_start(&mut c, &mut cmd, q0).0 {
                break;
            }
            items.pop();
        }
    }
    items
}

/// Issue 17's second "done when": the rollouts above with random obstacles near the path (none
/// within σ_a of the arm at the start) in the default's live-obstacle task: no penetration, and
/// no distance threshold passed unless the tasks above force it (none by braking: the obstacles
/// are there from the start, which is fair), with the command within a·dt on every tick.
/// CI runs 50; `SETIK_OBSTACLE_ROLLOUTS=10000` (17 min) is the run docs/reliability.md quotes: no
/// threshold passed in any of them, forced or not. A forced pass would count, in `simulation`'s
/// `forced_passes`, with its way back to σ_s once the tasks above let go (counted per tick, the
/// level left out by the mode search as it climbed back had once made such samples look
/// unforced). Seeds 74632, 74641, 76680, 77261 and 79451 were the runs past a threshold before
/// the steering's projection was exact and the slack counted from σ_s; 77688 and 79442 the
/// runs whose command went NaN (issue 17's notes).
#[test]
fn random_rollouts_among_obstacles_near_the_path_keep_every_distance_threshold() {
    let cfg = setik::config::load_default().unwrap();
    let n = rollout_count("SETIK_OBSTACLE_ROLLOUTS", 50);
    let b = rollouts(
        &cfg,
        n,
        71_000,
        Plan {
            scene: Some(scene_near_the_path),
            ..ISSUE_17
        },
    );
    println!("{b:#?}");
    assert_eq!(b.penetrations, 0, "{b:#?}");
    assert_eq!(b.unforced, 0, "{b:#?}");
    assert_eq!(b.braking, 0, "{b:#?}");
    assert_eq!(b.physical, 0, "{b:#?}");
    assert_eq!(b.step_errors, 0, "{b:#?}");
    assert!(b.worst_step_ratio <= 1.0 + 1e-9, "{b:#?}");
    assert!(
        b.activated.get("obstacles") > Some(&0),
        "some run must meet an obstacle: {b:#?}"
    );
}

/// Issue 18's orientation cone under the acceleration limit: random closed-loop runs of
/// `config/jaco2_cup_upright.yaml` (the cup kept within 0.5 rad of upright), from fair starts
/// (the cone out of its band) to random poses, most of which tilt the cup past the cone and so
/// end `goal_blocked`. No run takes θ past its safety threshold unforced, none is forced by
/// braking, and the command keeps a·dt on every tick: the cone's approach is braked by the
/// envelope's look-ahead (its σ is curved in q, as a distance's is).
/// `SETIK_CONE_ROLLOUTS=10000` for the long run.
#[test]
fn random_rollouts_of_the_cup_upright_keep_the_orientation_cone() {
    let cfg =
        setik::config::load_path(&common::repo().join("config/jaco2_cup_upright.yaml")).unwrap();
    let b = rollouts(
        &cfg,
        rollout_count("SETIK_CONE_ROLLOUTS", 1000),
        18_000,
        ISSUE_17,
    );
    held(&b);
    // The cone is met, in most runs, and held: θ never past 0.5 rad by more than 0.1 % of its
    // band (5·10⁻⁵ rad), a tenth of what counts as a pass. The envelope lets its prediction end
    // 0.01 % of the band past (ENVELOPE_SLACK), and the look-ahead's second-order error along a
    // steered path may add to it (10⁴ runs: 4.4·10⁻⁶ rad, 0.009 %; 6.1·10⁻⁶ when every level
    // was damped per direction).
    assert!(
        b.activated.get("cup_upright") > Some(&(b.runs / 2)),
        "the cone must be met: {b:#?}"
    );
    let closest = b.closest_safety["cup_upright"];
    assert!(
        closest > -1e-3 * 0.05,
        "θ went {} rad past: {b:#?}",
        -closest
    );
}
