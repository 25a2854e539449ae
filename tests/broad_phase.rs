//! The distance tasks' broad phase (src/task/distance.rs, `Distance::with_broad_phase`): an
//! obstacle farther than every threshold that acts, plus the soft minimum's negligible tail,
//! is not computed, and nothing the solver does changes for it.

mod common;

use setik::collision::{random_sphere, Capsule, Obstacle, ObstacleSet};
use setik::config::SplitMix64;

/// 252 far spheres added to a near scene of four (256 slots) change neither σ nor the command (to 1e-12); alone,
/// they leave the task with no pair (σ infinite, no closest pair: nothing stale to report),
/// where without the broad phase σ would be their distance, about 2 m.
#[test]
fn far_obstacles_are_left_out_and_change_nothing() {
    let cfg = setik::config::load_default().unwrap();
    let level = cfg.hierarchy.index_of("obstacles").unwrap();
    // One solver per scene (a solver keeps state from step to step), the same configurations.
    let (mut a, mut b, mut c) = (
        cfg.solver().unwrap(),
        cfg.solver().unwrap(),
        cfg.solver().unwrap(),
    );
    let mut rng = SplitMix64(0xb0_ad);
    let far: Vec<Obstacle> = (0..252)
        .map(|_| random_sphere(&mut rng, (2.0, 3.0), 0.05))
        .collect();
    let near: Vec<Obstacle> = (0..4)
        .map(|_| random_sphere(&mut rng, (0.3, 0.7), 0.04))
        .collect();
    let both: Vec<Obstacle> = near.iter().chain(&far).copied().collect();
    a.shared_mut().obstacles.copy_from(&near).unwrap();
    b.shared_mut().obstacles.copy_from(&both).unwrap();
    c.shared_mut().obstacles.copy_from(&far).unwrap();
    let (mut oa, mut ob, mut oc) = (a.output(), b.output(), c.output());
    let mut compared = 0;
    for _ in 0..50 {
        let q = common::random_q(&cfg.model, &mut rng);
        let (ra, rb) = (a.step(&q, &mut oa), b.step(&q, &mut ob));
        assert_eq!(ra.is_ok(), rb.is_ok());
        if ra.is_err() {
            continue;
        }
        let (s_near, s_both) = (oa.value[level], ob.value[level]);
        assert!(
            s_near == s_both || (s_near - s_both).abs() <= 1e-12,
            "σ {s_near} vs {s_both}"
        );
        for (x, y) in oa.qdot.iter().zip(&ob.qdot) {
            assert!((x - y).abs() <= 1e-12, "q̇ {x} vs {y}");
        }
        c.step(&q, &mut oc).unwrap();
        assert!(
            oc.value[level].is_infinite(),
            "σ with only far obstacles: {}",
            oc.value[level]
        );
        compared += 1;
    }
    assert!(compared > 40, "{compared} configurations compared");
}

