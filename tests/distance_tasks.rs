//! Distance tasks in closed loop on the Jaco² (`setik::simulation::simulate`, or the solver
//! stepped here): the set-based behaviour of Di Lillo et al. 2019, §II, with obstacles and the
//! table.
//!
//! 1. A ball on a 25 cm path from Home, NSB and recursive: activation only at σ ≤ σ_a, the
//!    clearance held at σ_s (eq. 10) up to one step's motion, release only while the rest of the
//!    hierarchy moves σ inward (eqs. 11–12), the pose tracking in the remaining null space; the
//!    same path without the task penetrates (so the task is what keeps the arm out). Also with
//!    the whole default hierarchy.
//! 2. A waypoint 10 cm below the table: the `table` task holds the arm above it.
//! 3. A start inside an obstacle: pushed out smoothly, within the velocity limits.
//! 4. Random rollouts among random obstacles: no penetration, no joint stop reached, no NaN.
//!
//! Two cases that once failed are kept as regression tests: the recursive composition with the
//! default hierarchy tracking (`..._default_hierarchy_recursive_tracks`), and several close
//! pairs under one obstacle_distance row (`rollouts_between_two_close_pairs_hold_the_clearance`, fixed
//! by the 1 cm soft minimum).
//!
//! `SETIK_OBSTACLE_ROLLOUTS=10000 cargo test --release --test distance_tasks -- --nocapture`
//! is the long run (about 85 s on 2 cores); CI runs 1000 (about 7 s).

mod common;

use std::time::Instant;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use setik::collision::{Body, Capsule, Obstacle};
use setik::config::waypoints::WaypointFile;
use setik::config::{Config, SplitMix64};
use setik::model::forward_kinematics;
use setik::simulation::{simulate, SimOptions, SimRecord, JACO2_HOME, PENETRATION_TOLERANCE_M};
use setik::{Role, Target};

type V = Vector3<f64>;

/// The tip at Home (JACO2.md) [m, base frame].
const JACO2_HOME_TIP: [f64; 3] = [0.2659, -0.2121, 0.5031];

/// σ_s and σ_a of every distance entry here (and of the default's table) [m].
const SAFETY: f64 = 0.02;
const ACTIVATION: f64 = 0.05;
/// The default soft-minimum length s [m] (config/README.md): σ ≥ min d − s·ln N.
const SMOOTHING: f64 = 0.005;

const HAND: [&str; 3] = ["j2s7s300_link_5", "j2s7s300_link_6", "j2s7s300_link_7"];
const WRIST: [&str; 4] = [
    "j2s7s300_link_4",
    "j2s7s300_link_5",
    "j2s7s300_link_6",
    "j2s7s300_link_7",
];
const TABLE: [&str; 5] = [
    "j2s7s300_link_3",
    "j2s7s300_link_4",
    "j2s7s300_link_5",
    "j2s7s300_link_6",
    "j2s7s300_link_7",
];

/// The brief's entry: the wrist and the hand (links 5–7), the paper's release rule
/// (release_rate 0), no twin, so the set-based task alone decides.
const HAND_ENTRY: &str = "  - name: obstacle
    task: obstacle_distance
    role: set_based
    links: [j2s7s300_link_5, j2s7s300_link_6, j2s7s300_link_7]
    live: false
    gain: 2.0
    safety_min: 0.02
    activation_min: 0.05
";

/// The obstacle entry of config/jaco2_table_obstacles.yaml: links 4–7, a 1 cm band, its twin
/// keeping 6 cm, the default smoothing.
const WRIST_ENTRY: &str = "  - name: obstacles
    task: obstacle_distance
    role: set_based
    links: [j2s7s300_link_4, j2s7s300_link_5, j2s7s300_link_6, j2s7s300_link_7]
    live: false
    gain: 2.0
    safety_min: 0.02
    activation_min: 0.03
    release_rate: 0.005
    twin: true
    twin_desired: 0.06
    twin_gain: 0.5
";

/// The default's joint limits without their twin, and its pose task.
const JOINT_LIMITS: &str = "  - name: joint_limits
    task: joint_limits
    role: set_based
    gain: 2.0
    safety_margin_rad: 0.05
    activation_margin_rad: 0.03
    release_rate: 0.01
";
const POSE: &str = "  - name: ee_pose
    task: pose
    role: equality
    gain: [2.0, 2.0, 2.0, 1.5, 1.5, 1.5]
";

// --- Configurations ---------------------------------------------------------------------------

/// The default's text split at `hierarchy:`: (robot, solver and collision model; hierarchy).
fn default_parts() -> (&'static str, &'static str) {
    let d = setik::config::DEFAULT_CONFIG_YAML;
    let at = d.find("\nhierarchy:").expect("the default has a hierarchy");
    (&d[..at], &d[at..])
}

/// The default's robot, solver (with `composition`) and collision model, then `obstacles`.
fn head(composition: &str, obstacles: &str) -> String {
    let (head, _) = default_parts();
    assert!(head.contains("composition: nsb"), "the default is NSB");
    let head = head.replace("composition: nsb", &format!("composition: {composition}"));
    format!("{head}\n{obstacles}")
}

fn load(text: &str) -> Config {
    setik::config::load_with_urdf_text(text, "distance_tasks.yaml", setik::config::JACO2_URDF)
        .unwrap_or_else(|e| panic!("{e}\n--- the YAML:\n{text}"))
}

/// Head + a hierarchy of the default's joint limits, `entry` and the pose task.
fn minimal(composition: &str, obstacles: &str, entry: &str) -> Config {
    load(&format!(
        "{}\nhierarchy:\n{JOINT_LIMITS}{entry}{POSE}",
        head(composition, obstacles)
    ))
}

/// The whole default, its own live `obstacles` entry taken out (`entry` takes its place
/// here) and `entry` inserted just above the pose task.
fn default_with(composition: &str, obstacles: &str, entry: &str) -> Config {
    let (_, hierarchy) = default_parts();
    let own = hierarchy
        .find("  - name: obstacles\n")
        .expect("the default has a live obstacle entry");
    let end = own
        + hierarchy[own..]
            .find("\n\n")
            .expect("a blank line after it")
        + 2;
    let hierarchy = format!("{}{}", &hierarchy[..own], &hierarchy[end..]);
    let pose = "  - name: ee_pose";
    assert!(hierarchy.contains(pose));
    let hierarchy = hierarchy.replace(pose, &format!("{entry}{pose}"));
    load(&format!("{}{hierarchy}", head(composition, obstacles)))
}

fn sphere_yaml(c: V, r: f64) -> String {
    format!(
        "obstacles:\n  - {{name: ball, shape: sphere, center: [{}, {}, {}], radius: {r}}}\n",
        c.x, c.y, c.z
    )
}

