//! `robot.urdf_topic`: a configuration whose URDF comes from a topic (`/robot_description`).
//! What the configuration code does with it; the node's wait and its reports are tested from
//! rclpy (`tests/peer/rclpy_peer.py`).

mod common;

use std::path::PathBuf;

use setik::config::params::{Phase, Value};

/// The default configuration with `robot.urdf` replaced by `robot.urdf_topic`, written to a
/// directory of its own (and a second one, for a switch at run time).
fn topic_config(tag: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!(
        "setik-robot-description-{tag}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let yaml = setik::config::DEFAULT_CONFIG_YAML.replace(
        "  urdf: ../urdf/j2s7s300.urdf",
        "  urdf_topic: /robot_description #",
    );
    assert!(yaml.contains("urdf_topic: /robot_description"));
    let a = dir.join("from_topic.yaml");
    std::fs::write(&a, &yaml).unwrap();
    let b = dir.join("from_topic_slow.yaml");
    std::fs::write(&b, yaml.replace("rate_hz: 100", "rate_hz: 50")).unwrap();
    (a, b)
}

#[test]
fn a_topic_configuration_loads_from_the_received_urdf_and_names_the_topic() {
    let (path, other) = topic_config("load");
    assert_eq!(
        setik::config::urdf_topic(&path).unwrap().as_deref(),
        Some("/robot_description")
    );
    // Without the URDF: refused, saying where it comes from and who waits for it.
    let e = setik::config::load_path(&path).unwrap_err().to_string();
    for p in ["robot.urdf_topic", "/robot_description", "setik run"] {
        assert!(e.contains(p), "{p:?} not in {e}");
    }
    // With it: the same chain as the file's, and `check` says where the URDF came from.
    let cfg = setik::config::load_path_with_urdf(&path, setik::config::JACO2_URDF).unwrap();
    let file = setik::config::load_default().unwrap();
    assert_eq!(cfg.model.joints, file.model.joints);
    assert!(cfg
        .describe()
        .contains("robot: URDF from /robot_description, chain"));
    // A URDF that does not fit is refused as a file would be: the key, the value, what the
    // URDF has. One that does not parse names the topic as its source.
    let renamed = setik::config::JACO2_URDF.replace("j2s7s300_link_7", "j2s7s300_link_seven");
    let e = setik::config::load_path_with_urdf(&path, &renamed)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("collision.links.j2s7s300_link_7") && e.contains("not a link of the URDF"),
        "{e}"
    );
    let e = setik::config::load_path_with_urdf(&path, "<robot name=")
        .unwrap_err()
        .to_string();
    assert!(e.contains("URDF /robot_description"), "{e}");
    let switch = |c: &setik::config::Config| {
        let to = Value::String(other.display().to_string());
        c.with_parameters(&[("hierarchy".to_string(), to)], Phase::Running)
    };
    // A switch at run time to another file that takes the URDF from the topic uses the one
    // received: the chain is the same, the solver's rate the new file's.
    let next = switch(&cfg).unwrap();
    assert_eq!(next.timing.rate_hz, 50.0);
    assert_eq!(next.model.joints, cfg.model.joints);
    // ... while a configuration from a file cannot switch to it (no URDF was received), its
    // directory allowed or not.
    let outside = switch(&file).unwrap_err().to_string();
    assert!(outside.contains("outside the directories"), "{outside}");
    let mut file = file;
    file.node
        .hierarchy_dirs
        .push(other.parent().unwrap().to_path_buf());
    let e = switch(&file).unwrap_err().to_string();
    assert!(e.contains("robot.urdf_topic"), "{e}");
}

#[test]
fn urdf_and_urdf_topic_are_one_or_the_other() {
    let load = |robot: &str| {
        let yaml = format!(
            "robot:\n{robot}  base: j2s7s300_link_base\n  tip: j2s7s300_end_effector\nhierarchy:\n  - {{name: ee, task: pose, role: equality}}\n"
        );
        setik::config::load_str(&yaml, "test.yaml", &common::repo().join("config"))
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let both = load("  urdf: ../urdf/j2s7s300.urdf\n  urdf_topic: /robot_description\n");
    assert!(
        both.contains("both urdf and urdf_topic") && both.contains("give one"),
        "{both}"
    );
    let neither = load("");
    assert!(
        neither.contains("no URDF") && neither.contains("urdf_topic"),
        "{neither}"
    );
}
