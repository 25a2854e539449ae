//! The node's parameters (`ros2 param`, `--ros-args -p`): every value reads the validated
//! configuration, every change is validated whole, refusals name the parameter, the value and
//! what is allowed, and `list` follows rclcpp's prefix/depth rule.

mod common;

use setik::config::params::{self, Kind, Phase, Range, Value};
use setik::config::Config;
use setik::hierarchy::Role;
use setik::task::Target;

fn default() -> Config {
    setik::config::load_default().unwrap()
}

fn set(cfg: &Config, name: &str, v: Value) -> Result<Config, params::ParamError> {
    cfg.with_parameters(&[(name.to_string(), v)], Phase::Running)
}

fn value(cfg: &Config, name: &str) -> Value {
    cfg.parameter(name)
        .unwrap_or_else(|| panic!("no parameter {name}"))
        .value
}

#[test]
fn values_are_the_running_configuration() {
    let cfg = default();
    assert_eq!(value(&cfg, "rate_hz"), Value::Double(cfg.timing.rate_hz));
    assert_eq!(
        value(&cfg, "damping"),
        Value::Double(cfg.params.damping.max)
    );
    assert_eq!(
        value(&cfg, "max_in_band"),
        Value::Integer(cfg.params.max_in_band as i64)
    );
    // Per-row gains are a double array, in row order.
    let pose = cfg
        .hierarchy
        .levels
        .iter()
        .find(|l| l.name() == "ee_pose")
        .unwrap();
    assert_eq!(
        value(&cfg, "tasks.ee_pose.gain"),
        Value::DoubleArray(pose.gain()[..6].to_vec())
    );
    // Thresholds come from the validated level.
    let m = cfg
        .hierarchy
        .levels
        .iter()
        .find(|l| l.name() == "manipulability")
        .unwrap();
    let Role::SetBased(t) = &m.role() else {
        panic!()
    };
    assert_eq!(
        value(&cfg, "tasks.manipulability.safety_min"),
        Value::Double(t.lower().unwrap().safety)
    );
    assert_eq!(
        value(&cfg, "tasks.manipulability.twin_desired"),
        Value::Double(1.2)
    );
    // Every joint's velocity limit, bounded by the URDF's.
    for (j, joint) in cfg.model.joints.iter().enumerate() {
        let p = cfg
            .parameter(&format!("velocity_limits.{}", joint.name))
            .unwrap();
        assert_eq!(p.value, Value::Double(cfg.params.velocity_limits[j]));
        assert!(
            matches!(p.descriptor.range, Some(Range::Double(0.0, hi)) if hi >= cfg.params.velocity_limits[j])
        );
    }
    // Descriptors: a description everywhere, ranges where a number has natural bounds.
    for p in cfg.parameters() {
        assert!(
            !p.descriptor.description.is_empty(),
            "{}",
            p.descriptor.name
        );
        assert_eq!(p.descriptor.kind, p.value.kind(), "{}", p.descriptor.name);
    }
    assert!(cfg.parameter("use_sim_time").unwrap().descriptor.read_only);
    assert_eq!(
        cfg.parameter("rate_hz").unwrap().descriptor.range,
        Some(Range::Double(1.0, 10_000.0))
    );
    assert_eq!(
        cfg.parameter("max_in_band").unwrap().descriptor.kind,
        Kind::Integer
    );
}

