//! What seeded random configurations tell about an arm: its manipulability's scale, which pairs
//! of links can meet, which links reach the table, and a home.

use nalgebra::Matrix6;

use super::{GeneratedBody, InitError, InitOptions, JointMargins, PADDING};
use crate::collision::{geometry::capsule_capsule, Body};
use crate::model::{forward_kinematics, Data, Model};
use crate::numeric::SplitMix64;

/// The distance tasks' thresholds the pairs are judged by [m, padded bodies]: the Jaco²
/// default's (docs/collisions.md).
pub(crate) const SAFETY_MIN: f64 = 0.02;
/// Their activation threshold [m].
pub(crate) const ACTIVATION_MIN: f64 = 0.03;
/// Their twins' desired distance, the farthest any of them acts [m].
pub(crate) const TWIN_DESIRED: f64 = 0.06;
/// The percentiles of w reported in the file.
pub(crate) const PERCENTILES: [f64; 5] = [0.1, 1.0, 5.0, 50.0, 99.0];
/// σ_s of the manipulability: this percentile of w over the samples. The Jaco²'s hand-tuned
/// 0.005 is its P6; the P5 of the three 7-joint arms checked is 0.0025–0.0039, the UR5e's
/// 0.00048 (w of a 6×6 Jacobian is on another scale; docs/collisions.md).
pub(crate) const W_SAFETY_PERCENTILE: f64 = 5.0;
/// σ_a − σ_s, as a fraction of σ_s.
pub(crate) const W_BAND: f64 = 0.2;

/// A pair in its band (nearer than the activation threshold, padded, or in contact) in this
/// fraction of the samples or more is "always" near, as the Setup Assistant's default ("min.
/// collisions for always-colliding pairs", 95 %), counted on the band since a pair always in
/// it would act always: a pair apart only in a few corners of the joint space would hold the
/// arm out of most of it.
pub(crate) const ALWAYS_FRACTION: f64 = 0.95;

/// The home's tip is at most this fraction of the largest reach seen from the base.
pub(crate) const HOME_REACH: f64 = 0.6;

/// Whether `near` of `samples` count as always.
pub(crate) fn always_near(near: usize, samples: usize) -> bool {
    near as f64 >= ALWAYS_FRACTION * samples as f64
}

/// A self-collision pair and what the samples showed of it.
#[derive(Debug, Clone)]
pub(crate) struct Pair {
    pub(crate) a: String,
    pub(crate) b: String,
    /// The smallest padded distance seen [m].
    pub(crate) closest: f64,
    /// Samples with the padded bodies in contact.
    pub(crate) contacts: usize,
    /// Samples with them in the band or in contact.
    pub(crate) near: usize,
    /// The padded distance at home [m].
    pub(crate) at_home: f64,
    /// Why it is left out, if it is.
    pub(crate) out: Option<String>,
}

/// What the samples gave.
#[derive(Debug, Clone)]
pub(crate) struct Sampled {
    pub(crate) samples: usize,
    pub(crate) home: Vec<f64>,
    /// Chosen from the samples (false: `--home`).
    pub(crate) home_chosen: bool,
    pub(crate) w_home: f64,
    pub(crate) w_max: f64,
    /// (percentile, w).
    pub(crate) w_percentiles: Vec<(f64, f64)>,
    pub(crate) w_safety: f64,
    pub(crate) w_activation: f64,
    /// The pairs at least two joints apart, each judged.
    pub(crate) candidates: Vec<Pair>,
    /// The pairs kept.
    pub(crate) pairs: Vec<Pair>,
    /// Links that can reach the table, and their lowest point at home [m].
    pub(crate) table_links: Vec<(String, f64)>,
    /// Links two joints or more from the base left out of the table task, and why.
    pub(crate) table_left_out: Vec<(String, String)>,
    /// The links against live obstacles.
    pub(crate) obstacle_links: Vec<String>,
}

/// The padded bodies of the generated configuration, as the controller places them.
fn placed(model: &Model, bodies: &[GeneratedBody]) -> Vec<Body> {
    bodies
        .iter()
        .map(|b| {
            Body::on_link(model, &b.link, b.capsule, PADDING).expect("bodies are on chain links")
        })
        .collect()
}

