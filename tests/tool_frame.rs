//! The tool frame (`robot.tool`, `robot.tool_link`): the operational point off the URDF's tip.
//! Checked against the URDF's own fixed joint (the Jaco²'s end effector is a fixed frame 0.16 m
//! down link 7's axis), through the configuration, a closed loop and the collision model.

mod common;

use common::{fk, random_q, Arm};
use nalgebra::Vector3;
use setik::config::tool::offset;
use setik::config::SplitMix64;
use setik::model::Model;
use setik::trajectory::Waypoint;

const BASE: &str = "j2s7s300_link_base";
const LINK_7: &str = "j2s7s300_link_7";
const END_EFFECTOR: &str = "j2s7s300_end_effector";
/// urdf/j2s7s300.urdf's j2s7s300_joint_end_effector: link 7 → end effector.
const EE_XYZ: [f64; 3] = [0.0, 0.0, -0.16];
const EE_RPY: [f64; 3] = [std::f64::consts::PI, 0.0, std::f64::consts::FRAC_PI_2];

fn chain(tip: &str) -> Model {
    Model::from_urdf_str(setik::config::JACO2_URDF, "j2s7s300.urdf", BASE, tip).unwrap()
}

fn load(yaml: &str) -> Result<setik::config::Config, String> {
    setik::config::load_with_urdf_text(yaml, "test.yaml", setik::config::JACO2_URDF)
        .map_err(|e| e.to_string())
}

fn config(robot_extra: &str, tip: &str) -> String {
    format!(
        "robot:\n  urdf: urdf\n  base: {BASE}\n  tip: {tip}\n{robot_extra}\
hierarchy:\n  - {{name: joint_limits, task: joint_limits, role: set_based, gain: 2.0, safety_margin_rad: 0.05, activation_margin_rad: 0.03, twin: true}}\n  - {{name: ee, task: pose, role: equality, gain: 2.0}}\n"
    )
}

/// A tool at the URDF's end-effector offset on link 7 is the end effector: the same pose and
/// the same 6×7 Jacobian (the tool point's linear velocity and the angular one) at 200 random
/// configurations.
#[test]
fn a_tool_at_the_urdf_offset_is_the_urdfs_own_frame() {
    let ee = chain(END_EFFECTOR);
    let tool = chain(LINK_7)
        .with_tool("tcp", offset(EE_XYZ, EE_RPY))
        .unwrap();
    assert_eq!(tool.tip, "tcp");
    let t = tool.tool.as_ref().unwrap();
    assert_eq!((t.name.as_str(), t.link.as_str()), ("tcp", LINK_7));
    // The tool is a chain link on the last joint's frame (collision bodies can go on it).
    let link = tool.chain_link("tcp").unwrap();
    assert_eq!(link.frame, 7);
    let mut rng = SplitMix64(7);
    for _ in 0..200 {
        let q = random_q(&ee, &mut rng);
        let (a, b) = (fk(&ee, &q), fk(&tool, &q));
        let dp = (a.tip.translation.vector - b.tip.translation.vector).norm();
        let dr = a.tip.rotation.angle_to(&b.tip.rotation);
        let dj = (&a.jacobian - &b.jacobian).amax();
        assert!(
            dp < 1e-12 && dr < 1e-12 && dj < 1e-12,
            "q {q:?}: {dp} m, {dr} rad, J {dj}"
        );
    }
}

/// The same through the configuration: `robot.tool` with the offset, and `robot.tool_link`
/// naming the URDF link; `setik check` says where the operational point is.
#[test]
fn tool_and_tool_link_configurations_put_the_point_on_the_end_effector() {
    let by_offset = load(&config(
        "  tool: {name: tcp, xyz: [0, 0, -0.16], rpy: [3.141592653589793, 0, 1.5707963267948966]}\n",
        LINK_7,
    ))
    .unwrap();
    let by_link = load(&config(&format!("  tool_link: {END_EFFECTOR}\n"), LINK_7)).unwrap();
    let plain = load(&config("", END_EFFECTOR)).unwrap();
    assert_eq!(by_offset.model.tip, "tcp");
    assert_eq!(by_link.model.tip, END_EFFECTOR);
    let t = by_link.model.tool.as_ref().unwrap();
    assert_eq!(t.link, LINK_7);
    let expected = offset(EE_XYZ, EE_RPY);
    assert!(
        (t.link_from_tool.to_homogeneous() - expected.to_homogeneous()).amax() < 1e-12,
        "{:?}",
        t.link_from_tool
    );
    let mut rng = SplitMix64(11);
    for _ in 0..50 {
        let q = random_q(&plain.model, &mut rng);
        let p = fk(&plain.model, &q).tip;
        for m in [&by_offset.model, &by_link.model] {
            let d = fk(m, &q).tip;
            assert!((p.translation.vector - d.translation.vector).norm() < 1e-12);
        }
    }
    let described = by_offset.describe();
    assert!(
        described.contains("tool \"tcp\" on j2s7s300_link_7 at xyz [0.0000, 0.0000, -0.1600]"),
        "{described}"
    );
}