#[test]
fn accepted_changes_are_in_the_new_configuration_only() {
    let cfg = default();
    // An integer for a double, as `ros2 param set … rate_hz 200` sends it.
    let next = set(&cfg, "rate_hz", Value::Integer(200)).unwrap();
    assert_eq!(next.timing.rate_hz, 200.0);
    assert_eq!(
        cfg.timing.rate_hz, 100.0,
        "the running configuration is untouched"
    );

    // The paper's eq. (8) for the operational task, back and forth (the Jaco² default compensates).
    assert_eq!(value(&cfg, "compensate_under_safety"), Value::Bool(true));
    let paper = set(&cfg, "compensate_under_safety", Value::Bool(false)).unwrap();
    assert!(!paper.params.compensate_under_safety && cfg.params.compensate_under_safety);
    assert!(
        set(&paper, "compensate_under_safety", Value::Bool(true))
            .unwrap()
            .params
            .compensate_under_safety
    );

    let next = set(&cfg, "tasks.joint_limits.gain", Value::Double(3.0)).unwrap();
    for l in next
        .hierarchy
        .levels
        .iter()
        .filter(|l| l.name().starts_with("joint_limits/"))
    {
        if matches!(l.role(), Role::SetBased(_)) {
            assert_eq!(l.gain()[0], 3.0, "{}", l.name());
        } else {
            assert_eq!(
                l.gain()[0],
                0.5,
                "the twin keeps its own gain: {}",
                l.name()
            );
        }
    }
    let next = set(
        &cfg,
        "tasks.manipulability.twin_desired",
        Value::Double(0.9),
    )
    .unwrap();
    let twin = next
        .hierarchy
        .levels
        .iter()
        .find(|l| l.name() == "manipulability/twin")
        .unwrap();
    assert_eq!(twin.target(), Some(Target::Scalar(0.9)));
    let next = set(&cfg, "tasks.ee_pose.gain", Value::Double(1.0)).unwrap();
    assert_eq!(
        value(&next, "tasks.ee_pose.gain"),
        Value::DoubleArray(vec![1.0; 6])
    );
    let j = &cfg.model.joints[0].name;
    let next = set(&cfg, &format!("velocity_limits.{j}"), Value::Double(0.2)).unwrap();
    assert_eq!(next.params.velocity_limits[0], 0.2);
    assert_eq!(next.model.joints[0].velocity_limit, 0.2);
    let next = set(&cfg, "max_linear_speed", Value::Double(0.02)).unwrap();
    assert_eq!(next.node.limits.linear_speed, 0.02);
    // Renames and remaps made at start survive a change.
    let mut named = cfg.clone();
    named.node.name = "left_arm".into();
    named
        .node
        .remaps
        .insert("joint_states".into(), "/left/joint_states".into());
    let next = set(&named, "damping", Value::Double(0.01)).unwrap();
    assert_eq!(next.node.name, "left_arm");
    assert_eq!(next.node.remaps, named.node.remaps);
    assert_eq!(next.params.damping.max, 0.01);
}

fn refused(cfg: &Config, name: &str, v: Value, expect: &[&str]) {
    let e = set(cfg, name, v.clone()).expect_err(&format!("{name} = {v} accepted"));
    assert_eq!(e.name, name);
    let text = e.to_string();
    assert!(text.contains(name), "{text}");
    for x in expect {
        assert!(text.contains(x), "{text:?} does not say {x:?}");
    }
}

#[test]
fn refusals_name_the_parameter_the_value_and_what_is_allowed() {
    let cfg = default();
    refused(&cfg, "rate_hz", Value::Double(0.0), &["0", "[1, 10000]"]);
    refused(
        &cfg,
        "rate_hz",
        Value::String("fast".into()),
        &["double", "string"],
    );
    refused(&cfg, "damping", Value::Double(f64::NAN), &["finite"]);
    refused(&cfg, "max_in_band", Value::Integer(9), &["[0, 8]"]);
    refused(
        &cfg,
        "compensate_under_safety",
        Value::String("yes".into()),
        &["bool", "string"],
    );
    refused(
        &cfg,
        "composition",
        Value::String("magic".into()),
        &["nsb", "recursive"],
    );
    // A gain above the rate makes the discrete loop overshoot.
    refused(
        &cfg,
        "tasks.ee_pose.gain",
        Value::Double(500.0),
        &["500", "rate_hz = 100"],
    );
    // A gain vector of the wrong length.
    refused(
        &cfg,
        "tasks.ee_pose.gain",
        Value::DoubleArray(vec![1.0, 2.0]),
        &["2 entries", "6 rows"],
    );
    // Cross-field: the rate may not fall below the largest gain.
    refused(&cfg, "rate_hz", Value::Double(1.0), &["gain"]);
    // Thresholds out of order: the whole set is validated, with the file's message.
    refused(
        &cfg,
        "tasks.manipulability.activation_min",
        Value::Double(0.001),
        &["0.001"],
    );
    refused(&cfg, "use_sim_time", Value::Bool(true), &["read-only"]);
    refused(
        &cfg,
        "command_topic",
        Value::String("/x".into()),
        &["read-only"],
    );
    refused(
        &cfg,
        "no_such_thing",
        Value::Integer(1),
        &["rate_hz", "tasks.<entry>.<field>"],
    );
    refused(
        &cfg,
        "tasks.nope.gain",
        Value::Double(1.0),
        &["ee_pose", "joint_limits"],
    );
    refused(&cfg, "tasks.ee_pose.desired", Value::Double(1.0), &["gain"]);
    let j = &cfg.model.joints[1];
    refused(
        &cfg,
        &format!("velocity_limits.{}", j.name),
        Value::Double(j.velocity_limit * 2.0),
        &["must be in [0, "],
    );
    // At start read-only parameters may be given.
    let at_start = cfg
        .with_parameters(&[("use_sim_time".into(), Value::Bool(true))], Phase::Start)
        .unwrap();
    assert!(at_start.node.use_sim_time);
}

