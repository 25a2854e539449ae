//! Forward kinematics, Jacobian and model construction, checked against independent oracles:
//! Kinova's own URDF, the reference pose table and DH parameters of `JACO2.md`, the planar 3R
//! closed form, and hand-composed transforms for inline URDFs.

mod common;
use common::fk;

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix3, Matrix4, Matrix6xX, Vector3};
use setik::config::SplitMix64;
use setik::model::JointKind;
use setik::{Data, Model, ModelError, StepError};

const EE: &str = "j2s7s300_end_effector";

fn rotation(data: &Data) -> Matrix3<f64> {
    data.tip.rotation.to_rotation_matrix().into_inner()
}

// --- Independent transform helpers (explicit matrices, not the crate's URDF code) -------------

fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
fn rpy(r: f64, p: f64, y: f64) -> Matrix3<f64> {
    rz(y) * ry(p) * rx(r)
}

fn hom(r: Matrix3<f64>, p: Vector3<f64>) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    t.fixed_view_mut::<3, 1>(0, 3).copy_from(&p);
    t
}

fn urdf_origin(xyz: [f64; 3], r: [f64; 3]) -> Matrix4<f64> {
    hom(rpy(r[0], r[1], r[2]), Vector3::from(xyz))
}

fn hom_rot(t: &Matrix4<f64>) -> Matrix3<f64> {
    t.fixed_view::<3, 3>(0, 0).into_owned()
}

fn hom_pos(t: &Matrix4<f64>) -> Vector3<f64> {
    t.fixed_view::<3, 1>(0, 3).into_owned()
}

/// A serial URDF `l0 -> l1 -> ... -> lN`: joint `q{i}` of type `joints[i].0` joins `l{i}` to
/// `l{i+1}`, with inner XML (origin, axis, limit) `joints[i].1`.
fn serial_urdf(joints: &[(&str, &str)]) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<robot name=\"inline\">\n");
    for i in 0..=joints.len() {
        s += &format!("  <link name=\"l{i}\"/>\n");
    }
    for (i, (kind, body)) in joints.iter().enumerate() {
        s += &format!(
            "  <joint name=\"q{i}\" type=\"{kind}\"><parent link=\"l{i}\"/><child link=\"l{}\"/>{body}</joint>\n",
            i + 1
        );
    }
    s + "</robot>\n"
}

const REV_Z: &str = r#"<axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/>"#;

fn load(urdf: &str, base: &str, tip: &str) -> Result<Model, ModelError> {
    Model::from_urdf_str(urdf, "<inline>", base, tip)
}

// --- The project's URDF against Kinova's ---------------------------------------------------

#[test]
fn project_urdf_matches_kinova_reference_at_1000_configurations() {
    for base in ["root", "j2s7s300_link_base"] {
        let ours = Model::from_urdf_file(&common::repo().join("urdf/j2s7s300.urdf"), base, EE)
            .expect("project URDF loads");
        let kinova = common::kinova_reference(base, EE);
        assert_eq!(ours.dof(), 7, "base {base}");
        assert_eq!(ours.joint_names(), kinova.joint_names(), "base {base}");
        for (a, b) in ours.joints.iter().zip(&kinova.joints) {
            assert_eq!(a.kind, b.kind, "{}", a.name);
            assert_eq!(a.lower, b.lower, "{}", a.name);
            assert_eq!(a.upper, b.upper, "{}", a.name);
            assert_eq!(a.velocity_limit, b.velocity_limit, "{}", a.name);
        }

        let mut rng = SplitMix64(0x00c0_ffee);
        let (mut dp, mut dr, mut dj) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..1000 {
            let q = common::random_q(&ours, &mut rng);
            let (a, b) = (fk(&ours, &q), fk(&kinova, &q));
            dp = dp.max((a.tip.translation.vector - b.tip.translation.vector).amax());
            dr = dr.max((rotation(&a) - rotation(&b)).amax());
            assert_eq!(a.jacobian.shape(), (6, 7));
            dj = dj.max((&a.jacobian - &b.jacobian).amax());
        }
        assert!(dp < 1e-9, "base {base}: tip position differs by {dp:e} m");
        assert!(dr < 1e-9, "base {base}: tip rotation differs by {dr:e}");
        assert!(dj < 1e-9, "base {base}: Jacobian differs by {dj:e}");
    }
}