/// In a closed loop the tool point, not the tip link, goes to the waypoint: a tool 10 cm
/// beyond the end effector reaches a goal 5 cm away within the arrival tolerance, while the
/// end effector ends 10 cm from it.
#[test]
fn the_tool_point_tracks_the_waypoint() {
    let cfg = load(&config("  tool: {xyz: [0, 0, 0.10]}\n", END_EFFECTOR)).unwrap();
    assert_eq!(cfg.model.tip, setik::config::tool::DEFAULT_TOOL_NAME);
    let mut arm = Arm::new(&cfg);
    let start = arm.tip();
    let goal = start.translation.vector + Vector3::new(0.0, 0.05, -0.03);
    arm.c
        .goal(
            &[Waypoint {
                position: goal,
                orientation: None,
                hold_s: 0.0,
            }],
            false,
        )
        .unwrap();
    arm.run(6.0);
    assert!(
        arm.has(|e| matches!(e, setik::controller::Event::WaypointReached { .. })),
        "{:?}",
        arm.events
    );
    let tool_error = (arm.position() - goal).norm();
    let ee = chain(END_EFFECTOR);
    let flange = fk(&ee, arm.q()).tip;
    let flange_error = (flange.translation.vector - goal).norm();
    assert!(
        tool_error < 0.002,
        "the tool is {tool_error} m from the goal"
    );
    assert!(
        (flange_error - 0.10).abs() < 0.005,
        "the end effector is {flange_error} m from the goal"
    );
}

/// A tool's own collision bodies go on the tool's frame, padded as every body.
#[test]
fn a_tool_carries_its_own_collision_bodies() {
    let cfg = load(&config(
        "  tool: {name: gripper_tcp, xyz: [0, 0, 0.12], collision: [{shape: sphere, center: [0, 0, -0.02], radius: 0.04}]}\n",
        END_EFFECTOR,
    ))
    .unwrap();
    let bodies = &cfg.collision.bodies;
    assert_eq!(bodies.len(), 1);
    let b = &bodies[0];
    assert_eq!(b.frame, 7);
    // The sphere 2 cm back from the tool point along the end effector's z: 0.10 m along it from
    // the end effector, whose z is link 7's −z, 0.16 m down link 7.
    let expected = Vector3::new(0.0, 0.0, -0.16 - 0.10);
    assert!((b.local.a - expected).norm() < 1e-9, "{:?}", b.local.a);
    assert!((b.local.radius - 0.05).abs() < 1e-12);
}

/// Bad tools are refused naming the key, the value and what is allowed.
#[test]
fn bad_tools_are_refused_with_their_key() {
    let cases: [(String, &[&str]); 5] = [
        (
            config(
                "  tool: {name: j2s7s300_link_3, xyz: [0, 0, 0.1]}\n",
                END_EFFECTOR,
            ),
            &[
                "robot.tool.name",
                "j2s7s300_link_3",
                "already a link of the URDF",
                "tool_link",
            ],
        ),
        (
            config("  tool: {name: \"\"}\n", END_EFFECTOR),
            &["robot.tool.name", "is empty"],
        ),
        (
            config(
                &format!("  tool: {{xyz: [0, 0, 0.1]}}\n  tool_link: {END_EFFECTOR}\n"),
                LINK_7,
            ),
            &["robot", "both tool and tool_link", "give one"],
        ),
        (
            config("  tool_link: j2s7s300_link_3\n", LINK_7),
            &[
                "robot.tool_link",
                "j2s7s300_link_3",
                "not a fixed child of the tip",
                "3 moving joints",
            ],
        ),
        (
            config("  tool: {xyz: [0, .nan, 0.1]}\n", END_EFFECTOR),
            &["robot.tool", "non-finite"],
        ),
    ];
    for (yaml, parts) in &cases {
        let msg = match load(yaml) {
            Ok(_) => panic!("accepted:\n{yaml}"),
            Err(m) => m,
        };
        for p in *parts {
            assert!(msg.contains(p), "the error does not mention {p:?}:\n{msg}");
        }
    }
    // Bodies given twice, on the tool and under collision.links.
    let twice = format!(
        "{}collision:\n  links:\n    tcp:\n      - {{shape: sphere, center: [0, 0, 0], radius: 0.03}}\n",
        config(
            "  tool: {name: tcp, collision: [{shape: sphere, center: [0, 0, 0], radius: 0.03}]}\n",
            END_EFFECTOR
        )
    );
    let msg = load(&twice).unwrap_err();
    assert!(
        msg.contains("collision.links.tcp") && msg.contains("one place"),
        "{msg}"
    );
}