/// One waypoint at `p` (orientation `o`, or the start's), from `q0`.
fn waypoint(q0: &[f64], p: V, o: Option<UnitQuaternion<f64>>, speeds: (f64, f64)) -> WaypointFile {
    let orientation = o.map_or(String::new(), |o| {
        let c = o.coords;
        format!(
            "\n    orientation_xyzw: [{}, {}, {}, {}]",
            c.x, c.y, c.z, c.w
        )
    });
    let text = format!(
        "frame: j2s7s300_link_base\ninitial_q: {q0:?}\nmax_linear_speed: {}\n\
         max_angular_speed: {}\nwaypoints:\n  - position: [{}, {}, {}]{orientation}\n",
        speeds.0, speeds.1, p.x, p.y, p.z
    );
    WaypointFile::from_str(&text, "distance_tasks_waypoints.yaml")
        .unwrap_or_else(|e| panic!("{e}\n{text}"))
}

// --- Geometry computed here from the configuration's bodies ---------------------------------

fn bodies<'a>(cfg: &'a Config, links: &'a [&str]) -> impl Iterator<Item = &'a Body> + 'a {
    cfg.collision
        .bodies
        .iter()
        .filter(move |b| links.contains(&b.link.as_str()))
}

fn placed(cfg: &Config, q: &[f64]) -> setik::Data {
    let mut data = cfg.model.data();
    forward_kinematics(&cfg.model, &mut data, q);
    data
}

/// The true (not soft) smallest signed distance of the padded bodies of `links` to `obstacles`.
fn clearance(cfg: &Config, links: &[&str], obstacles: &[Obstacle], q: &[f64]) -> f64 {
    let data = placed(cfg, q);
    bodies(cfg, links)
        .map(|b| b.world(&data))
        .flat_map(|w| obstacles.iter().map(move |o| o.contact(&w).distance))
        .fold(f64::INFINITY, f64::min)
}