/// A configuration inside every safety threshold; continuous joints anywhere in (−π, π].
fn random_q(model: &Model, joints: &[JointMargins], rng: &mut SplitMix64) -> Vec<f64> {
    model
        .joints
        .iter()
        .enumerate()
        .map(|(k, j)| {
            let (lo, hi) = match joints.iter().find(|m| m.joint == k) {
                Some(m) => (m.safety[0], m.safety[1]),
                None if j.lower.is_finite() && j.upper.is_finite() => (j.lower, j.upper),
                None => (-std::f64::consts::PI, std::f64::consts::PI),
            };
            lo + (hi - lo) * rng.next_f64()
        })
        .collect()
}

/// w = √det(J Jᵀ) of the 6×n pose Jacobian (the manipulability task's, `jacobian: pose`).
fn manipulability(data: &Data) -> f64 {
    let j = &data.jacobian;
    let jjt: Matrix6<f64> = j * j.transpose();
    jjt.determinant().max(0.0).sqrt()
}

/// What one configuration shows.
struct Seen {
    w: f64,
    /// The tip's distance from the base origin [m].
    reach: f64,
    /// Per candidate pair, the padded distance [m].
    pair: Vec<f64>,
    /// Per chain link (index into the link list), the lowest point of its padded bodies [m].
    lowest: Vec<f64>,
}

/// The link pairs at least two moving joints apart (a pair closer is always in contact at its
/// joint), both with bodies.
fn candidate_links(model: &Model, bodies: &[GeneratedBody]) -> (Vec<String>, Vec<(usize, usize)>) {
    let links: Vec<String> = model
        .chain_links
        .iter()
        .filter(|l| bodies.iter().any(|b| b.link == l.name))
        .map(|l| l.name.clone())
        .collect();
    let frame = |name: &str| model.chain_link(name).map(|l| l.frame).unwrap_or(0);
    let mut pairs = Vec::new();
    for a in 0..links.len() {
        for b in a + 1..links.len() {
            if frame(&links[b]).abs_diff(frame(&links[a])) >= 2 {
                pairs.push((a, b));
            }
        }
    }
    (links, pairs)
}

