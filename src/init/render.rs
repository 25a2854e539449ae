//! The generated configuration as YAML text, a comment beside every number saying where it
//! came from.

use std::fmt::Write;
use std::path::{Component, Path, PathBuf};

use nalgebra::Vector3;

use super::sample::{
    Sampled, ACTIVATION_MIN, SAFETY_MIN, TWIN_DESIRED, W_BAND, W_SAFETY_PERCENTILE,
};
use super::{GeneratedBody, InitOptions, JointMargins, PADDING};
use crate::model::{JointKind, Model};

/// What the file is written from.
pub(crate) struct Input<'a> {
    pub(crate) options: &'a InitOptions,
    /// The embedded Jaco² default: the solver settings come from it.
    pub(crate) defaults: &'a crate::config::Config,
    pub(crate) model: &'a Model,
    pub(crate) bodies: &'a [GeneratedBody],
    /// Off-chain links no sweep bounds.
    pub(crate) left_out: &'a [crate::model::LeftOut],
    pub(crate) velocities: &'a [(f64, bool)],
    pub(crate) accelerations: &'a [(f64, String)],
    pub(crate) joints: &'a [JointMargins],
    pub(crate) sampled: &'a Sampled,
}

/// A number as YAML, to 0.1 mm / 0.1 mrad (values are metres or radians).
fn n(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

fn v3(v: &Vector3<f64>) -> String {
    format!("[{}, {}, {}]", n(v.x), n(v.y), n(v.z))
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| n(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// `to` relative to the directory `from` (both made absolute), else `to` absolute.
fn relative(from: &Path, to: &Path) -> PathBuf {
    let (Ok(from), Ok(to)) = (from.canonicalize(), to.canonicalize()) else {
        return to.to_path_buf();
    };
    let (f, t): (Vec<Component<'_>>, Vec<Component<'_>>) =
        (from.components().collect(), to.components().collect());
    let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..f.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c.as_os_str());
    }
    out
}

/// More joints than the pose task's six rows: the twins have a null space to act in.
fn redundant(model: &Model) -> bool {
    model.dof() > 6
}

pub(crate) fn render(i: &Input<'_>) -> String {
    let mut s = String::new();
    header(i, &mut s);
    robot(i, &mut s);
    solver(i, &mut s);
    collision(i, &mut s);
    let _ = writeln!(
        s,
        "hierarchy:                           # order = priority, first is highest"
    );
    joint_limits(i, &mut s);
    table(i, &mut s);
    self_collision(i, &mut s);
    obstacles(i, &mut s);
    manipulability(i, &mut s);
    let _ = writeln!(
        s,
        "  # The operational task: the tip's position and orientation (the Jaco² default's gains)."
    );
    let _ = writeln!(s, "  - name: ee_pose\n    task: pose\n    role: equality\n    gain: [2.0, 2.0, 2.0, 1.5, 1.5, 1.5]\n");
    node(i, &mut s);
    s
}

fn header(i: &Input<'_>, s: &mut String) {
    let o = i.options;
    let m = i.model;
    let _ = writeln!(
        s,
        "# setik configuration for the chain {} -> {} of {} ({} joints),",
        m.base,
        m.tip,
        o.urdf.display(),
        m.dof()
    );
    let _ = writeln!(s, "# written by `setik init` (setik {}) from the URDF alone. Every number says where it came from;", env!("CARGO_PKG_VERSION"));
    let _ = writeln!(s, "# the thresholds' meaning is in docs/configuration.md. Check it with `setik check FILE`, try it");
    let _ = writeln!(
        s,
        "# with `setik demo --config FILE` (a square in front of the home) and `setik simulate`."
    );
    let _ = writeln!(s, "#");
    let _ = writeln!(s, "# The paper's shape (Di Lillo et al. 2019, §III): safety tasks (set-based) -> the operational task");
    let _ = writeln!(s, "# -> one optimization twin per safety task. Sampled: {} seeded random configurations (seed {}),", i.sampled.samples, o.seed);
    let _ = writeln!(
        s,
        "# each joint inside its safety thresholds, continuous joints over (-pi, pi]."
    );
    let _ = writeln!(
        s,
        "# The rate the margins are chosen for: {} Hz.\n",
        n(o.rate_hz)
    );
}

fn robot(i: &Input<'_>, s: &mut String) {
    let o = i.options;
    let m = i.model;
    let urdf = match &o.out_dir {
        Some(dir) => relative(dir, &o.urdf),
        None => o.urdf.canonicalize().unwrap_or_else(|_| o.urdf.clone()),
    };
    let _ = writeln!(s, "robot:");
    let _ = writeln!(
        s,
        "  urdf: {}        # relative to this file",
        urdf.display()
    );
    let _ = writeln!(s, "  base: {}", m.base);
    let _ = writeln!(s, "  tip: {}", m.tip);
    let sm = i.sampled;
    if sm.home_chosen {
        let _ = writeln!(s, "  # Where simulate, demo and the loopback start: of the samples with every limited joint inside its");
        let _ = writeln!(s, "  # activation thresholds (by 0.05 more), the links two joints or more from the base 5 cm above");
        let _ = writeln!(s, "  # its plane and the tip within 0.6 of the largest reach (room every way), the one with the fewest");
        let _ = writeln!(
            s,
            "  # pairs of links in their bands ({ACTIVATION_MIN} m), and of those the largest"
        );
        let _ = writeln!(s, "  # w (scaled down where a pair is nearer than {TWIN_DESIRED} m). w = {:.4} there. Replace it with the arm's", sm.w_home);
        let _ = writeln!(s, "  # own home (a vendor's 'ready' pose) if it has one.");
    } else {
        let _ = writeln!(s, "  # --home, as given; w = {:.4} there.", sm.w_home);
    }
    let _ = writeln!(s, "  home: {}", list(&sm.home));
    let defaulted: Vec<_> = m
        .joints
        .iter()
        .zip(i.velocities)
        .filter(|(_, v)| !v.1)
        .collect();
    if !defaulted.is_empty() {
        let _ = writeln!(s, "  velocity_limits:                   # the URDF gives no <limit velocity> for these: set the real ones");
        for (j, (v, _)) in defaulted {
            let _ = writeln!(s, "    {}: {}", j.name, n(*v));
        }
    }
    let _ = writeln!(s);
}

/// The solver section: the embedded Jaco² default's, read from it so that the two cannot drift
/// apart, at the rate the joint margins were computed for.
fn solver(i: &Input<'_>, s: &mut String) {
    use crate::numeric::Human as H;
    let (p, t) = (&i.defaults.params, &i.defaults.timing);
    let _ = writeln!(s, "solver:                              # the Jaco² default's (config/jaco2_default.yaml says why)");
    let _ = writeln!(
        s,
        "  rate_hz: {}                       # the joint margins above count ticks at this rate",
        H(i.options.rate_hz)
    );
    let _ = writeln!(s, "  composition: {}", p.composition.name());
    let _ = writeln!(
        s,
        "  compensate_under_safety: {}",
        p.compensate_under_safety
    );
    let _ = writeln!(s, "  damping: {}", H(p.damping.max));
    let _ = writeln!(s, "  singular_value_threshold: {}", H(p.damping.threshold));
    let _ = writeln!(s, "  max_in_band: {}", p.max_in_band);
    let _ = writeln!(s, "  state_timeout_ms: {}\n", H(t.state_timeout_ms));
}

fn collision(i: &Input<'_>, s: &mut String) {
    let _ = writeln!(s, "# The arm's bodies, from the URDF's own geometry, in each link's frame: spheres and capsules as they");
    let _ = writeln!(s, "# are, a cylinder as the capsule on its axis with its radius (which encloses it), a box or a mesh as");
    let _ = writeln!(s, "# the capsule of least volume (of its principal axes and its frame's) that encloses every vertex:");
    let _ = writeln!(
        s,
        "# the radii are the geometry's own; `padding` is the software's margin on top."
    );
    let _ = writeln!(s, "# Links hanging off the chain from joints setik does not command (fingers) are fitted over every");
    let _ = writeln!(
        s,
        "# pose those joints' ranges give them together, on the chain link they hang from."
    );
    let _ = writeln!(s, "collision:\n  padding: {PADDING}\n  links:");
    for l in &i.model.chain_links {
        let bodies: Vec<_> = i.bodies.iter().filter(|b| b.link == l.name).collect();
        if bodies.is_empty() {
            continue;
        }
        let _ = writeln!(s, "    {}:", l.name);
        for b in bodies {
            let c = &b.capsule;
            // Rounded up, so the written body still encloses what it was fitted to.
            let r = (c.radius * 1e4).ceil() / 1e4 + 1e-4;
            let body = if (c.a - c.b).norm() < 1e-6 {
                format!("{{shape: sphere, center: {}, radius: {}}}", v3(&c.a), n(r))
            } else {
                format!(
                    "{{shape: capsule, from: {}, to: {}, radius: {}}}",
                    v3(&c.a),
                    v3(&c.b),
                    n(r)
                )
            };
            let _ = writeln!(s, "      - {body}   # {}", b.source);
        }
    }
    for crate::model::LeftOut { link, joint, why } in i.left_out {
        let _ = writeln!(s, "  # Left out: {link}, off the chain after {joint}: {why}. If it can reach anything, add");
        let _ = writeln!(
            s,
            "  # a body enclosing it over its motion to the chain link it hangs from."
        );
    }
    let _ = writeln!(s);
}

fn joint_limits(i: &Input<'_>, s: &mut String) {
    let m = i.model;
    let continuous: Vec<_> = m
        .joints
        .iter()
        .filter(|j| j.kind == JointKind::Continuous)
        .collect();
    if i.joints.is_empty() {
        let _ = writeln!(
            s,
            "  # No joint has position limits: no joint_limits entry."
        );
    } else {
        let _ = writeln!(s, "  # The joints' limits. sigma_s is held by the braking envelope at any acceleration limit");
        let _ = writeln!(s, "  # (docs/how-it-works.md), which slows a joint before its band by as much as its braking distance");
        let _ = writeln!(s, "  # v^2/2a + v*dt needs; so the margins count ticks at full speed v*dt: the band (activation_margin_rad)");
        let _ = writeln!(s, "  # at least 2 ticks and 0.03 rad, so no tick crosses it; the safety margin from the URDF's limit at");
        let _ = writeln!(s, "  # least 3 ticks and 0.05 rad, what a driver lagging a few ticks may overrun. Rounded up to 0.01.");
        let _ = writeln!(s, "  - name: joint_limits\n    task: joint_limits\n    role: set_based\n    gain: 2.0\n    release_rate: 0.01");
        if redundant(m) {
            let _ = writeln!(s, "    twin: true\n    twin_gain: 0.5");
        }
        let _ = writeln!(s, "    joints:");
        for jm in i.joints {
            let j = &m.joints[jm.joint];
            let _ = writeln!(
                s,
                "      {}: {{safety: {}, activation_margin_rad: {}}}   # URDF [{}, {}]; v {} a {}: braking {}",
                j.name,
                list(&jm.safety),
                n(jm.activation),
                n(j.lower),
                n(j.upper),
                n(i.velocities[jm.joint].0),
                n(i.accelerations[jm.joint].0),
                n(jm.braking)
            );
        }
    }
    for j in continuous {
        let _ = writeln!(
            s,
            "  # {} is continuous (no limits): to limit it, list it under joints with its own",
            j.name
        );
        let _ = writeln!(s, "  # thresholds, {}: {{safety: [lower, upper]}}", j.name);
    }
    let _ = writeln!(s);
}

fn distance_keys(s: &mut String, twin: bool, model: &Model) {
    let twin = twin && redundant(model);
    let _ = writeln!(s, "    gain: 2.0\n    safety_min: {SAFETY_MIN}\n    activation_min: {ACTIVATION_MIN}\n    release_rate: 0.005");
    if twin {
        let _ = writeln!(
            s,
            "    twin: true\n    twin_desired: {TWIN_DESIRED}\n    twin_gain: 0.5"
        );
    }
}

fn table(i: &Input<'_>, s: &mut String) {
    let sm = i.sampled;
    let on = i.options.table;
    let _ = writeln!(s, "  # The table: the plane z = 0 of {}, the links that can reach it (two joints or more from the", i.model.base);
    let _ = writeln!(s, "  # base, below {ACTIVATION_MIN} m in some sample). No twin: pushed down by an unreachable goal, a twin lifting the");
    let _ = writeln!(
        s,
        "  # hand makes the task alternate (config/jaco2_default.yaml)."
    );
    for (l, why) in &sm.table_left_out {
        let _ = writeln!(s, "  # {l} left out: {why}.");
    }
    if sm.table_links.is_empty() {
        let _ = writeln!(s, "  # No link can reach it: no table entry.\n");
        return;
    }
    let mut level = String::new();
    let links: Vec<_> = sm.table_links.iter().map(|(l, _)| l.as_str()).collect();
    let _ = writeln!(level, "  - name: table\n    task: plane\n    role: set_based\n    links: [{}]\n    normal: [0, 0, 1]\n    point: [0, 0, 0]", links.join(", "));
    distance_keys(&mut level, false, i.model);
    if on {
        let _ = writeln!(s, "  # On (--table): the arm stands on it.\n{level}");
    } else {
        let _ = writeln!(s, "  # Off: `setik init` was not told the arm stands on a table (--table). To turn it on, remove the");
        let _ = writeln!(s, "  # '#' before each line of the entry.");
        for line in level.lines() {
            let _ = writeln!(s, "  #{}", line.strip_prefix("  ").unwrap_or(line));
        }
        let _ = writeln!(s);
    }
}

fn self_collision(i: &Input<'_>, s: &mut String) {
    let sm = i.sampled;
    let _ = writeln!(s, "  # Self-collision, the pairs chosen as MoveIt's Setup Assistant chooses its allowed-collision matrix:");
    let _ = writeln!(s, "  # of the {} pairs of links with bodies at least two joints apart (closer ones always touch at", sm.candidates.len());
    let _ = writeln!(s, "  # their joint), {} are kept; left out are those in the band (< {ACTIVATION_MIN} m, padded) at home, those in", sm.pairs.len());
    let _ = writeln!(s, "  # their band or in contact in {}% or more of the {} samples (the Setup Assistant's 'always'), and those never within {TWIN_DESIRED} m", super::sample::ALWAYS_FRACTION * 100.0, sm.samples);
    let _ = writeln!(s, "  # (the twin's) in any.");
    for p in &sm.candidates {
        if let Some(why) = &p.out {
            let _ = writeln!(s, "  #   left out: [{}, {}]: {why}", p.a, p.b);
        }
    }
    if sm.pairs.is_empty() {
        let _ = writeln!(s, "  # None is left: no self_collision entry.\n");
        return;
    }
    let _ = writeln!(
        s,
        "  - name: self_collision\n    task: self_collision\n    role: set_based\n    pairs:"
    );
    for p in &sm.pairs {
        let _ = writeln!(
            s,
            "      - [{}, {}]   # nearest {:.3} m; in the band in {}, in contact in {} of {} samples; {:.3} m at home",
            p.a, p.b, p.closest, p.near, p.contacts, sm.samples, p.at_home
        );
    }
    distance_keys(s, true, i.model);
    let _ = writeln!(s);
}

fn obstacles(i: &Input<'_>, s: &mut String) {
    let links = &i.sampled.obstacle_links;
    if links.is_empty() {
        return;
    }
    let _ = writeln!(s, "  # Live obstacles (~/obstacles, visualization_msgs/MarkerArray; docs/collisions.md) against the links");
    let _ = writeln!(
        s,
        "  # two joints or more from the base. Empty until something is published."
    );
    let _ = writeln!(
        s,
        "  - name: obstacles\n    task: obstacle_distance\n    role: set_based\n    links: [{}]",
        links.join(", ")
    );
    distance_keys(s, true, i.model);
    let _ = writeln!(s);
}

fn manipulability(i: &Input<'_>, s: &mut String) {
    let sm = i.sampled;
    let pct: Vec<String> = sm
        .w_percentiles
        .iter()
        .map(|(p, w)| format!("P{p} {w:.2e}"))
        .collect();
    let _ = writeln!(s, "  # Away from singularities: w = sqrt(det(J J^T)) of the 6x{} pose Jacobian, on this arm's own scale.", i.model.dof());
    let _ = writeln!(
        s,
        "  # Over the samples: {}; max {:.3e}; {:.3e} at home.",
        pct.join(", "),
        sm.w_max,
        sm.w_home
    );
    let _ = writeln!(s, "  # sigma_s = P{W_SAFETY_PERCENTILE} (two significant digits), sigma_a = sigma_s * {}; its own", 1.0 + W_BAND);
    let _ = writeln!(s, "  # singular_value_threshold = sigma_s, since w's gradient is short (config/jaco2_default.yaml).");
    let _ = writeln!(s, "  - name: manipulability\n    task: manipulability\n    role: set_based\n    jacobian: pose\n    gain: 2.0");
    let _ = writeln!(
        s,
        "    safety_min: {:.2e}\n    activation_min: {:.2e}\n    release_rate: {:.2e}\n    singular_value_threshold: {:.2e}",
        sm.w_safety,
        sm.w_activation,
        super::sample::significant(0.5 * (sm.w_activation - sm.w_safety)),
        sm.w_safety
    );
    if redundant(i.model) {
        let _ = writeln!(s, "    twin: true\n    twin_gain: 0.2                   # twin_desired: 1.5 x the sampled maximum (the default)");
    }
    let _ = writeln!(s);
}

fn node(i: &Input<'_>, s: &mut String) {
    let _ = writeln!(
        s,
        "node:\n  incoming_command_timeout: 0.1      # [s] MoveIt Servo's default"
    );
    let _ = writeln!(s, "  # [rad/s^2] per joint, chain order:");
    for (j, (a, why)) in i.model.joints.iter().zip(i.accelerations) {
        let _ = writeln!(s, "  #   {}: {} ({why})", j.name, n(*a));
    }
    let a: Vec<f64> = i.accelerations.iter().map(|(a, _)| *a).collect();
    let _ = writeln!(s, "  max_joint_acceleration: {}", list(&a));
}