/// To first order, how far any point of the bodies of `links` moves from `q` by `dq`:
/// ‖J_p(p) Δq‖ ≤ Σ_j |Δq_j| · ‖z_j × (p − o_j)‖, and over a capsule the distance from an axis
/// is largest at an end of its segment plus the radius. A signed distance to a fixed obstacle
/// (or plane) changes by at most that much (it is 1-Lipschitz in the motion of the body).
fn motion_bound(cfg: &Config, links: &[&str], q: &[f64], dq: &[f64]) -> f64 {
    let data = placed(cfg, q);
    bodies(cfg, links)
        .map(|b| {
            let w = b.world(&data);
            (0..b.frame)
                .map(|j| {
                    let (z, o) = (data.joint_axis[j], data.joint_origin[j]);
                    let arm = |p: V| z.cross(&(p - o)).norm();
                    dq[j].abs() * (arm(w.a).max(arm(w.b)) + w.radius)
                })
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

// --- Records ----------------------------------------------------------------------------------

fn col(rec: &SimRecord, name: &str) -> Vec<f64> {
    rec.column(name)
        .unwrap_or_else(|| panic!("no column {name:?} in {:?}", rec.header))
}

/// q at every sample.
fn qs(rec: &SimRecord) -> Vec<Vec<f64>> {
    let cols: Vec<Vec<f64>> = rec
        .joints
        .iter()
        .map(|j| col(rec, &format!("q.{j}")))
        .collect();
    (0..rec.len())
        .map(|i| cols.iter().map(|c| c[i]).collect())
        .collect()
}

/// The one-step bound of a run on the distance of `links`: the larger of the largest first-order
/// motion of a body point in one step ([`motion_bound`] with the recorded q) and the largest
/// change of `distance` between two samples. Returns the bound and a note of which it is.
fn one_step(cfg: &Config, links: &[&str], rec: &SimRecord, distance: &[f64]) -> (f64, String) {
    let q = qs(rec);
    let analytic = q
        .windows(2)
        .map(|w| {
            let dq: Vec<f64> = w[1].iter().zip(&w[0]).map(|(b, a)| b - a).collect();
            motion_bound(cfg, links, &w[0], &dq)
        })
        .fold(0.0, f64::max);
    let observed = distance
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    let which = if analytic >= observed {
        "Σ|Δq_j|·lever (analytic)"
    } else {
        "max |Δd| observed"
    };
    (
        analytic.max(observed),
        format!("{which}: analytic {analytic:.5} m, observed {observed:.5} m"),
    )
}

fn tip_at(cfg: &Config, q: &[f64]) -> Isometry3<f64> {
    placed(cfg, q).tip
}

// --- 1. An obstacle on the path ---------------------------------------------------------------

/// The path of test 1 from Home: 25 cm along +y (the case-1 square's first side, made longer).
/// 20 cm did not work with these bodies: a 1 cm grid search of 4 cm balls found none, for a
/// 20 cm move along ±x, ±y or ±z, that the straight path sinks into by ≥ 5 mm while the bodies
/// are ≥ 5.5 cm clear of it at the start and ≥ 2.5 cm at the waypoint (the padded hand is
/// about 28 cm long along y and 20 cm along z); at 25 cm this one is.
const PATH: [f64; 3] = [0.0, 0.25, 0.0];
/// A ball under the wrist, which the straight path of the padded wrist and hand enters by about
/// 8 mm (computed in the test), clear of them at the start by ≥ 5.5 cm and at the waypoint by
/// ≥ 3 cm.
const BALL: ([f64; 3], f64) = ([0.0959, -0.0371, 0.4031], 0.04);

fn ball() -> (V, f64, Obstacle) {
    let c = V::from(BALL.0);
    (c, BALL.1, Obstacle::Capsule(Capsule::sphere(c, BALL.1)))
}

fn path_waypoints(cfg: &Config) -> WaypointFile {
    let start = tip_at(cfg, &JACO2_HOME).translation.vector;
    waypoint(&JACO2_HOME, start + V::from(PATH), None, (0.05, 0.3))
}

fn run_options() -> SimOptions {
    SimOptions {
        settle_s: 2.0,
        ..SimOptions::default()
    }
}

/// Test 1 for one composition, with a hierarchy of the joint limits, the obstacle task on
/// links 5–7 (level `obstacle`) and the pose: every rule of §II on the time series.
fn obstacle_on_the_path(composition: &str) {
    let (c, r, obstacle) = ball();
    let cfg = minimal(composition, &sphere_yaml(c, r), HAND_ENTRY);
    let wp = path_waypoints(&cfg);
    let rec = simulate(&cfg, &wp, run_options(), |_| {}).unwrap();
    let s = &rec.summary;
    let tag = format!("{composition}: {s:?}");
    let d = col(&rec, "distance.obstacle");
    let sigma = col(&rec, "sigma.obstacle");
    let active: Vec<bool> = col(&rec, "active.obstacle")
        .iter()
        .map(|a| *a > 0.5)
        .collect();
    let q = qs(&rec);
    let n = d.len();
    assert!(!s.non_finite && s.step_errors == 0, "{tag}");

    // The `distance.obstacle` column is the true minimum over the level's pairs at the recorded
    // q: the same as computed here from the bodies (so the assertions below are about the
    // arm's actual clearance, not about the soft σ).
    for i in (0..n).step_by(7) {
        let mine = clearance(&cfg, &HAND, &[obstacle], &q[i]);
        assert!(
            (mine - d[i]).abs() < 1e-9,
            "{composition}: sample {i}: distance column {} vs {mine} from the bodies",
            d[i]
        );
    }
    // The scenario: the task is out of its band at the start.
    assert!(
        d[0] > ACTIVATION + 0.005 && !active[0],
        "{composition}: d0 = {}",
        d[0]
    );

    // (a) Activation (§II): the task enters the hierarchy only in its band, σ ≤ σ_a: at every
    // inactive → active switch. The decision and the record are at the same q, so on σ this is
    // exact; on the true distance d ≥ σ it holds up to the soft minimum's gap s·ln N (N = 4
    // bodies × 1 ball) plus the brief's one step of slack (`bound` below). Once in, it stays in
    // band (and may stay active) until σ passes σ_a by the band hysteresis, a quarter of ε
    // (`setik::set_based::BAND_HYSTERESIS`), never further. And it does not lag: it activates
    // at the latest one step after the true distance first reaches σ_a (σ ≤ d reaches it
    // first).
    let (bound, how) = one_step(&cfg, &HAND, &rec, &d);
    let gap = SMOOTHING * 4f64.ln();
    let hysteresis = setik::set_based::BAND_HYSTERESIS * (ACTIVATION - SAFETY);
    for i in 0..n {
        let entering = active[i] && (i == 0 || !active[i - 1]);
        if entering {
            assert!(
                sigma[i] <= ACTIVATION && d[i] <= ACTIVATION + gap + bound,
                "{composition}: activated at sample {i} with σ = {} d = {} > σ_a = {ACTIVATION}",
                sigma[i],
                d[i]
            );
        }
        if active[i] {
            assert!(
                sigma[i] <= ACTIVATION + hysteresis,
                "{composition}: active at sample {i} with σ = {} beyond σ_a + {hysteresis}",
                sigma[i]
            );
        }
    }
    let first_active = active.iter().position(|a| *a).expect("the task activates");
    let first_in = d.iter().position(|v| *v <= ACTIVATION).unwrap();
    assert!(
        first_active <= first_in + 1,
        "{composition}: activated at sample {first_active}, d ≤ σ_a from sample {first_in}"
    );

    // (b) Safety: the true distance never below σ_s by more than one step's motion.
    let min_d = d.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        min_d >= SAFETY - bound,
        "{composition}: min distance {min_d} < σ_s − {bound} ({how})"
    );
    assert_eq!(s.penetrations, 0, "{tag}");

    // (c) Release (eqs. 11–12): every active → inactive switch happens where the rest of the
    // hierarchy moves σ inward: σ and the true distance increase over the next step. And once
    // the tip has passed the ball (along the path, +y) the task is out of the hierarchy for
    // good: inactive from the last release to the end; that release comes inside the band (the
    // rule released it, not the band's edge).
    let releases: Vec<usize> = (1..n).filter(|&i| active[i - 1] && !active[i]).collect();
    assert!(!releases.is_empty(), "{composition}: never released");
    for &i in &releases {
        assert!(
            i + 1 < n && sigma[i + 1] > sigma[i] && d[i + 1] > d[i],
            "{composition}: released at sample {i} with σ {} → {}, d {} → {}",
            sigma[i],
            sigma.get(i + 1).copied().unwrap_or(f64::NAN),
            d[i],
            d.get(i + 1).copied().unwrap_or(f64::NAN)
        );
    }
    let last = *releases.last().unwrap();
    assert!(
        active[last..].iter().all(|a| !a),
        "{composition}: active again after sample {last}"
    );
    assert!(
        sigma[last] <= ACTIVATION,
        "{composition}: the last release at σ = {} is out of the band",
        sigma[last]
    );
    let tip_y = col(&rec, "actual.y")[last];
    assert!(
        tip_y > c.y,
        "{composition}: the last release at sample {last}, tip y {tip_y} not past the ball's {}",
        c.y
    );
    let active_s = active.iter().filter(|a| **a).count() as f64 * rec.dt;
    assert!(active_s > 0.5, "{composition}: active only {active_s} s");

    // (d) The operational task in the remaining null space: the waypoint is reached, and the
    // tip itself never enters the ball.
    assert!(s.final_position_error_m <= 0.005, "{tag}");
    let (x, y, z) = (
        col(&rec, "actual.x"),
        col(&rec, "actual.y"),
        col(&rec, "actual.z"),
    );
    let tip_min = (0..n)
        .map(|i| (V::new(x[i], y[i], z[i]) - c).norm() - r)
        .fold(f64::INFINITY, f64::min);
    assert!(tip_min > 0.0, "{composition}: the tip entered the ball");

    // (e) The same path without the obstacle task goes through the ball: the task is what keeps
    // the arm out.
    let plain = minimal(composition, &sphere_yaml(c, r), "");
    let bare = simulate(&plain, &path_waypoints(&plain), run_options(), |_| {}).unwrap();
    let bare_min = qs(&bare)
        .iter()
        .map(|q| clearance(&plain, &HAND, &[obstacle], q))
        .fold(f64::INFINITY, f64::min);
    assert!(
        bare_min < -PENETRATION_TOLERANCE_M,
        "{composition}: without the task the path should penetrate the ball: min {bare_min}"
    );
    assert!(
        bare.summary.max_tracking_error_m < 0.002,
        "{composition}: without the task the straight path is tracked: {:?}",
        bare.summary
    );
    println!(
        "{composition}: d0 {:.4}, min d {min_d:.4} (σ_s {SAFETY}, one step {bound:.5}: {how}), \
         activations {}, releases {}, active {active_s:.2} s, max tracking error {:.4} m, \
         final {:.5} m, tip min clearance to the ball {tip_min:.3}; without the task min d \
         {bare_min:.4}",
        d[0],
        s.activations["obstacle"],
        releases.len(),
        s.max_tracking_error_m,
        s.final_position_error_m
    );
}

#[test]
fn obstacle_on_the_path_nsb() {
    obstacle_on_the_path("nsb");
}

#[test]
fn obstacle_on_the_path_recursive() {
    obstacle_on_the_path("recursive");
}

/// The same ball and path with the whole default hierarchy and the shipped obstacle entry
/// (links 4–7 with its twin, as config/jaco2_table_obstacles.yaml). Checks the clearance (held
/// at σ_s up to one step's motion, no penetration, no NaN) and returns the summary and the
/// smallest velocity scale.
fn obstacle_on_the_path_default(composition: &str) -> (setik::simulation::Summary, f64) {
    let (c, r, _) = ball();
    let cfg = default_with(composition, &sphere_yaml(c, r), WRIST_ENTRY);
    let rec = simulate(&cfg, &path_waypoints(&cfg), run_options(), |_| {}).unwrap();
    let s = rec.summary.clone();
    let d = col(&rec, "distance.obstacles");
    let (bound, how) = one_step(&cfg, &WRIST, &rec, &d);
    let scale = col(&rec, "scale").iter().cloned().fold(1.0, f64::min);
    println!(
        "default + obstacles, {composition}: min d {:.4} (one step {bound:.5}: {how}), \
         activations {}, max tracking error {:.4} m, final {:.5} m, smallest velocity scale \
         {scale:.3}",
        s.min_distance_m["obstacles"],
        s.activations["obstacles"],
        s.max_tracking_error_m,
        s.final_position_error_m,
    );
    assert!(!s.non_finite && s.step_errors == 0, "{composition}: {s:?}");
    assert_eq!(s.penetrations, 0, "{composition}: {s:?}");
    assert!(s.activations["obstacles"] > 0, "{composition}: {s:?}");
    assert!(
        s.min_distance_m["obstacles"] >= SAFETY - bound,
        "{composition}: {s:?}"
    );
    (s, scale)
}

/// ... and the waypoint reached, the path tracked within 6 cm while the ball deflects the hand
/// (the 1 cm soft minimum over the hand's two bodies keeps it up to s·ln 2 = 7 mm farther).
fn assert_tracks(composition: &str, s: &setik::simulation::Summary) {
    assert!(
        s.final_position_error_m <= 0.005 && s.max_tracking_error_m <= 0.06,
        "{composition}: final error {} m, max tracking error {} m",
        s.final_position_error_m,
        s.max_tracking_error_m
    );
}

#[test]
fn obstacle_on_the_path_default_hierarchy_nsb() {
    let (s, _) = obstacle_on_the_path_default("nsb");
    assert_tracks("nsb", &s);
}

#[test]
fn obstacle_on_the_path_default_hierarchy_recursive_holds_clearance() {
    obstacle_on_the_path_default("recursive");
}

/// With `composition: recursive` the default hierarchy tracks, with and without the obstacle.
/// It did not while the twins took the compensating form J̃#(ẋ − J q̇) too: the joint-limit
/// twin's 3 rows below the 6-D pose have a 1-D null space, and J̃'s other singular values are
/// what the damped projector leaves of the pose rows, near ε = 0.05 and so hardly damped. Its
/// command reached about eleven times the velocity limits, the uniform saturation scaled the
/// whole command down to 0.09, and the tip lagged up to 17 cm on the free path (NSB: 2.7 cm)
/// and ended 28 cm from the waypoint with the ball (NSB: 1.7 mm). The twins now take the NSB
/// form in both compositions (`src/solver/mod.rs`).
#[test]
fn obstacle_on_the_path_default_hierarchy_recursive_tracks() {
    // The free path first: no obstacle task, nothing in the way (NSB for comparison).
    let free = |composition: &str| {
        let cfg = default_with(composition, "", "");
        let rec = simulate(&cfg, &path_waypoints(&cfg), run_options(), |_| {}).unwrap();
        let scale = col(&rec, "scale").iter().cloned().fold(1.0, f64::min);
        println!(
            "default, {composition}, free path: max tracking error {:.4} m, final {:.5} m, \
             smallest velocity scale {scale:.3}, activations {:?}",
            rec.summary.max_tracking_error_m,
            rec.summary.final_position_error_m,
            rec.summary.activations
        );
        (rec.summary, scale)
    };
    free("nsb");
    let (summary, scale) = free("recursive");
    let (s, _) = obstacle_on_the_path_default("recursive");
    assert!(
        summary.max_tracking_error_m <= 0.02 && scale > 0.5,
        "free path: max tracking error {} m (velocity scale down to {scale:.3})",
        summary.max_tracking_error_m
    );
    assert_tracks("recursive", &s);
}

// --- 2. The table -----------------------------------------------------------------------------

/// One run of the default configuration from Home to a waypoint at (x, y, −0.10), 10 cm below
/// the table (its mounting plane z = 0): the `table` plane task (links 3–7, σ_s = 2 cm) keeps
/// every body above it. Checks what holds wherever the waypoint is: the true distance never
/// below σ_s by more than one step's motion, no penetration, no NaN or refused state, the tip
/// above the table throughout, the waypoint not reached. Returns the table distance and whether
/// the task is active at the end.
fn below_the_table(x: f64, y: f64) -> (f64, bool) {
    let cfg = setik::config::load_default().unwrap();
    let wp = waypoint(&JACO2_HOME, V::new(x, y, -0.10), None, (0.05, 0.3));
    let rec = simulate(&cfg, &wp, run_options(), |_| {}).unwrap();
    let s = &rec.summary;
    let d = col(&rec, "distance.table");
    let z = col(&rec, "actual.z");
    let (bound, how) = one_step(&cfg, &TABLE, &rec, &d);
    let (d_end, z_end) = (*d.last().unwrap(), *z.last().unwrap());
    let active_end = col(&rec, "active.table").last() == Some(&1.0);
    println!(
        "table, waypoint ({x}, {y}, -0.10): min distance {:.4} (σ_s {SAFETY}, one step \
         {bound:.5}: {how}), at the end {d_end:.4} (active: {active_end}), tip z at the end \
         {z_end:.4}, lowest {:.4}, final error {:.3} m, activations {:?}",
        s.min_distance_m["table"],
        z.iter().cloned().fold(f64::INFINITY, f64::min),
        s.final_position_error_m,
        s.activations
    );
    assert!(!s.non_finite && s.step_errors == 0, "{s:?}");
    assert_eq!(s.penetrations, 0, "{s:?}");
    assert!(
        s.min_distance_m["table"] >= SAFETY - bound,
        "table distance {} < σ_s − {bound} ({how})",
        s.min_distance_m["table"]
    );
    assert!(s.activations["table"] > 0, "the table task never activated");
    assert!(z.iter().all(|z| *z > 0.0), "the tip went below the table");
    assert!(
        s.final_position_error_m > 0.09,
        "the waypoint under the table cannot be reached: {s:?}"
    );
    (d_end, active_end)
}

/// Straight down from Home, under the tip at Home. There the arm folds, and the elbow's joint
/// limit and the self-collision task act too (with the default of commit 7a2c16e they stop it
/// 2.3 cm above the table and the table task is released): only what holds wherever the
/// waypoint is is asserted.
#[test]
fn waypoint_below_the_table_under_home_keeps_the_clearance() {
    below_the_table(JACO2_HOME_TIP[0], JACO2_HOME_TIP[1]);
}

/// Out to the side, (0.35, −0.35): the table alone stops the descent, and the arm stays there
/// with the task active and the lowest body (the wrist) held at σ_s: σ = σ_s, so the true
/// distance is at most the soft minimum's gap s·ln N above it (N ≤ 12: both ends of the six
/// bodies), plus 1 mm.
#[test]
fn waypoint_below_the_table_stops_at_the_safety_threshold() {
    let (d_end, active_end) = below_the_table(0.35, -0.35);
    assert!(active_end, "the table task released at the end");
    assert!(
        d_end <= SAFETY + SMOOTHING * 12f64.ln() + 0.001,
        "the arm stopped {d_end} m above the table, not at σ_s"
    );
}

// --- 3. Starting inside an obstacle -----------------------------------------------------------

/// The hand overlapping a fixed ball by 1.5 cm at Home, the pose task holding Home: the solver's
/// own commands (not the integrator's clamped ones) are finite and within the velocity limits
/// from the first step, the distance rises monotonically from σ < 0 to ≥ 0 within 50 steps
/// (no jump, no stall), and the bodies end outside.
#[test]
fn start_inside_an_obstacle_is_pushed_out_smoothly() {
    let probe = setik::config::load_default().unwrap();
    let data = placed(&probe, &JACO2_HOME);
    // The ball above the middle of the hand capsule (link 7's first body), 1.5 cm deep.
    let hand = bodies(&probe, &["j2s7s300_link_7"])
        .next()
        .unwrap()
        .world(&data);
    let r = 0.04;
    let c = hand.axis_point(0.4) + V::z() * (hand.radius + r - 0.015);
    let obstacle = Obstacle::Capsule(Capsule::sphere(c, r));
    let cfg = default_with("nsb", &sphere_yaml(c, r), WRIST_ENTRY);
    let d0 = clearance(&cfg, &WRIST, &[obstacle], &JACO2_HOME);
    assert!(
        (-0.02..=-0.01).contains(&d0),
        "the start overlaps by 1–2 cm: {d0}"
    );

    let mut solver = cfg.solver().unwrap();
    let k = solver.level_index("obstacles").unwrap();
    let pose = solver.level_index("ee_pose").unwrap();
    solver
        .set_target(pose, Target::Pose(tip_at(&cfg, &JACO2_HOME)), &[0.0; 6])
        .unwrap();
    let limits = cfg.params.velocity_limits.clone();
    let dt = 1.0 / cfg.timing.rate_hz;
    let mut out = solver.output();
    let mut q = JACO2_HOME.to_vec();
    let mut d = vec![d0];
    for step in 0..300 {
        solver.step(&q, &mut out).unwrap();
        if step == 0 {
            assert!(out.value[k] < 0.0, "first σ = {} ≥ 0", out.value[k]);
            // Inserted, or left out because the rest (its twin) already moves it out: the
            // monotonic rise below checks either way.
        }
        for (j, (v, lim)) in out.qdot.iter().zip(&limits).enumerate() {
            assert!(
                v.is_finite() && v.abs() <= lim * (1.0 + 1e-12),
                "step {step}: q̇_{j} = {v} (limit {lim})"
            );
        }
        for (qi, v) in q.iter_mut().zip(&out.qdot) {
            *qi += v * dt;
        }
        d.push(clearance(&cfg, &WRIST, &[obstacle], &q));
    }
    let out_at = d.iter().position(|v| *v >= 0.0).expect("the body gets out");
    assert!(
        out_at <= 50,
        "still inside after {out_at} steps: {:?}",
        &d[..50]
    );
    for i in 0..out_at {
        assert!(
            d[i + 1] > d[i],
            "step {i}: distance {} → {} while getting out",
            d[i],
            d[i + 1]
        );
    }
    let steps: Vec<f64> = d.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    let bound = steps.iter().cloned().fold(0.0, f64::max);
    let d_end = *d.last().unwrap();
    let d_min_after = d[out_at..].iter().cloned().fold(f64::INFINITY, f64::min);
    println!(
        "start inside: d0 {d0:.4}, out (d ≥ 0) after {out_at} steps, largest step {bound:.5} m, \
         at the end {d_end:.4}, smallest once out {d_min_after:.4}"
    );
    assert!(
        d_min_after >= 0.0,
        "back inside after getting out: {d_min_after}"
    );
    assert!(
        d_end >= SAFETY - bound,
        "ends at {d_end}, not outside the safety margin"
    );
}

// --- 4. Random rollouts -----------------------------------------------------------------------

/// What one rollout saw.
#[derive(Debug, Clone)]
struct Rollout {
    seed: u64,
    obstacles: usize,
    penetrations: usize,
    step_errors: usize,
    non_finite: bool,
    min_margin_physical: f64,
    min_distance: f64,
    /// The obstacle distance at the start (≥ 0; it may start inside the band, even below σ_s).
    start_distance: f64,
    /// How far the distance went below min(σ_s, its start value), in one-step bounds of the
    /// run ([`one_step`]); 0 if it did not (only computed then).
    pass_steps: f64,
    /// Where it went lowest, for a report.
    note: String,
    activated: bool,
    arrived: bool,
    target_distance: f64,
}

impl Rollout {
    fn safe(&self) -> bool {
        self.penetrations == 0
            && self.pass_steps <= 1.0
            && self.step_errors == 0
            && !self.non_finite
            && self.min_margin_physical > 0.0
    }
}

/// Start and target configurations: random, every set-based level of the default out of its
/// band at both, tips ≥ 20 cm apart.
fn start_and_target(base: &Config, rng: &mut SplitMix64) -> (Vec<f64>, Vec<f64>) {
    let mut solver = base.solver().unwrap();
    let mut out = solver.output();
    let levels = solver.hierarchy().levels.clone();
    let mut free = |q: &[f64], solver: &mut setik::Solver| {
        solver.step(q, &mut out).is_ok() && !out.in_band.iter().any(|b| *b)
    };
    let safe = |q: &mut [f64], rng: &mut SplitMix64| {
        for l in &levels {
            if let (Role::SetBased(t), setik::Task::JointPosition(jp)) = (l.role(), l.task()) {
                let (lo, hi) = (t.lower().unwrap().safety, t.upper().unwrap().safety);
                if !(lo + 0.05..=hi - 0.05).contains(&q[jp.joint()]) {
                    q[jp.joint()] = lo + 0.05 + (hi - lo - 0.1) * rng.next_f64();
                }
            }
        }
    };
    loop {
        let mut q0 = common::random_q(&base.model, rng);
        safe(&mut q0, rng);
        if !free(&q0, &mut solver) {
            continue;
        }
        for _ in 0..50 {
            let mut q1: Vec<f64> = q0
                .iter()
                .map(|q| q + 1.6 * (rng.next_f64() - 0.5))
                .collect();
            safe(&mut q1, rng);
            let far = (tip_at(base, &q1).translation.vector - tip_at(base, &q0).translation.vector)
                .norm()
                >= 0.2;
            if far && free(&q1, &mut solver) {
                return (q0, q1);
            }
        }
    }
}

/// A rollout's scene: its configuration (the default, the obstacles and the obstacle task on
/// links 4–7), the waypoint file, the `obstacles:` YAML, the start and target tip positions.
struct Scene {
    cfg: Config,
    wp: WaypointFile,
    yaml: String,
    p0: V,
    p1: V,
}

/// The scene of `seed`: start, target, 1–4 obstacles (half of them around the straight path,
/// half anywhere around the arm).
fn scene(base: &Config, seed: u64) -> Scene {
    let mut rng = SplitMix64(seed);
    let (q0, q1) = start_and_target(base, &mut rng);
    let (p0, target) = (tip_at(base, &q0), tip_at(base, &q1));
    let p1 = target.translation.vector;
    let all: Vec<&str> = base
        .collision
        .bodies
        .iter()
        .map(|b| b.link.as_str())
        .collect();
    let want = 1 + (rng.next_f64() * 4.0) as usize;
    let mut yaml = String::from("obstacles:\n");
    for _ in 0..want {
        for _attempt in 0..100 {
            let (text, o) = if rng.next_f64() < 0.5 {
                let t = 0.2 + 0.6 * rng.next_f64();
                let on_path = p0.translation.vector * (1.0 - t) + p1 * t;
                common::random_obstacle(&mut rng, on_path, 0.15)
            } else {
                common::random_obstacle(&mut rng, V::new(0.0, 0.0, 0.45), 0.7)
            };
            // Not intersecting any padded body at the start, not covering the target (the
            // hand at the target pose ≥ σ_a from it).
            if clearance(base, &all, &[o], &q0) < 0.0
                || clearance(base, &["j2s7s300_link_7"], &[o], &q1) < ACTIVATION
            {
                continue;
            }
            yaml.push_str(&format!("  - {text}\n"));
            break;
        }
    }
    let cfg = default_with("nsb", &yaml, WRIST_ENTRY);
    let wp = waypoint(&q0, p1, Some(target.rotation), (0.1, 0.5));
    Scene {
        cfg,
        wp,
        yaml,
        p0: p0.translation.vector,
        p1,
    }
}

/// One rollout: the scene of `seed`, 6 s.
fn rollout(base: &Config, seed: u64) -> Rollout {
    run_scene(seed, scene(base, seed))
}

/// 6 s of a scene, and what the run saw.
fn run_scene(seed: u64, scene: Scene) -> Rollout {
    let Scene {
        cfg,
        wp,
        yaml,
        p0,
        p1,
        ..
    } = scene;
    let options = SimOptions {
        duration_s: Some(6.0),
        ..SimOptions::default()
    };
    let rec = simulate(&cfg, &wp, options, |_| {}).unwrap();
    let s = &rec.summary;
    let min_distance = s.min_distance_m["obstacles"];
    let d = col(&rec, "distance.obstacles");
    let floor = SAFETY.min(d[0]);
    let (mut pass_steps, mut note) = (0.0, String::new());
    if min_distance < floor {
        let (bound, how) = one_step(&cfg, &WRIST, &rec, &d);
        pass_steps = (floor - min_distance) / bound;
        let i = (0..d.len()).min_by(|a, b| d[*a].total_cmp(&d[*b])).unwrap();
        let active: Vec<&str> = rec
            .levels
            .iter()
            .filter(|l| rec.thresholds.contains_key(*l))
            .filter(|l| col(&rec, &format!("active.{l}"))[i] > 0.5)
            .map(|l| l.as_str())
            .collect();
        note = format!(
            "lowest {min_distance:.4} at t = {:.2} s (start {:.4}, σ there {:.4}), active there: \
             {active:?}, forced passes {:?}; one step {bound:.5} ({how})",
            i as f64 * rec.dt,
            d[0],
            col(&rec, "sigma.obstacles")[i],
            s.forced_pass_tasks
        );
    }
    Rollout {
        seed,
        obstacles: yaml.matches("shape:").count(),
        penetrations: s.penetrations,
        step_errors: s.step_errors,
        non_finite: s.non_finite,
        min_margin_physical: s.min_margin_to_physical_limit_rad.unwrap_or(f64::INFINITY),
        min_distance,
        start_distance: d[0],
        pass_steps,
        note,
        activated: s.activations["obstacles"] > 0,
        arrived: s.final_position_error_m <= 0.01,
        target_distance: (p1 - p0).norm(),
    }
}

/// The seed of rollout i.
fn rollout_seed(i: usize) -> u64 {
    0xd157_a9ce ^ (i as u64).wrapping_mul(0x9e37_79b9)
}

/// N random rollouts (env SETIK_OBSTACLE_ROLLOUTS, default 1000) over two threads: no
/// penetration of an obstacle, the table or the arm itself (summary.penetrations, padded bodies,
/// 1 mm), no joint at its physical stop (the integrator clamps there, so a margin of 0 is a
/// pass: the margin must stay > 0), no refused state, no NaN; and, as in test 1, the obstacle
/// distance never below min(σ_s, its start value) by more than one step's motion.
///
/// CI runs 1000 (about 7 s alone on 2 cores); SETIK_OBSTACLE_ROLLOUTS=10000 for the long run.
/// With the 5 mm soft minimum 6 of those 10000 runs failed (4 penetrated, up to 11.9 mm), the
/// case `rollouts_between_two_close_pairs_hold_the_clearance` replays; with 1 cm none do.
#[test]
fn random_obstacle_rollouts_never_penetrate() {
    let n: usize = std::env::var("SETIK_OBSTACLE_ROLLOUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let base = setik::config::load_default().unwrap();
    let t0 = Instant::now();
    let threads = 2;
    let mut runs: Vec<Rollout> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let base = &base;
                scope.spawn(move || {
                    (w..n)
                        .step_by(threads)
                        .map(|i| rollout(base, rollout_seed(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    runs.sort_by_key(|r| r.seed);
    let elapsed = t0.elapsed().as_secs_f64();
    let activated = runs.iter().filter(|r| r.activated).count();
    let arrived = runs.iter().filter(|r| r.arrived).count();
    let obstacles: usize = runs.iter().map(|r| r.obstacles).sum();
    let min_d = runs
        .iter()
        .map(|r| r.min_distance)
        .fold(f64::INFINITY, f64::min);
    let started_below = runs.iter().filter(|r| r.start_distance < SAFETY).count();
    let mut passed: Vec<&Rollout> = runs.iter().filter(|r| r.pass_steps > 0.0).collect();
    passed.sort_by(|a, b| b.pass_steps.total_cmp(&a.pass_steps));
    let beyond_one_step = passed.iter().filter(|r| r.pass_steps > 1.0).count();
    let min_phys = runs
        .iter()
        .map(|r| r.min_margin_physical)
        .fold(f64::INFINITY, f64::min);
    let far = runs.iter().map(|r| r.target_distance).fold(0.0, f64::max);
    println!(
        "obstacle rollouts: {n} runs of 6 s ({obstacles} obstacles, targets 0.20–{far:.2} m away) \
         in {elapsed:.1} s on {threads} threads; obstacle task activated in {activated}, arrived \
         within 1 cm in {arrived}; smallest obstacle distance {min_d:.4} m; {started_below} runs \
         start with an obstacle within σ_s; {} runs go below min(σ_s, start) ({beyond_one_step} \
         by more than one step's motion); smallest margin to a physical joint limit \
         {min_phys:.3} rad",
        passed.len()
    );
    for r in passed.iter().take(5) {
        println!(
            "  seed {:#x}: {:.2} steps below min(σ_s, start): {}",
            r.seed, r.pass_steps, r.note
        );
    }
    let bad: Vec<&Rollout> = runs.iter().filter(|r| !r.safe()).collect();
    assert!(
        bad.is_empty(),
        "{} of {n} runs penetrated, passed σ_s by more than one step, reached a joint stop, or \
         failed, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    assert!(
        activated >= n / 10,
        "too few runs meet an obstacle to test anything: {activated} of {n}"
    );
}

/// A regression test: the rollouts of `SETIK_OBSTACLE_ROLLOUTS=10000` that failed with a 5 mm
/// soft minimum (none of the CI default 1000), and pass with the default 1 cm.
/// Then:
/// four penetrate, down to −11.9 mm (past the 10 mm padding: the modelled arm itself enters
/// the obstacle), two more go 1.6 and 1.8 cm below σ_s = 2 cm (1.3–1.6 steps of motion). Each
/// time the obstacle task is active alone (mode 1: nothing above it inserted, no forced pass),
/// the command is not saturated, and its row is the exact derivative of σ (central differences
/// agree to 1e-8, checked on two of them); the solver gets J Δq = K(σ_s − σ) exactly. But a
/// second pair (another obstacle, or another body) lies within a few s of the closest one, and
/// the levels below move in the null space of the single aggregated row: they drive the second
/// pair in at up to 4.5 mm per 10 ms step while the first one opens. Over one step σ is then
/// far from linear (the soft minimum's curvature is about 1/s, s = 5 mm): in 0xefa37f6f0db,
/// predicted Δσ +0.34 mm, actual −0.56 mm, step after step. The four penetrating scenes do not
/// penetrate at 400 Hz (min 0.6 mm) nor with smoothing 0.02 (min 0.6 mm); with the plain
/// minimum (smoothing 0) one of them still does (−10.2 mm).
#[test]
fn rollouts_between_two_close_pairs_hold_the_clearance() {
    let base = setik::config::load_default().unwrap();
    let runs: Vec<Rollout> = REPLAYS.iter().map(|r| r.run(&base)).collect();
    for r in &runs {
        println!(
            "seed {:#x}: {} obstacles, {} samples penetrating, min distance {:.4} m, {:.2} steps \
             below min(σ_s, start): {}",
            r.seed, r.obstacles, r.penetrations, r.min_distance, r.pass_steps, r.note
        );
    }
    let bad = runs.iter().filter(|r| !r.safe()).count();
    assert_eq!(
        bad,
        0,
        "{bad} of {} replayed rollouts penetrate or pass σ_s by more than one step",
        runs.len()
    );
}

/// A rollout's scene written out (`scene` of its seed when it was found), so that it replays
/// whatever the generator draws now.
struct Replay {
    seed: u64,
    q0: [f64; 7],
    target: [f64; 3],
    xyzw: [f64; 4],
    obstacles: &'static str,
}

impl Replay {
    fn run(&self, base: &Config) -> Rollout {
        let cfg = default_with("nsb", self.obstacles, WRIST_ENTRY);
        let q = nalgebra::Quaternion::new(self.xyzw[3], self.xyzw[0], self.xyzw[1], self.xyzw[2]);
        let p1 = V::from(self.target);
        let wp = waypoint(
            &self.q0,
            p1,
            Some(UnitQuaternion::from_quaternion(q)),
            (0.1, 0.5),
        );
        let scene = Scene {
            p0: tip_at(base, &self.q0).translation.vector,
            p1,
            yaml: self.obstacles.to_string(),
            cfg,
            wp,
        };
        run_scene(self.seed, scene)
    }
}

/// The failing rollouts of SETIK_OBSTACLE_ROLLOUTS=10000, found at commit 7a2c16e; they fail
/// the same at 03ddd70 (1 cm bands for the default's table and self-collision tasks).
const REPLAYS: [Replay; 6] = [
    Replay {
        seed: 0x9a1873c0663,
        q0: [-1.1292702568050959, 2.937223821407477, -2.8990700468898902, 2.223952750202384, 2.0489799804720183, 3.723219563219664, 0.9255940157644211],
        target: [0.1781986333408343, -0.27812521709801225, 1.097062047107881],
        xyzw: [-0.3507708649589773, 0.27969300079729, -0.7566855257483, -0.47556139532552155],
        obstacles: "obstacles:\n  - {shape: sphere, center: [0.4173033814060784, 0.051350556460135005, 0.9133825691986415], radius: 0.03228137538532992}\n  - {shape: capsule, from: [0.1610341862117409, -0.02050219253806756, 1.184015379113405], to: [0.07297692191943181, 0.036407192666965765, 1.1944378033854195], radius: 0.06485526376822713}\n  - {shape: box, center: [0.26365381685465916, 0.18067611384323978, 0.2882473455710172], size: [0.10212019116273335, 0.12195582828600268, 0.14572240026525873], rpy: [1.0405482743334096, 1.1584219933140036, 0.9120833638147126]}\n  - {shape: box, center: [0.25312877676551154, -0.027573763772661353, 1.1836192304357074], size: [0.12594478129425607, 0.14859579925881244, 0.13466284708523454], rpy: [1.9523102040888523, -0.5209851991870836, -0.5680958140094248]}\n",
    },
    Replay {
        seed: 0xd73c06a4d25,
        q0: [-0.9648013279388219, 4.5447061607257275, -0.8765362358438158, 1.900559117576107, -1.710752797622252, 4.51355688401482, 0.6997317185678829],
        target: [-0.3770461952124608, -0.2891906184638734, 0.9384546733867237],
        xyzw: [-0.1382399828174919, -0.055735354357508524, -0.7972664200061202, 0.584935494696541],
        obstacles: "obstacles:\n  - {shape: box, center: [0.0603246698274303, -0.6408008480433973, 0.6076912295560567], size: [0.08975358851225856, 0.09697697813927167, 0.11464368508258], rpy: [2.1972842545115467, -1.2176123992514656, -2.5018081036903212]}\n  - {shape: box, center: [-0.06380669760226033, -0.43716015270349473, 0.4638531080475117], size: [0.15154251700627203, 0.07377560756220322, 0.09283116621742615], rpy: [-2.0045168972969787, 0.6915208661977674, -0.24792604315117295]}\n  - {shape: sphere, center: [-0.1777332751441304, -0.6721937927892315, 0.3927644350252622], radius: 0.04417627412416457}\n",
    },
    Replay {
        seed: 0xefa37f6f0db,
        q0: [0.8039616031543844, 2.707565602135392, 0.8607863951328669, 4.199263807483203, 0.6694257994142028, 4.495831755804347, -2.2578738969561254],
        target: [0.11360624613999762, -0.6443507252425293, 0.9248065198375667],
        xyzw: [-0.33388929762790104, -0.017262580774582623, -0.5046536827531287, -0.79595514994141],
        obstacles: "obstacles:\n  - {shape: sphere, center: [0.1542125914795357, -0.3688813095656047, 0.8840266456454309], radius: 0.061467746682891684}\n  - {shape: box, center: [0.3378849815672891, -0.6270914248921299, 0.7122822135626586], size: [0.10717127579335345, 0.07417463981821995, 0.12284795595825466], rpy: [-2.4715952898850695, -1.3687234224379647, -1.3187454090330288]}\n  - {shape: box, center: [-0.5200674515520729, -0.14478529953805525, 0.10873016367726263], size: [0.09772807716367479, 0.11216159269649462, 0.0687691063779443], rpy: [1.2823336675134813, 1.4935293729796988, -3.068118153007087]}\n  - {shape: box, center: [0.33761061912864015, -0.537959428457523, 1.0291395029040553], size: [0.1108508308244537, 0.15171711430927484, 0.08617868543128632], rpy: [0.8990975565156338, -1.1927177605131938, 2.4990264487737868]}\n",
    },
    Replay {
        seed: 0x120259c0baca,
        q0: [-0.8144809205764494, 1.6915660323328345, -1.156782165992723, 3.554662080447984, 0.09884806826756165, 3.3982042377804818, 3.0737009590337463],
        target: [0.274412080517355, 0.7431245303632857, 0.7773446036936766],
        xyzw: [0.4336865264160262, -0.2524304277684904, -0.21460627458724543, -0.8379373621277442],
        obstacles: "obstacles:\n  - {shape: capsule, from: [0.5872071977398282, 0.6576742610730111, 0.6134623390323972], to: [0.643211276938554, 0.6339505001145016, 0.5082479756626301], radius: 0.07666708174228948}\n  - {shape: sphere, center: [-0.0008056587706987583, 0.0041864327896263594, 0.782629720331965], radius: 0.05057918018593522}\n  - {shape: capsule, from: [-0.7271566001361977, 0.31369835719836997, 0.6370614128042917], to: [-0.6552749226405893, 0.2768973167505205, 0.6525192429672024], radius: 0.030039454073655093}\n  - {shape: sphere, center: [0.37755712373084327, 0.8126990013306006, 0.5148935862098946], radius: 0.04339417747093578}\n",
    },
    Replay {
        seed: 0xf9e7f59f058,
        q0: [1.8971619155413926, 4.650035110043643, -2.4581803594986487, 2.6759711806202975, 2.4090573870432364, 3.1195669557297583, 1.4282950655829154],
        target: [0.2258070971340909, 0.3995361099864948, 0.9945568594837559],
        xyzw: [-0.08624878714523322, 0.16190883227753314, 0.8325873611083577, -0.522632722730909],
        obstacles: "obstacles:\n  - {shape: sphere, center: [-0.27964854853833165, 0.1516300899256053, 0.8814755347619907], radius: 0.05632705333951357}\n  - {shape: box, center: [0.32036458036645876, 0.7106400449944192, 0.6201573861428215], size: [0.09528433638953966, 0.09217095635274836, 0.07852896139315364], rpy: [-0.49550581198481725, 0.8569409109883797, -1.1307452105751898]}\n  - {shape: sphere, center: [0.2551200689377748, 0.5904075910994833, 0.7700694154456416], radius: 0.04425930067417942}\n  - {shape: capsule, from: [0.07120110216830375, 0.7168511074837138, 0.6819203298679124], to: [0.1291441951402151, 0.8008322878687768, 0.7638643215306962], radius: 0.0718912567231598}\n",
    },
    Replay {
        seed: 0xc5e1f37f32a,
        q0: [0.3559879117888576, 3.11159994613623, 1.2866328016694455, 4.550545119020985, 1.0267311891885935, 3.8816665212000525, 1.4462110603721108],
        target: [0.5036519635206678, -0.3363080409516125, 0.3564526940809696],
        xyzw: [0.4320025395576217, -0.7198238818313855, 0.35995060893166253, -0.4070171299720522],
        obstacles: "obstacles:\n  - {shape: capsule, from: [0.1336635981110343, -0.6262697297207551, 0.6362082355863973], to: [0.02047980279434057, -0.5599739999256084, 0.6973450721808151], radius: 0.051731186934002554}\n  - {shape: box, center: [-0.1407400024487659, -0.10711059015226877, 0.6248951834585457], size: [0.1278110257756127, 0.08534681775085533, 0.08803168081230707], rpy: [2.1753188723975425, 0.11901743515362861, 0.953274464439346]}\n  - {shape: box, center: [0.13739514327577906, 0.13943990795534064, 0.9947035490609326], size: [0.06854896964741632, 0.14109633060341215, 0.13731160205516513], rpy: [2.004959255703204, 1.3415545152173962, 1.3606494543611554]}\n  - {shape: box, center: [0.30711306690788903, -0.31114721750514174, 0.6493393652406855], size: [0.06690752536306743, 0.14246630075015454, 0.11311493699081966], rpy: [-0.49959533200417017, 1.220737423345204, 3.031885614747684]}\n",
    },
];