fn look(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    placed: &[Body],
    links: &[String],
    pairs: &[(usize, usize)],
) -> Seen {
    forward_kinematics(model, data, q);
    let world: Vec<_> = placed
        .iter()
        .map(|b| (b.link.as_str(), b.world(data)))
        .collect();
    let of = |k: usize| {
        world
            .iter()
            .filter(move |(l, _)| *l == links[k])
            .map(|(_, c)| c)
    };
    let pair = pairs
        .iter()
        .map(|&(a, b)| {
            of(a)
                .flat_map(|ca| of(b).map(move |cb| capsule_capsule(ca, cb).distance))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let lowest = (0..links.len())
        .map(|k| {
            of(k)
                .map(|c| c.a.z.min(c.b.z) - c.radius)
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    Seen {
        reach: data.tip.translation.vector.norm(),
        w: manipulability(data),
        pair,
        lowest,
    }
}

/// Sample the arm: w's distribution, the pairs, the table's links, the home.
pub(crate) fn sample(
    o: &InitOptions,
    model: &Model,
    bodies: &[GeneratedBody],
    joints: &[JointMargins],
) -> Result<Sampled, InitError> {
    let placed = placed(model, bodies);
    let (links, pair_index) = candidate_links(model, bodies);
    let frame = |name: &str| model.chain_link(name).map(|l| l.frame).unwrap_or(0);
    let mut data = model.data();
    let mut rng = SplitMix64(o.seed);
    let mut ws = Vec::with_capacity(o.samples);
    let mut closest = vec![f64::INFINITY; pair_index.len()];
    let mut contacts = vec![0usize; pair_index.len()];
    let mut near = vec![0usize; pair_index.len()];
    let mut lowest = vec![f64::INFINITY; links.len()];
    let mut configurations = Vec::with_capacity(o.samples);
    for _ in 0..o.samples {
        let q = random_q(model, joints, &mut rng);
        let s = look(model, &mut data, &q, &placed, &links, &pair_index);
        for (k, d) in s.pair.iter().enumerate() {
            closest[k] = closest[k].min(*d);
            contacts[k] += usize::from(*d <= 0.0);
            near[k] += usize::from(*d < ACTIVATION_MIN);
        }
        for (k, z) in s.lowest.iter().enumerate() {
            lowest[k] = lowest[k].min(*z);
        }
        ws.push(s.w);
        configurations.push((q, s));
    }
    let always = |k: usize| always_near(near[k], o.samples);
    let (home, home_chosen) = match &o.home {
        Some(q) => (given_home(model, q)?, false),
        None => (
            choose_home(
                joints,
                &configurations,
                &links,
                &pair_index,
                &always,
                &frame,
            )?,
            true,
        ),
    };
    let at_home = look(model, &mut data, &home, &placed, &links, &pair_index);
    let mut candidates: Vec<Pair> = pair_index
        .iter()
        .enumerate()
        .map(|(k, &(a, b))| Pair {
            a: links[a].clone(),
            b: links[b].clone(),
            closest: closest[k],
            contacts: contacts[k],
            near: near[k],
            at_home: at_home.pair[k],
            out: None,
        })
        .collect();
    // The Setup Assistant's rule: leave out pairs in contact at the default pose (here: in the
    // band at home, where the task would act from the start), in contact in 95 % of the samples,
    // and never near in any (here: never within the farthest threshold that acts, the twin's).
    for p in &mut candidates {
        p.out = if p.at_home < ACTIVATION_MIN {
            Some(format!("{:.3} m apart at home", p.at_home))
        } else if always_near(p.near, o.samples) {
            Some(format!(
                "in the band in {} of {} samples",
                p.near, o.samples
            ))
        } else if p.closest >= TWIN_DESIRED {
            Some(format!("never nearer than {:.3} m", p.closest))
        } else {
            None
        };
    }
    clear_at_home(model, &home, &placed, &links, &pair_index, &mut candidates);
    let pairs = candidates
        .iter()
        .filter(|p| p.out.is_none())
        .cloned()
        .collect();
    let mut sorted = ws.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |p: f64| {
        sorted[(((p / 100.0) * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
    };
    let w_safety = significant(pct(W_SAFETY_PERCENTILE));
    let (table_links, table_left_out) = table(&links, &lowest, &at_home.lowest, &frame);
    Ok(Sampled {
        samples: o.samples,
        w_home: at_home.w,
        w_max: *sorted.last().unwrap_or(&0.0),
        w_percentiles: PERCENTILES.iter().map(|&p| (p, pct(p))).collect(),
        w_safety,
        w_activation: significant(w_safety * (1.0 + W_BAND)),
        home,
        home_chosen,
        candidates,
        pairs,
        table_links,
        table_left_out,
        obstacle_links: links.iter().filter(|l| frame(l) >= 2).cloned().collect(),
    })
}

/// The task's σ is the soft minimum of its pairs' distances (src/task/distance.rs), below the
/// nearest: pairs each out of the band at home can still put σ in it. While they do, the pair
/// nearest at home is left out too.
fn clear_at_home(
    model: &Model,
    home: &[f64],
    placed: &[Body],
    links: &[String],
    pair_index: &[(usize, usize)],
    candidates: &mut [Pair],
) {
    let mut data = model.data();
    forward_kinematics(model, &mut data, home);
    let world: Vec<_> = placed
        .iter()
        .map(|b| (b.link.as_str(), b.world(&data)))
        .collect();
    let s = crate::config::DEFAULT_SMOOTHING;
    loop {
        let kept: Vec<usize> = (0..candidates.len())
            .filter(|k| candidates[*k].out.is_none())
            .collect();
        let mut sum = 0.0;
        for &k in &kept {
            let (a, b) = pair_index[k];
            for (_, ca) in world.iter().filter(|(l, _)| *l == links[a]) {
                for (_, cb) in world.iter().filter(|(l, _)| *l == links[b]) {
                    sum += (-capsule_capsule(ca, cb).distance / s).exp();
                }
            }
        }
        let sigma = -s * sum.ln();
        if kept.is_empty() || sigma >= ACTIVATION_MIN + 0.1 * (ACTIVATION_MIN - SAFETY_MIN) {
            return;
        }
        let nearest = kept
            .into_iter()
            .min_by(|x, y| candidates[*x].at_home.total_cmp(&candidates[*y].at_home))
            .expect("not empty");
        let p = &mut candidates[nearest];
        p.out = Some(format!(
            "{:.3} m apart at home, the nearest pair there: with it the task's sigma at home (the soft minimum of its pairs) was {sigma:.3} m, in its band",
            p.at_home
        ));
    }
}

/// Two significant digits, for thresholds a person reads.
pub(crate) fn significant(x: f64) -> f64 {
    if x <= 0.0 || !x.is_finite() {
        return 0.0;
    }
    let scale = 10f64.powf(x.log10().floor() - 1.0);
    (x / scale).round() * scale
}

/// `--home`, checked.
fn given_home(model: &Model, q: &[f64]) -> Result<Vec<f64>, InitError> {
    let bad = |value: String, allowed: String| InitError::Option {
        what: "--home",
        value,
        allowed,
    };
    if q.len() != model.dof() {
        return Err(bad(
            format!("{q:?}"),
            format!(
                "{} values, one per joint: {}",
                model.dof(),
                model.joint_names().join(", ")
            ),
        ));
    }
    for (v, j) in q.iter().zip(&model.joints) {
        if !(v.is_finite() && (j.lower..=j.upper).contains(v)) {
            return Err(bad(
                v.to_string(),
                format!("joint {} within [{}, {}]", j.name, j.lower, j.upper),
            ));
        }
    }
    Ok(q.to_vec())
}

/// The home: of the samples with every limited joint inside its activation thresholds (by 0.05
/// more), the links two joints or more from the base at least 5 cm above its plane and the tip
/// within [`HOME_REACH`] of the largest reach, the one
/// with the fewest pairs (not always near) in their bands, and of those the largest w, scaled
/// down where a pair out of its band is nearer than the twins keep.
fn choose_home(
    joints: &[JointMargins],
    configurations: &[(Vec<f64>, Seen)],
    links: &[String],
    pairs: &[(usize, usize)],
    always: &dyn Fn(usize) -> bool,
    frame: &dyn Fn(&str) -> usize,
) -> Result<Vec<f64>, InitError> {
    let inside = |q: &[f64]| {
        joints.iter().all(|m| {
            let v = q[m.joint];
            v >= m.safety[0] + m.activation + 0.05 && v <= m.safety[1] - m.activation - 0.05
        })
    };
    let above = |s: &Seen| (0..links.len()).all(|k| frame(&links[k]) < 2 || s.lowest[k] >= 0.05);
    // Room to move every way: w grows with the reach, and the largest is at the workspace's
    // edge, where a 15 cm square (setik demo's) runs into the manipulability threshold.
    let max_reach = configurations
        .iter()
        .map(|(_, s)| s.reach)
        .fold(0.0, f64::max);
    let room = |s: &Seen| s.reach <= HOME_REACH * max_reach;
    let judged = || (0..pairs.len()).filter(|k| !always(*k));
    let in_band = |s: &Seen| judged().filter(|k| s.pair[*k] < ACTIVATION_MIN).count();
    let clearance = |s: &Seen| {
        judged()
            .map(|k| s.pair[k])
            .filter(|d| *d >= ACTIVATION_MIN)
            .fold(f64::INFINITY, f64::min)
    };
    let score = |s: &Seen| s.w * (clearance(s) / TWIN_DESIRED).min(1.0);
    let mut joints_ok = 0;
    // The best so far: its configuration, its pairs in band, its score.
    let mut best: Option<(&[f64], usize, f64)> = None;
    for c in configurations {
        if !inside(&c.0) {
            continue;
        }
        joints_ok += 1;
        if !above(&c.1) || !room(&c.1) {
            continue;
        }
        let (n, w) = (in_band(&c.1), score(&c.1));
        if best.is_none_or(|(_, bn, bw)| n < bn || (n == bn && w > bw)) {
            best = Some((&c.0, n, w));
        }
    }
    // Rounded as the file writes it (0.1 mrad), so that the home loaded is the home judged.
    best.map(|(q, _, _)| q.iter().map(|v| (v * 1e4).round() / 1e4).collect())
        .ok_or(InitError::NoHome {
            samples: configurations.len(),
            joints_inside: joints_ok,
        })
}

/// The links that can reach the base's plane (two joints or more from the base, and below the
/// activation threshold in some sample), and those left out with why.
#[allow(clippy::type_complexity)]
fn table(
    links: &[String],
    lowest: &[f64],
    at_home: &[f64],
    frame: &dyn Fn(&str) -> usize,
) -> (Vec<(String, f64)>, Vec<(String, String)>) {
    let mut on = Vec::new();
    let mut off = Vec::new();
    for (k, l) in links.iter().enumerate() {
        if frame(l) < 2 {
            continue;
        }
        if lowest[k] >= ACTIVATION_MIN {
            off.push((
                l.clone(),
                format!(
                    "never below {ACTIVATION_MIN} m in any sample (lowest {:.3} m)",
                    lowest[k]
                ),
            ));
        } else if at_home[k] < ACTIVATION_MIN + 0.01 {
            off.push((
                l.clone(),
                format!(
                    "{:.3} m above the plane at home: in the band from the start",
                    at_home[k]
                ),
            ));
        } else {
            on.push((l.clone(), at_home[k]));
        }
    }
    (on, off)
}