#[test]
fn base_root_and_link_base_are_the_same_frame() {
    // `j2s7s300_joint_base` is an identity fixed joint: both bases give identical outputs.
    let at_root = Model::from_urdf_file(&common::repo().join("urdf/j2s7s300.urdf"), "root", EE)
        .expect("loads");
    let at_base = common::jaco2();
    let mut rng = SplitMix64(7);
    for _ in 0..100 {
        let q = common::random_q(&at_base, &mut rng);
        let (a, b) = (fk(&at_root, &q), fk(&at_base, &q));
        assert!((a.tip.to_homogeneous() - b.tip.to_homogeneous()).amax() < 1e-15);
        assert!((&a.jacobian - &b.jacobian).amax() < 1e-15);
    }
}

// --- JACO2.md reference pose table ------------------------------------------------------------

#[test]
fn reference_pose_table_of_jaco2_md() {
    // (q, end-effector position in root, orientation rpy if the table gives one)
    type Row = ([f64; 7], [f64; 3], Option<[f64; 3]>);
    let table: [Row; 4] = [
        (
            [0.0; 7],
            [0.0, -0.0098, -0.0872],
            Some([PI, 0.0, FRAC_PI_2]),
        ),
        (
            [0.0, PI, 0.0, PI, 0.0, PI, 0.0],
            [0.0, -0.0098, 1.2603],
            Some([0.0, 0.0, FRAC_PI_2]),
        ),
        ([PI; 7], [0.0, -0.0130, 1.2603], Some([0.0, 0.0, FRAC_PI_2])),
        (
            [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88],
            [0.2659, -0.2121, 0.5031],
            None,
        ),
    ];
    for model in [common::jaco2(), common::kinova_reference("root", EE)] {
        for (q, p, orientation) in &table {
            let d = fk(&model, q);
            let got = d.tip.translation.vector;
            // Printed to 4 decimals: the exact value rounds to the table's entry.
            for k in 0..3 {
                assert!(
                    (got[k] - p[k]).abs() <= 0.5e-4 + 1e-12,
                    "q = {q:?}: position {got:?} vs table {p:?}"
                );
            }
            if let Some([r, pi, y]) = orientation {
                let err = (rotation(&d) - rpy(*r, *pi, *y)).amax();
                assert!(
                    err < 1e-9,
                    "q = {q:?}: rotation differs from rpy table by {err:e}"
                );
            }
        }
    }
}

#[test]
fn stretched_length_matches_jaco2_md_geometry() {
    // Candle: shoulder 0.2755 m above the base, then 0.410 + 0.311 + 0.264 = 0.985 m straight up.
    let d = fk(&common::jaco2(), &[0.0, PI, 0.0, PI, 0.0, PI, 0.0]);
    assert!((d.tip.translation.vector.z - (0.2755 + 0.985)).abs() < 1e-3);
}

// --- Kinova's DH parameters as a third, independent model --------------------------------------

