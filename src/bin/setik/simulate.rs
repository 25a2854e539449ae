//! `setik simulate` and `setik reproduce`: run, write timeseries.csv, summary.json and plots.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use std::time::Instant;

use anyhow::{Context, Result};
use setik::config::waypoints::WaypointFile;
use setik::simulation::{simulate, SimOptions, SimRecord};

/// A progress bar on stderr when it is a terminal.
fn progress_bar(label: &str) -> impl FnMut(f64) + '_ {
    let tty = std::io::stderr().is_terminal();
    move |f: f64| {
        if tty {
            let width = 30;
            let filled = (f * width as f64).round() as usize;
            eprint!(
                "\r{label} [{}{}] {:>3.0}%",
                "#".repeat(filled),
                " ".repeat(width - filled.min(width)),
                f * 100.0
            );
            if f >= 1.0 {
                eprintln!();
            }
            let _ = std::io::stderr().flush();
        }
    }
}

/// Write one run's files (and the scene's data, [`crate::scene`]); returns the plot paths.
fn write(
    record: &SimRecord,
    cfg: &setik::config::Config,
    out: &Path,
    title: &str,
    plots: bool,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("timeseries.csv"), record.to_csv())?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&record.summary)? + "\n",
    )?;
    std::fs::write(out.join("plot_data.csv"), plot_data(record))?;
    let scene = crate::scene::write(record, cfg, out, title, plots)?;
    if plots {
        let mut paths = crate::plots::all(record, out, title)?;
        paths.extend(scene);
        Ok(paths)
    } else {
        Ok(Vec::new())
    }
}

