//! The pictures docs/ shows are `setik reproduce`'s, and the data beside each (CSV at fixed
//! precision, written by reproduce with the picture) is what reproduce gives now: a change that
//! moves what a committed picture shows fails here until `launch_scripts/regenerate_images.sh`
//! is run. PNG bytes are not compared: they depend on the platform's maths library.

mod common;

/// docs/<name>.csv and reproduce's file it comes from (launch_scripts/regenerate_images.sh).
const IMAGES: [(&str, &str); 4] = [
    ("joint4_braking", "braking/joint4.csv"),
    ("case1_joints", "case1_joint_limits/plot_data.csv"),
    ("obstacle_sweep_scene", "obstacle_sweep/scene.csv"),
    ("obstacle_sweep_distances", "obstacle_sweep/plot_data.csv"),
];

#[test]
fn the_committed_pictures_data_is_what_reproduce_gives() {
    let out = std::env::temp_dir().join(format!("setik_images_{}", std::process::id()));
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_setik"))
        .args(["reproduce", "--no-plots", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "setik reproduce: {status}");
    for (name, from) in IMAGES {
        let docs = common::repo().join(format!("docs/{name}"));
        assert!(
            docs.with_extension("png").exists(),
            "docs/{name}.png is missing"
        );
        let committed = std::fs::read_to_string(docs.with_extension("csv")).unwrap();
        let now = std::fs::read_to_string(out.join(from)).unwrap();
        if committed != now {
            let line = committed
                .lines()
                .zip(now.lines())
                .position(|(a, b)| a != b)
                .map_or("the length".to_string(), |k| format!("line {}", k + 1));
            panic!(
                "docs/{name}.csv differs from reproduce's {from} at {line}: run launch_scripts/regenerate_images.sh"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}