/// Kinova's classic DH chain for the 7-DOF spherical wrist (JACO2.md), with θ = q + (π, 0, …, 0).
///
/// JACO2.md does not state it, but the DH base frame 0 is `root` turned by π about x (z down:
/// d1 = −D1 puts joint 2 *below* frame 0 along z0): without `Rx(π)` in front, every position is
/// mirrored (x, −y, −z).
fn kinova_dh(q: &[f64]) -> Matrix4<f64> {
    let (d1, d2, d3, d4, d5, d6, d7, e2) = (
        0.2755, 0.2050, 0.2050, 0.2073, 0.1038, 0.1038, 0.1600, 0.0098,
    );
    let d = [-d1, 0.0, -(d2 + d3), -e2, -(d4 + d5), 0.0, -(d6 + d7)];
    let alpha = [
        FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, PI,
    ];
    let offset = [PI, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut t = hom(rx(PI), Vector3::zeros());
    for i in 0..7 {
        // A_i = Rz(θ_i) Tz(d_i) Tx(a_i = 0) Rx(α_i)
        t *= hom(rz(q[i] + offset[i]), Vector3::new(0.0, 0.0, d[i]))
            * hom(rx(alpha[i]), Vector3::zeros());
    }
    t
}

#[test]
fn kinova_dh_parameters_agree_within_3_5_mm() {
    let model = common::jaco2();
    // The tip frames differ by a constant rotation about the tool axis: R_urdf = R_dh Rz(+90°).
    let tool = rz(FRAC_PI_2);
    let mut rng = SplitMix64(0xd4_0d4);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        let q = common::random_q(&model, &mut rng);
        let d = fk(&model, &q);
        let t = kinova_dh(&q);
        worst_p = worst_p.max((hom_pos(&t) - d.tip.translation.vector).norm());
        worst_r = worst_r.max((hom_rot(&t) * tool - rotation(&d)).amax());
    }
    assert!(worst_p <= 3.5e-3, "DH vs URDF position: {worst_p} m");
    assert!(
        worst_r < 1e-9,
        "DH vs URDF rotation (up to Rz(90°)): {worst_r:e}"
    );
}

// --- Planar 3R closed form ---------------------------------------------------------------------

#[test]
fn planar_3r_matches_closed_form_fk_and_jacobian() {
    let model = common::planar3r();
    assert_eq!(model.joint_names(), ["j1", "j2", "j3"]);
    let [l1, l2, l3] = common::PLANAR3R_LINKS;
    let mut rng = SplitMix64(3);
    for _ in 0..500 {
        let q = common::random_q(&model, &mut rng);
        let d = fk(&model, &q);
        let (a1, a12, a123) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        let x = l1 * a1.cos() + l2 * a12.cos() + l3 * a123.cos();
        let y = l1 * a1.sin() + l2 * a12.sin() + l3 * a123.sin();
        let p = d.tip.translation.vector;
        assert!(
            (p - Vector3::new(x, y, 0.0)).amax() < 1e-12,
            "q {q:?}: {p:?}"
        );
        assert!((rotation(&d) - rz(a123)).amax() < 1e-12, "q {q:?}");

        // Column j: ∂(x, y)/∂q_j, angular velocity ẑ.
        let sx = [
            l1 * a1.sin() + l2 * a12.sin() + l3 * a123.sin(),
            l2 * a12.sin() + l3 * a123.sin(),
            l3 * a123.sin(),
        ];
        let cx = [
            l1 * a1.cos() + l2 * a12.cos() + l3 * a123.cos(),
            l2 * a12.cos() + l3 * a123.cos(),
            l3 * a123.cos(),
        ];
        let mut expected = Matrix6xX::zeros(3);
        for j in 0..3 {
            expected[(0, j)] = -sx[j];
            expected[(1, j)] = cx[j];
            expected[(5, j)] = 1.0;
        }
        let err = (&d.jacobian - &expected).amax();
        assert!(
            err < 1e-12,
            "q {q:?}: Jacobian error {err:e}\n{}",
            d.jacobian
        );
    }
}

// --- Model construction -------------------------------------------------------------------------

#[test]
fn unknown_base_or_tip_lists_the_links() {
    let path = common::repo().join("urdf/j2s7s300.urdf");
    let links = [
        "root",
        "j2s7s300_link_base",
        "j2s7s300_link_1",
        "j2s7s300_link_4",
        "j2s7s300_link_7",
        EE,
    ];
    for (base, tip, bad, want_role) in [
        ("no_such_base", EE, "no_such_base", "base"),
        ("root", "no_such_tip", "no_such_tip", "tip"),
    ] {
        let err = Model::from_urdf_file(&path, base, tip).expect_err("unknown link");
        let msg = err.to_string();
        match &err {
            ModelError::UnknownLink {
                name,
                role,
                available,
            } => {
                assert_eq!(name, bad);
                assert_eq!(*role, want_role);
                assert_eq!(available.len(), 10, "{available:?}");
            }
            other => panic!("expected UnknownLink, got {other:?}"),
        }
        assert!(msg.contains(bad), "{msg}");
        for l in links {
            assert!(msg.contains(l), "message does not list {l}: {msg}");
        }
    }
}