/// The data of the joint and distance plots at fixed precision, every 10th sample: what a
/// committed copy of those pictures is checked against (their PNG bytes depend on the
/// platform's maths library).
fn plot_data(record: &SimRecord) -> String {
    let cols: Vec<usize> = record
        .header
        .iter()
        .enumerate()
        .filter(|(_, h)| *h == "t" || h.starts_with("q.") || h.starts_with("distance."))
        .map(|(k, _)| k)
        .collect();
    let w = record.header.len().max(1);
    let mut out: String = cols
        .iter()
        .map(|&k| record.header[k].as_str())
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for row in record.data.chunks_exact(w).step_by(10) {
        let line: Vec<String> = cols.iter().map(|&k| format!("{:.5}", row[k])).collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}

pub(crate) fn run_one(
    cfg: &setik::config::Config,
    config_name: &str,
    waypoints: &Path,
    out: &Path,
    options: SimOptions,
    plots: bool,
) -> Result<()> {
    let wp = WaypointFile::load(waypoints)?;
    let t0 = Instant::now();
    let record = simulate(cfg, &wp, options, progress_bar("simulate"))?;
    let elapsed = t0.elapsed().as_secs_f64();
    let title = format!(
        "{} + {}",
        config_name,
        waypoints.file_stem().unwrap_or_default().to_string_lossy()
    );
    let paths = write(&record, cfg, out, &title, plots)?;
    let s = &record.summary;
    say!(
        "simulated {:.1} s ({} steps) in {:.3} s ({:.0}x real time)",
        s.duration_s,
        s.steps,
        elapsed,
        s.duration_s / elapsed.max(1e-9)
    );
    say!("{}", serde_json::to_string_pretty(s)?);
    say!("wrote {}/timeseries.csv, summary.json", out.display());
    for p in paths {
        say!("plot: {}", p.display());
    }
    Ok(())
}

/// The paper's four experiments, then the obstacle sweep with and without the distance tasks'
/// twins: (name, config file, config YAML, waypoint YAML, keep the distance twins), embedded so
/// that `setik reproduce` needs no file next to the binary.
pub(crate) const EXPERIMENTS: [(&str, &str, &str, &str, bool); 6] = [
    (
        "case1_joint_limits",
        "case1_joint_limits.yaml",
        include_str!("../../../config/case1_joint_limits.yaml"),
        include_str!("../../../config/case1_square.yaml"),
        true,
    ),
    (
        "case1_joint_limits_opt",
        "case1_joint_limits_opt.yaml",
        include_str!("../../../config/case1_joint_limits_opt.yaml"),
        include_str!("../../../config/case1_square.yaml"),
        true,
    ),
    (
        "case2_manipulability",
        "case2_manipulability.yaml",
        include_str!("../../../config/case2_manipulability.yaml"),
        include_str!("../../../config/case2_line.yaml"),
        true,
    ),
    (
        "case2_manipulability_opt",
        "case2_manipulability_opt.yaml",
        include_str!("../../../config/case2_manipulability_opt.yaml"),
        include_str!("../../../config/case2_line.yaml"),
        true,
    ),
    (
        "obstacle_sweep",
        "jaco2_table_obstacles.yaml",
        include_str!("../../../config/jaco2_table_obstacles.yaml"),
        include_str!("../../../config/obstacle_sweep.yaml"),
        true,
    ),
    (
        "obstacle_sweep_no_twin",
        "jaco2_table_obstacles.yaml",
        include_str!("../../../config/jaco2_table_obstacles.yaml"),
        include_str!("../../../config/obstacle_sweep.yaml"),
        false,
    ),
];

/// `cfg` without the optimization twins of its distance tasks (the obstacle sweep's
/// comparison). Twins are at the low-priority end, so no other level's index changes.
fn without_distance_twins(cfg: &mut setik::config::Config) {
    cfg.hierarchy.levels.retain(|l| {
        !(matches!(l.role(), setik::Role::Optimization { twin_of: Some(_) })
            && l.task().as_distance().is_some())
    });
}

/// Issue 17's reproducer on the embedded default: joint 4 reaches its activation threshold at
/// its velocity limit. Run with the braking envelope (as the node runs) and with the plain
/// rate limit it replaced; `braking/joint4.png` shows both against the thresholds.
fn braking(out: &Path, plots: bool) -> Result<Vec<PathBuf>> {
    const JOINT: &str = "j2s7s300_joint_4";
    let cfg = setik::config::load_default()?;
    let wp = WaypointFile::from_str(
        include_str!("../../../tests/fixtures/joint4_braking_waypoints.yaml"),
        "<embedded tests/fixtures/joint4_braking_waypoints.yaml>",
    )?;
    let braked = simulate(
        &cfg,
        &wp,
        SimOptions::default(),
        progress_bar("joint4_braking"),
    )?;
    let plain_options = SimOptions {
        braking_envelope: false,
        ..SimOptions::default()
    };
    let plain = simulate(
        &cfg,
        &wp,
        plain_options,
        progress_bar("joint4_plain_rate_limit"),
    )?;
    let level = cfg
        .hierarchy
        .index_of(&format!("joint_limits/{JOINT}"))
        .ok_or_else(|| anyhow::anyhow!("the default has no joint-limit task for {JOINT}"))?;
    let th = cfg.hierarchy.levels[level]
        .thresholds()
        .and_then(|t| t.lower())
        .ok_or_else(|| anyhow::anyhow!("{JOINT}'s task has no lower threshold"))?;
    let joint = cfg
        .model
        .joints
        .iter()
        .find(|j| j.name == JOINT)
        .ok_or_else(|| anyhow::anyhow!("no joint {JOINT}"))?;
    let lowest = |r: &SimRecord| {
        r.column(&format!("q.{JOINT}"))
            .unwrap_or_default()
            .into_iter()
            .fold(f64::INFINITY, f64::min)
    };
    let step = |r: &SimRecord| r.summary.max_command_change_rad_s;
    // a_i·dt per joint, as "0.04–0.06".
    let dt = 1.0 / cfg.timing.rate_hz;
    let a_dt = cfg.node.max_joint_acceleration.as_deref().unwrap_or(&[]);
    let (lo, hi) = a_dt.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), a| {
        (lo.min(a * dt), hi.max(a * dt))
    });
    say!(
        "joint4_braking: {JOINT} lowest {:.5} rad against its safety threshold {:.5} with the braking envelope ({} samples past), {:.5} with a plain rate limit ({} samples past); largest command change {:.3} and {:.3} rad/s per tick (a·dt = {lo:.2}–{hi:.2})",
        lowest(&braked),
        th.safety,
        braked.summary.safety_violations,
        lowest(&plain),
        plain.summary.safety_violations,
        step(&braked),
        step(&plain),
    );
    let dir = out.join("braking");
    std::fs::create_dir_all(&dir)?;
    // The data of the picture, at fixed precision (a committed copy is checked against it).
    let column = |r: &SimRecord, c: &str| r.column(c).unwrap_or_default();
    let (t, q_env, q_plain) = (
        column(&braked, "t"),
        column(&braked, &format!("q.{JOINT}")),
        column(&plain, &format!("q.{JOINT}")),
    );
    let mut csv = String::from("t,q_braking_envelope,q_plain_rate_limit\n");
    for ((t, a), b) in t.iter().zip(&q_env).zip(&q_plain) {
        csv.push_str(&format!("{t:.2},{a:.5},{b:.5}\n"));
    }
    std::fs::write(dir.join("joint4.csv"), csv)?;
    if !plots {
        return Ok(Vec::new());
    }
    Ok(vec![crate::plots::braking_comparison(
        &braked,
        &plain,
        JOINT,
        (joint.lower, th.safety, th.activation),
        &dir.join("joint4.png"),
    )?])
}