/// An obstacle within reach is never left out: one sphere from touching the hand to beyond the
/// broad phase's reach for the default's task (0.33 m: the twin's 6 cm, plus 20 s of the soft
/// minimum's tail, plus s·ln(4 bodies × 256 slots)). Wherever its true distance is within the
/// reach, σ in the solver's step is finite and at most that distance; where it is within the
/// twin's 6 cm plus the tail, σ is that of the task without the broad phase (to s·e⁻²⁰ per
/// pair); beyond the reach, σ stays beyond every threshold that acts (the twin's 6 cm).
#[test]
fn an_obstacle_within_reach_is_always_computed() {
    let cfg = setik::config::load_default().unwrap();
    let level = cfg.hierarchy.index_of("obstacles").unwrap();
    let task = cfg.hierarchy.levels[level].task().as_distance().unwrap();
    let reach = task.broad_phase_reach();
    assert!((0.3..0.35).contains(&reach), "reach {reach}");
    let mut every = task.clone().without_broad_phase();
    let mut solver = cfg.solver().unwrap();
    let mut out = solver.output();
    let q = setik::simulation::JACO2_HOME;
    solver.step(&q, &mut out).unwrap();
    let tip = solver.data().tip.translation.vector;
    let mut set = ObstacleSet::with_capacity(1);
    let mut row = vec![0.0; cfg.model.dof()];
    let (mut within, mut beyond) = (0, 0);
    for k in 0..60 {
        let centre = tip + nalgebra::Vector3::new(0.0, 0.0, 0.15 + 0.5 * k as f64 / 59.0);
        let sphere = [Obstacle::Capsule(Capsule::sphere(centre, 0.01))];
        set.copy_from(&sphere).unwrap();
        solver.shared_mut().obstacles.copy_from(&sphere).unwrap();
        solver.step(&q, &mut out).unwrap();
        let sigma = out.value[level];
        let data = solver.data();
        let exact = every.exact_min(data, &set).unwrap().distance;
        let sigma_every = every.soft_min(&cfg.model, data, &set, &mut row);
        if exact <= reach {
            within += 1;
            assert!(
                sigma.is_finite() && sigma <= exact,
                "a sphere {exact} m away: σ {sigma}"
            );
        }
        if exact <= 0.06 + 20.0 * 0.01 {
            assert!(
                (sigma - sigma_every).abs() <= 0.01 * 2.1e-9 * 8.0,
                "a sphere {exact} m away: σ {sigma}, without the broad phase {sigma_every}"
            );
        } else if exact > reach {
            beyond += 1;
            assert!(sigma > 0.06, "a sphere {exact} m away: σ {sigma}");
        }
    }
    assert!(
        within > 20 && beyond > 10,
        "{within} within reach, {beyond} beyond"
    );
}

/// The default's self-collision pairs the broad phase leaves out (bounding spheres farther
/// apart than the twin's clearance plus the soft minimum's tail) change neither σ nor J where a
/// threshold acts, at 5000 random configurations; where none does, σ stays beyond them all (or
/// infinite: every pair left out).
#[test]
fn far_self_collision_pairs_are_left_out_and_change_nothing() {
    let cfg = setik::config::load_default().unwrap();
    let k = cfg.hierarchy.index_of("self_collision").unwrap();
    let mut culled = cfg.hierarchy.levels[k]
        .task()
        .as_distance()
        .unwrap()
        .clone();
    let reach = culled.broad_phase_reach();
    assert!(reach.is_finite(), "the config builder sets the broad phase");
    let mut every = culled.clone().without_broad_phase();
    let (model, mut data) = (&cfg.model, cfg.model.data());
    let (mut row_culled, mut row_every) = (vec![0.0; model.dof()], vec![0.0; model.dof()]);
    let mut rng = SplitMix64(0x5e1f_c011);
    let (mut none_in_reach, mut compared) = (0, 0);
    for _ in 0..5000 {
        let q = common::random_q(model, &mut rng);
        setik::model::forward_kinematics(model, &mut data, &q);
        let s_culled = culled.soft_min(model, &data, &ObstacleSet::default(), &mut row_culled);
        let s_every = every.soft_min(model, &data, &ObstacleSet::default(), &mut row_every);
        // The farthest threshold that acts: the twin's 6 cm clearance. Beyond it neither the
        // task nor its twin acts, and the broad phase need only keep σ beyond it too.
        let clearance = 0.06;
        if s_every > clearance {
            assert!(
                s_culled > clearance,
                "σ {s_culled}, with every pair {s_every}"
            );
            if s_culled.is_infinite() {
                none_in_reach += 1;
                assert!(row_culled.iter().all(|v| *v == 0.0));
            }
            continue;
        }
        compared += 1;
        assert!(
            (s_culled - s_every).abs() <= 1e-12,
            "σ {s_culled} vs {s_every}"
        );
        for (x, y) in row_culled.iter().zip(&row_every) {
            assert!((x - y).abs() <= 1e-12, "J {x} vs {y}");
        }
    }
    assert!(
        compared > 20,
        "only {compared} configurations within a threshold"
    );
    eprintln!(
        "{compared} of 5000 configurations within the twin's clearance, σ and J equal; every pair \
         out of reach at {none_in_reach} (reach {reach:.3} m)"
    );
}