#[test]
fn tip_not_below_base_is_an_error() {
    let path = common::repo().join("urdf/j2s7s300.urdf");
    // Reversed chain.
    let err = Model::from_urdf_file(&path, "j2s7s300_link_4", "j2s7s300_link_2").unwrap_err();
    match &err {
        ModelError::NoChain {
            base,
            tip,
            tip_ancestors,
        } => {
            assert_eq!(base, "j2s7s300_link_4");
            assert_eq!(tip, "j2s7s300_link_2");
            assert_eq!(
                tip_ancestors,
                &[
                    "j2s7s300_link_2",
                    "j2s7s300_link_1",
                    "j2s7s300_link_base",
                    "root"
                ]
            );
        }
        other => panic!("expected NoChain, got {other:?}"),
    }
    assert!(err.to_string().contains("not below"), "{err}");

    // Sibling branches of the reference URDF: a finger is not above the end effector.
    let err = Model::from_urdf_file(
        &common::kinova_reference_path(),
        "j2s7s300_link_finger_1",
        EE,
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::NoChain { .. }), "{err:?}");

    // base == tip: no moving joint.
    let err = Model::from_urdf_file(&path, "j2s7s300_link_3", "j2s7s300_link_3").unwrap_err();
    assert!(matches!(err, ModelError::NoJoints { .. }), "{err:?}");
}

#[test]
fn floating_planar_or_spherical_joint_on_the_chain_is_rejected() {
    for kind in ["floating", "planar", "spherical"] {
        let urdf = serial_urdf(&[("revolute", REV_Z), (kind, ""), ("revolute", REV_Z)]);
        let err = load(&urdf, "l0", "l3").expect_err(kind);
        match &err {
            ModelError::UnsupportedJoint { joint, kind: k } => {
                assert_eq!(joint, "q1");
                assert_eq!(*k, kind);
            }
            other => panic!("{kind}: expected UnsupportedJoint, got {other:?}"),
        }
        assert!(err.to_string().contains(kind), "{err}");
        // Off the chain (above its base) the same joint does not matter.
        let m = load(&urdf, "l2", "l3").expect("chain below the unsupported joint");
        assert_eq!(m.joint_names(), ["q2"]);
    }
}

#[test]
fn branches_off_the_chain_are_ignored() {
    let arm = common::kinova_reference("root", EE);
    let names: Vec<String> = (1..=7).map(|i| format!("j2s7s300_joint_{i}")).collect();
    assert_eq!(arm.joint_names(), names);
    assert!(arm.joints.iter().all(|j| !j.name.contains("finger")));
    // The finger chain from the same URDF does include them: they are only skipped when off the
    // chain.
    let finger = common::kinova_reference("j2s7s300_link_7", "j2s7s300_link_finger_tip_1");
    assert_eq!(
        finger.joint_names(),
        ["j2s7s300_joint_finger_1", "j2s7s300_joint_finger_tip_1"]
    );
    assert!(arm.links.iter().any(|l| l == "j2s7s300_link_finger_tip_3"));
}