#[test]
fn several_changes_apply_together_or_not_at_all() {
    let cfg = default();
    // Each alone is refused (the gain is above the rate, the rate below the gain) …
    let both = [
        ("rate_hz".to_string(), Value::Double(400.0)),
        ("tasks.ee_pose.gain".to_string(), Value::Double(300.0)),
    ];
    assert!(set(&cfg, "tasks.ee_pose.gain", Value::Double(300.0)).is_err());
    // … together they are consistent.
    let next = cfg.with_parameters(&both, Phase::Running).unwrap();
    assert_eq!(next.timing.rate_hz, 400.0);
    let bad = [
        ("damping".to_string(), Value::Double(0.01)),
        ("rate_hz".to_string(), Value::Double(-1.0)),
    ];
    let e = cfg.with_parameters(&bad, Phase::Running).unwrap_err();
    assert_eq!(e.name, "rate_hz");
}

#[test]
fn hierarchy_switches_to_a_file_of_the_same_chain_only() {
    let cfg = default();
    let case1 = common::repo().join("config/case1_joint_limits_opt.yaml");
    let next = set(
        &cfg,
        "hierarchy",
        Value::String(case1.display().to_string()),
    )
    .unwrap();
    assert_eq!(next.source, case1.display().to_string());
    assert!(next
        .hierarchy
        .levels
        .iter()
        .any(|l| l.name().contains("twin")));
    assert_eq!(next.node.command_topic, cfg.node.command_topic);
    assert_eq!(
        value(&next, "hierarchy"),
        Value::String(case1.display().to_string())
    );
    // In the same atomic set, the new file's own entries can be set (`ee_position` is not in
    // the running hierarchy).
    let next = cfg
        .with_parameters(
            &[
                (
                    "hierarchy".into(),
                    Value::String(case1.display().to_string()),
                ),
                ("tasks.ee_position.gain".into(), Value::Double(3.0)),
            ],
            Phase::Running,
        )
        .unwrap();
    assert_eq!(
        value(&next, "tasks.ee_position.gain"),
        Value::DoubleArray(vec![3.0; 3])
    );

    // A broken file: refused with the file's own error (path and what is wrong). The test's
    // own directory is listed as node.hierarchy_dirs would list it.
    let dir = std::env::temp_dir().join(format!("setik_params_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = cfg;
    cfg.node.hierarchy_dirs.push(dir.clone());
    let broken = dir.join("broken.yaml");
    let text = std::fs::read_to_string(&case1)
        .unwrap()
        .replace("../urdf/", &format!("{}/urdf/", common::repo().display()))
        .replace("role: set_based", "role: sometimes");
    std::fs::write(&broken, text).unwrap();
    refused(
        &cfg,
        "hierarchy",
        Value::String(broken.display().to_string()),
        &[
            "broken.yaml",
            "sometimes",
            "equality, set_based, optimization",
        ],
    );
    refused(
        &cfg,
        "hierarchy",
        Value::String("/nonexistent/h.yaml".into()),
        &["/nonexistent/h.yaml"],
    );
    // Another robot: only at start.
    let planar = dir.join("planar.yaml");
    std::fs::write(
        &planar,
        format!(
            "robot: {{urdf: {}/urdf/planar_3r.urdf, base: base, tip: tip}}\nhierarchy:\n  - {{name: p, task: position, role: equality}}\n",
            common::repo().display()
        ),
    )
    .unwrap();
    let planar_ok = setik::config::load_path(&planar);
    if planar_ok.is_ok() {
        refused(
            &cfg,
            "hierarchy",
            Value::String(planar.display().to_string()),
            &["cannot change while the node runs"],
        );
        let started = cfg
            .with_parameters(
                &[(
                    "hierarchy".into(),
                    Value::String(planar.display().to_string()),
                )],
                Phase::Start,
            )
            .unwrap();
        assert_eq!(started.model.dof(), 3);
    } else {
        panic!("fixture does not load: {:?}", planar_ok.err());
    }
}

#[test]
fn list_follows_the_prefix_and_depth_rule_of_rclcpp() {
    let names = [
        "rate_hz",
        "tasks.a.gain",
        "tasks.a.b.c",
        "tasks.b.gain",
        "velocity_limits.j1",
    ];
    let (all, ns) = params::list(names, &[], 0);
    assert_eq!(all.len(), 5);
    assert_eq!(
        ns,
        vec!["tasks.a", "tasks.a.b", "tasks.b", "velocity_limits"]
    );
    let (top, _) = params::list(names, &[], 1);
    assert_eq!(top, vec!["rate_hz"]);
    let (a, ns) = params::list(names, &["tasks.a".into()], 0);
    assert_eq!(a, vec!["tasks.a.gain", "tasks.a.b.c"]);
    assert_eq!(ns, vec!["tasks.a", "tasks.a.b"]);
    let (a1, _) = params::list(names, &["tasks.a".into()], 1);
    assert_eq!(a1, vec!["tasks.a.gain"]);
    // A prefix matches whole components only.
    let (none, _) = params::list(names, &["tasks.a.g".into()], 0);
    assert!(none.is_empty());
}

/// `--ros-args -p thread_priority:=50 -p lock_memory:=true`, as ros2_control's node takes
/// them: set at start, read-only while running, refused out of range.
#[test]
fn real_time_settings_are_start_parameters() {
    let cfg = default();
    assert_eq!(value(&cfg, "thread_priority"), Value::Integer(0));
    assert_eq!(value(&cfg, "lock_memory"), Value::Bool(false));
    let at_start = cfg
        .with_parameters(
            &[
                ("thread_priority".into(), Value::Integer(50)),
                ("lock_memory".into(), Value::Bool(true)),
            ],
            Phase::Start,
        )
        .unwrap();
    assert_eq!(at_start.node.thread_priority, 50);
    assert!(at_start.node.lock_memory);
    assert_eq!(value(&at_start, "thread_priority"), Value::Integer(50));
    refused(&cfg, "thread_priority", Value::Integer(50), &["read-only"]);
    refused(&cfg, "lock_memory", Value::Bool(true), &["read-only"]);
    let e = cfg
        .with_parameters(
            &[("thread_priority".into(), Value::Integer(120))],
            Phase::Start,
        )
        .expect_err("120 accepted");
    assert_eq!(e.name, "thread_priority");
    assert!(
        e.to_string().contains("120") && e.to_string().contains("[0, 99]"),
        "{e}"
    );
    let d = cfg.parameter("thread_priority").unwrap().descriptor;
    assert!(d.read_only);
    assert_eq!(d.kind, Kind::Integer);
    assert!(matches!(d.range, Some(Range::Integer(0, 99))));
}

/// No file-read oracle: while the node runs, `hierarchy` reads only inside the start
/// configuration's directory and its `node.hierarchy_dirs`, and the URDF a file names likewise;
/// a file outside is refused before it is opened, with nothing of it in the answer. At start
/// the operator's choice is free.
#[test]
fn a_run_time_hierarchy_reads_only_inside_the_allowed_directories() {
    let dir = std::env::temp_dir().join(format!("setik_allowed_test_{}", std::process::id()));
    let extra = dir.join("extra");
    std::fs::create_dir_all(&extra).unwrap();
    let urdf = common::repo().join("urdf/j2s7s300.urdf");
    let default = std::fs::read_to_string(common::repo().join("config/jaco2_default.yaml"))
        .unwrap()
        .replace("../urdf/j2s7s300.urdf", &urdf.display().to_string());
    let start = dir.join("start.yaml");
    std::fs::write(
        &start,
        default.replace("\nnode:\n", "\nnode:\n  hierarchy_dirs: [extra]\n"),
    )
    .unwrap();
    let cfg = setik::config::load_path(&start).unwrap();
    // The start file's directory, its URDF's, and the listed one (relative to the file).
    assert_eq!(
        cfg.node.hierarchy_dirs,
        [dir.clone(), common::repo().join("urdf"), dir.join("extra")]
    );
    // Inside: beside the start file, in a listed directory, and by bare name.
    std::fs::write(extra.join("other.yaml"), &default).unwrap();
    assert!(set(
        &cfg,
        "hierarchy",
        Value::String(extra.join("other.yaml").display().to_string())
    )
    .is_ok());
    assert!(set(&cfg, "hierarchy", Value::String("other.yaml".into())).is_ok());
    // Outside: refused naming the allowed directories, never quoting the file.
    for secret in ["/etc/passwd", "/proc/self/environ"] {
        let e = set(&cfg, "hierarchy", Value::String(secret.into()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("outside the directories") && e.contains(&dir.display().to_string()),
            "{e}"
        );
        assert!(!e.contains("root:") && !e.contains("PATH="), "{e}");
    }
    let up = format!("{}/../../etc/passwd", extra.display());
    assert!(set(&cfg, "hierarchy", Value::String(up)).is_err());
    // A file inside whose robot.urdf leads outside: refused before the URDF is read.
    std::fs::write(
        extra.join("sneaky.yaml"),
        default.replace(&urdf.display().to_string(), "/etc/passwd"),
    )
    .unwrap();
    let e = set(&cfg, "hierarchy", Value::String("sneaky.yaml".into()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"/etc/passwd\" is outside"), "{e}");
    // hierarchy_dirs itself cannot be widened by a switch: the running ones stay.
    std::fs::write(
        extra.join("wider.yaml"),
        default.replace("\nnode:\n", "\nnode:\n  hierarchy_dirs: [/etc]\n"),
    )
    .unwrap();
    let next = set(&cfg, "hierarchy", Value::String("wider.yaml".into())).unwrap();
    assert_eq!(next.node.hierarchy_dirs, cfg.node.hierarchy_dirs);
    // At start, what the operator gives is exempt.
    assert!(cfg
        .with_parameters(
            &[(
                "hierarchy".into(),
                Value::String(
                    common::repo()
                        .join("config/case1_joint_limits_opt.yaml")
                        .display()
                        .to_string()
                )
            )],
            Phase::Start
        )
        .is_ok());
}

/// The probes of the file-read oracle: a secret the test writes outside the allowed
/// directories is refused without a word of it, and a FIFO there is never opened (opening a
/// FIFO for reading blocks until a writer comes: the set would hang).
#[test]
fn a_secret_file_and_a_fifo_outside_are_refused_without_being_opened() {
    let dir = std::env::temp_dir().join(format!("setik_probe_test_{}", std::process::id()));
    let outside = dir.join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    let urdf = common::repo().join("urdf/j2s7s300.urdf");
    let default = std::fs::read_to_string(common::repo().join("config/jaco2_default.yaml"))
        .unwrap()
        .replace("../urdf/j2s7s300.urdf", &urdf.display().to_string());
    std::fs::create_dir_all(dir.join("cfg")).unwrap();
    let start = dir.join("cfg/start.yaml");
    std::fs::write(&start, &default).unwrap();
    let cfg = setik::config::load_path(&start).unwrap();
    let secret = outside.join("secret.yaml");
    std::fs::write(&secret, "api_key: SUPERSECRET-12345\n").unwrap();
    let e = set(
        &cfg,
        "hierarchy",
        Value::String(secret.display().to_string()),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("outside the directories"), "{e}");
    assert!(!e.contains("api_key") && !e.contains("SUPERSECRET"), "{e}");
    let fifo = outside.join("fifo.yaml");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo {}", fifo.display());
    let (tx, rx) = std::sync::mpsc::channel();
    let (c, path) = (cfg.clone(), fifo.display().to_string());
    std::thread::spawn(move || {
        let _ = tx.send(
            set(&c, "hierarchy", Value::String(path))
                .map(|_| ())
                .map_err(|e| e.to_string()),
        );
    });
    let answer = rx.recv_timeout(std::time::Duration::from_secs(10));
    if answer.is_err() {
        // It opened the FIFO and waits for a writer: let it go, then fail.
        let _ = std::fs::OpenOptions::new().write(true).open(&fifo);
    }
    let e = answer
        .expect("the set hung: it opened the FIFO")
        .unwrap_err();
    assert!(e.contains("outside the directories"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `node.parameters: read_only`: every parameter is read-only in its descriptor, a set is
/// refused with the standard reason, a hierarchy switch too unless `hierarchy` is listed in
/// `node.writable_parameters`; a listed one stays writable; the lock itself survives a switch;
/// a bad value is refused naming the key.
#[test]
fn a_read_only_node_refuses_every_set_but_the_writable_ones() {
    let dir = std::env::temp_dir().join(format!("setik_lock_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = common::repo().join("urdf/j2s7s300.urdf");
    let default = std::fs::read_to_string(common::repo().join("config/jaco2_default.yaml"))
        .unwrap()
        .replace("../urdf/j2s7s300.urdf", &urdf.display().to_string());
    let write = |name: &str, node: &str| {
        let p = dir.join(name);
        std::fs::write(
            &p,
            default.replace("\nnode:\n", &format!("\nnode:\n{node}")),
        )
        .unwrap();
        p
    };
    let locked =
        setik::config::load_path(&write("locked.yaml", "  parameters: read_only\n")).unwrap();
    assert!(locked.parameters().iter().all(|p| p.descriptor.read_only));
    for (name, v) in [
        ("damping", Value::Double(0.04)),
        ("max_linear_speed", Value::Double(0.02)),
        ("hierarchy", Value::String("locked.yaml".into())),
    ] {
        let e = set(&locked, name, v).unwrap_err().to_string();
        assert!(e.contains("cannot be set because it is read-only"), "{e}");
    }
    // At start the operator's parameters still apply.
    assert!(locked
        .with_parameters(&[("damping".into(), Value::Double(0.04))], Phase::Start)
        .is_ok());
    let some = setik::config::load_path(&write(
        "some.yaml",
        "  parameters: read_only\n  writable_parameters: [max_linear_speed, hierarchy]\n",
    ))
    .unwrap();
    let writable: Vec<String> = some
        .parameters()
        .into_iter()
        .filter(|p| !p.descriptor.read_only)
        .map(|p| p.descriptor.name)
        .collect();
    assert_eq!(writable, ["max_linear_speed", "hierarchy"]);
    assert!(set(&some, "max_linear_speed", Value::Double(0.02)).is_ok());
    assert!(set(&some, "damping", Value::Double(0.04)).is_err());
    // A switch keeps the running lock, whatever the new file says.
    let open = write("open.yaml", "");
    let next = set(
        &some,
        "hierarchy",
        Value::String(open.display().to_string()),
    )
    .unwrap();
    assert_eq!(next.node.parameter_lock, some.node.parameter_lock);
    let e = setik::config::load_path(&write("bad.yaml", "  parameters: locked\n"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("node.parameters") && e.contains("read_only"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