pub(crate) fn reproduce(out: &Path, plots: bool) -> Result<()> {
    let t0 = Instant::now();
    let mut rows = Vec::new();
    let mut all_plots = Vec::new();
    for (name, file, config, waypoints, twins) in EXPERIMENTS {
        let mut cfg = setik::config::load_with_urdf_text(
            config,
            &format!("<embedded config/{file}>"),
            setik::config::JACO2_URDF,
        )?;
        if !twins {
            without_distance_twins(&mut cfg);
        }
        let wp = WaypointFile::from_str(waypoints, "<embedded waypoints>")?;
        // The obstacle sweep's path runs into the ball and under the table on purpose: it is
        // followed whole (a blocked waypoint is skipped), not held at the first one.
        let options = SimOptions {
            on_goal_failure: name
                .starts_with("obstacle_sweep")
                .then_some(setik::trajectory::OnGoalFailure::Skip),
            ..SimOptions::default()
        };
        let record = simulate(&cfg, &wp, options, progress_bar(name))?;
        all_plots.extend(write(&record, &cfg, &out.join(name), name, plots)?);
        rows.push((name, record.summary));
    }
    say!(
        "{:<26} {:>11} {:>22} {:>12} {:>12} {:>10} {:>10} {:>14} {:>12}",
        "experiment",
        "activations",
        "joints reaching limits",
        "rms err [mm]",
        "max err [mm]",
        "min w",
        "violations",
        "min dist [mm]",
        "penetrations"
    );
    for (name, s) in &rows {
        let act: usize = s.activations.values().sum();
        let min_distance = s
            .min_distance_m
            .values()
            .cloned()
            .reduce(f64::min)
            .map_or("-".to_string(), |d| format!("{:.1}", d * 1e3));
        say!(
            "{:<26} {:>11} {:>22} {:>12.2} {:>12.2} {:>10} {:>10} {:>14} {:>12}",
            name,
            act,
            s.joints_reaching_limits.len(),
            s.rms_tracking_error_m * 1e3,
            s.max_tracking_error_m * 1e3,
            s.min_manipulability
                .map_or("-".to_string(), |w| format!("{w:.4}")),
            s.safety_violations,
            min_distance,
            s.penetrations
        );
    }
    for (name, s) in &rows {
        if !s.joints_reaching_limits.is_empty() {
            say!(
                "{name}: joints reaching limits: {}",
                s.joints_reaching_limits.join(", ")
            );
        }
    }
    all_plots.extend(braking(out, plots)?);
    for p in all_plots {
        say!("plot: {}", p.display());
    }
    say!(
        "{} experiments in {:.2} s; outputs in {}",
        EXPERIMENTS.len() + 1,
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