#[test]
fn fixed_joints_are_folded_into_the_moving_ones() {
    let o = [
        ([0.1, 0.2, 0.3], [0.3, -0.2, 0.5]),
        ([0.0, 0.0, 0.4], [0.1, 0.0, 0.0]),
        ([0.5, 0.0, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, 0.0, 0.0], [FRAC_PI_2, 0.0, 0.2]),
        ([0.0, 0.0, 0.1], [0.0, 0.0, 0.0]),
        ([0.0, 0.0, 0.25], [0.0, 0.4, 0.0]),
    ];
    let org = |i: usize| {
        let (x, r) = o[i];
        format!(
            r#"<origin xyz="{} {} {}" rpy="{} {} {}"/>"#,
            x[0], x[1], x[2], r[0], r[1], r[2]
        )
    };
    let lim = r#"<limit lower="-3" upper="3" velocity="1" effort="1"/>"#;
    let urdf = serial_urdf(&[
        ("fixed", &org(0)),
        (
            "revolute",
            &format!(r#"{}<axis xyz="0 0 1"/>{lim}"#, org(1)),
        ),
        ("fixed", &org(2)),
        ("fixed", &org(3)),
        ("continuous", &format!(r#"{}<axis xyz="0 1 0"/>"#, org(4))),
        ("fixed", &org(5)),
    ]);
    let model = load(&urdf, "l0", "l6").expect("loads");
    assert_eq!(model.joint_names(), ["q1", "q4"]);
    let t = |i: usize| urdf_origin(o[i].0, o[i].1);
    let expected_first = t(0) * t(1);
    assert!((model.joints[0].parent_from_joint.to_homogeneous() - expected_first).amax() < 1e-12);

    let mut rng = SplitMix64(11);
    for _ in 0..50 {
        let q = [rng.next_f64() * 6.0 - 3.0, rng.next_f64() * 6.0 - 3.0];
        let want = t(0)
            * t(1)
            * hom(rz(q[0]), Vector3::zeros())
            * t(2)
            * t(3)
            * t(4)
            * hom(ry(q[1]), Vector3::zeros())
            * t(5);
        let d = fk(&model, &q);
        assert!((d.tip.to_homogeneous() - want).amax() < 1e-12, "q {q:?}");
        // Jacobian column 1: joint q4 turns about its y axis, expressed in the base.
        let at_q4 = t(0) * t(1) * hom(rz(q[0]), Vector3::zeros()) * t(2) * t(3) * t(4);
        let z = hom_rot(&at_q4) * Vector3::y();
        let lin = z.cross(&(hom_pos(&want) - hom_pos(&at_q4)));
        let col = d.jacobian.column(1);
        assert!((col.fixed_rows::<3>(0) - lin).amax() < 1e-12);
        assert!((col.fixed_rows::<3>(3) - z).amax() < 1e-12);
    }
}

/// A revolute joint about z at height 0.3, then a slide along the rotated x starting at 0.5,
/// the tip 0.2 further out: tip = (0, 0, 0.3) + Rz(θ) (0.7 + s, 0, 0).
fn slide_chain() -> Model {
    let urdf = serial_urdf(&[
        (
            "revolute",
            r#"<origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/>"#,
        ),
        (
            "prismatic",
            r#"<origin xyz="0.5 0 0"/><axis xyz="1 0 0"/><limit lower="-0.2" upper="0.4" velocity="0.1" effort="1"/>"#,
        ),
        ("fixed", r#"<origin xyz="0.2 0 0"/>"#),
    ]);
    load(&urdf, "l0", "l3").expect("loads")
}

#[test]
fn prismatic_joint_fk_and_jacobian() {
    let model = slide_chain();
    assert_eq!(model.joints[1].kind, JointKind::Prismatic);
    assert!(!model.joints[1].kind.is_rotational());
    assert_eq!((model.joints[1].lower, model.joints[1].upper), (-0.2, 0.4));
    assert_eq!(model.joints[1].velocity_limit, 0.1);
    let mut rng = SplitMix64(5);
    for _ in 0..100 {
        let q = common::random_q(&model, &mut rng);
        let (th, s) = (q[0], q[1]);
        let r = 0.7 + s;
        let d = fk(&model, &q);
        let p = Vector3::new(r * th.cos(), r * th.sin(), 0.3);
        assert!((d.tip.translation.vector - p).amax() < 1e-12, "q {q:?}");
        assert!((rotation(&d) - rz(th)).amax() < 1e-12);
        let mut expected = Matrix6xX::zeros(2);
        // Revolute: [ẑ × (p − p0); ẑ].
        expected[(0, 0)] = -r * th.sin();
        expected[(1, 0)] = r * th.cos();
        expected[(5, 0)] = 1.0;
        // Prismatic: [slide axis; 0].
        expected[(0, 1)] = th.cos();
        expected[(1, 1)] = th.sin();
        let err = (&d.jacobian - &expected).amax();
        assert!(err < 1e-12, "q {q:?}: {}", d.jacobian);
    }
}

/// `Data::add_wrench_rates` (the distance tasks' rows): unit forces n̂ at points of moving
/// frames give Σ n̂ᵀ J_p(p), the rates of those points along their normals. At the tip's origin
/// J_p is the tip Jacobian's linear block; elsewhere on the last frame it is that block plus
/// ω × (p − tip). Checked with random forces on the revolute + prismatic chain above and on the
/// Jaco², two forces at once (the sum), and a force on a frame before the last one (frame j
/// moves with joints 0..j only).
#[test]
fn wrench_rates_are_the_point_jacobians_projected_on_the_forces() {
    let slide = slide_chain();
    let mut rng = SplitMix64(0x3e7c);
    for model in [slide, common::jaco2()] {
        let n = model.dof();
        for _ in 0..50 {
            let q = common::random_q(&model, &mut rng);
            let d = fk(&model, &q);
            let unit = |rng: &mut SplitMix64| {
                Vector3::new(
                    rng.next_f64() - 0.5,
                    rng.next_f64() - 0.5,
                    rng.next_f64() - 0.5,
                )
                .normalize()
            };
            // A point on the last frame, away from the tip, and one on the frame before it.
            let (na, nb) = (unit(&mut rng), unit(&mut rng));
            let pa = d.tip.translation.vector + 0.1 * unit(&mut rng);
            let pb = d.frames[n - 1].translation.vector + 0.1 * unit(&mut rng);
            let mut wrenches = vec![(Vector3::zeros(), Vector3::zeros()); n + 1];
            wrenches[n] = (na, pa.cross(&na));
            wrenches[n - 1] = (nb, pb.cross(&nb));
            let mut row = vec![0.0; n];
            d.add_wrench_rates(&model, &wrenches, &mut row);
            // Expected: column j of the point Jacobians, from the joint origins and axes.
            for (j, got) in row.iter().enumerate() {
                let (o, z) = (d.joint_origin[j], d.joint_axis[j]);
                let rate = |p: Vector3<f64>, nrm: Vector3<f64>| {
                    if model.joints[j].kind.is_rotational() {
                        nrm.dot(&z.cross(&(p - o)))
                    } else {
                        nrm.dot(&z)
                    }
                };
                let mut want = rate(pa, na);
                if j < n - 1 {
                    want += rate(pb, nb);
                }
                assert!((got - want).abs() < 1e-12, "joint {j}: {got} vs {want}");
            }
            // And at the tip alone, the tip Jacobian's linear block.
            let tip = d.tip.translation.vector;
            let mut only_tip = vec![(Vector3::zeros(), Vector3::zeros()); n + 1];
            only_tip[n] = (na, tip.cross(&na));
            let mut row = vec![0.0; n];
            d.add_wrench_rates(&model, &only_tip, &mut row);
            for (j, got) in row.iter().enumerate() {
                let want = na.dot(&d.jacobian.fixed_view::<3, 1>(0, j).into_owned());
                assert!(
                    (got - want).abs() < 1e-12,
                    "tip, joint {j}: {got} vs {want}"
                );
            }
        }
    }
}

#[test]
fn revolute_limits_must_be_ordered() {
    for limit in [
        r#"<limit lower="1" upper="1" velocity="1" effort="1"/>"#,
        r#"<limit lower="2" upper="-2" velocity="1" effort="1"/>"#,
        // No <limit>: urdf-rs reads lower = upper = 0.
        "",
    ] {
        let body = format!(r#"<axis xyz="0 0 1"/>{limit}"#);
        let urdf = serial_urdf(&[("revolute", REV_Z), ("revolute", &body)]);
        let err = load(&urdf, "l0", "l2").expect_err(limit);
        match &err {
            ModelError::InvalidJoint { joint, message } => {
                assert_eq!(joint, "q1");
                assert!(message.contains("lower"), "{message}");
            }
            other => panic!("{limit:?}: expected InvalidJoint, got {other:?}"),
        }
    }
    // Prismatic joints obey the same rule.
    let urdf = serial_urdf(&[(
        "prismatic",
        r#"<axis xyz="1 0 0"/><limit lower="0.5" upper="0.1" velocity="1" effort="1"/>"#,
    )]);
    assert!(matches!(
        load(&urdf, "l0", "l1"),
        Err(ModelError::InvalidJoint { .. })
    ));
}

#[test]
fn continuous_joints_have_infinite_limits_revolute_joints_the_urdf_ones() {
    let m = common::jaco2();
    // JACO2.md: joints 2, 4, 6 revolute with limits 47°..313°, 30°..330°, 65°..295°;
    // 1, 3, 5, 7 continuous.
    let revolute = [(1, 47.0, 313.0), (3, 30.0, 330.0), (5, 65.0, 295.0)];
    for (i, j) in m.joints.iter().enumerate() {
        match revolute.iter().find(|r| r.0 == i) {
            Some(&(_, lo, hi)) => {
                let (lo, hi) = (f64::to_radians(lo), f64::to_radians(hi));
                assert_eq!(j.kind, JointKind::Revolute, "{}", j.name);
                assert!(
                    (j.lower - lo).abs() < 1e-12 && (j.upper - hi).abs() < 1e-12,
                    "{}",
                    j.name
                );
            }
            None => {
                assert_eq!(j.kind, JointKind::Continuous, "{}", j.name);
                assert_eq!(j.lower, f64::NEG_INFINITY, "{}", j.name);
                assert_eq!(j.upper, f64::INFINITY, "{}", j.name);
            }
        }
    }
    // A continuous joint with <limit lower/upper> given still has none.
    let urdf = serial_urdf(&[(
        "continuous",
        r#"<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/>"#,
    )]);
    let m = load(&urdf, "l0", "l1").expect("loads");
    assert_eq!(
        (m.joints[0].lower, m.joints[0].upper),
        (f64::NEG_INFINITY, f64::INFINITY)
    );
}

#[test]
fn velocity_limits_are_read_from_the_urdf() {
    let m = common::jaco2();
    let v: Vec<f64> = m.joints.iter().map(|j| j.velocity_limit).collect();
    for (i, &vi) in v.iter().enumerate() {
        let (want, deg) = if i < 4 {
            (0.6283, 36.0)
        } else {
            (0.8378, 48.0)
        };
        assert!((vi - want).abs() < 1e-4, "joint {}: {vi}", i + 1);
        assert!(
            (vi - f64::to_radians(deg)).abs() < 1e-12,
            "joint {}: {vi}",
            i + 1
        );
    }
    // Without a <limit>, the velocity is unlimited.
    let urdf = serial_urdf(&[("continuous", r#"<axis xyz="0 0 1"/>"#)]);
    let m = load(&urdf, "l0", "l1").expect("loads");
    assert_eq!(m.joints[0].velocity_limit, f64::INFINITY);
}

// --- check_q ----------------------------------------------------------------------------------

#[test]
fn check_q_rejects_wrong_length_and_non_finite_values() {
    let m = common::jaco2();
    assert_eq!(m.check_q(&[0.5; 7]), Ok(()));
    for len in [0, 6, 8] {
        assert_eq!(
            m.check_q(&vec![0.0; len]),
            Err(StepError::InputLen {
                expected: 7,
                got: len
            })
        );
    }
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for joint in [0, 3, 6] {
            let mut q = [0.1; 7];
            q[joint] = bad;
            assert_eq!(
                m.check_q(&q),
                Err(StepError::NonFinite { joint }),
                "{bad} at {joint}"
            );
        }
    }
    // The first non-finite joint is reported.
    let mut q = [0.0; 7];
    q[2] = f64::NAN;
    q[5] = f64::INFINITY;
    assert_eq!(m.check_q(&q), Err(StepError::NonFinite { joint: 2 }));
    // Length is checked before finiteness.
    assert_eq!(
        m.check_q(&[f64::NAN; 3]),
        Err(StepError::InputLen {
            expected: 7,
            got: 3
        })
    );
}
