//! `setik init`: a commented configuration written from a URDF ([`setik::init`]).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

/// `setik init`'s arguments.
#[derive(clap::Args, Debug)]
pub(crate) struct InitArgs {
    /// The URDF (expanded: run xacro first).
    #[arg(long)]
    urdf: PathBuf,
    /// The chain's base link.
    #[arg(long)]
    base: String,
    /// The chain's tip link.
    #[arg(long)]
    tip: String,
    /// Where to write the configuration (default: standard output).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where package://NAME/ points: NAME=DIR (repeatable); else the ament index
    /// (AMENT_PREFIX_PATH) of a sourced workspace.
    #[arg(long = "package")]
    packages: Vec<String>,
    /// Joint acceleration limits [rad/s²]: one value for all, or one per joint, comma separated.
    #[arg(long, value_delimiter = ',')]
    max_joint_acceleration: Option<Vec<f64>>,
    /// A ros2_control joint_limits.yaml: its max_acceleration per joint.
    #[arg(long)]
    joint_limits: Option<PathBuf>,
    /// The arm stands on a table (the plane of its base): the table task is on.
    #[arg(long)]
    table: bool,
    /// The home, comma separated, chain order (default: chosen from the samples).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    home: Option<Vec<f64>>,
    /// Random configurations sampled.
    #[arg(long, default_value_t = 10_000)]
    samples: usize,
    /// Their seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A link to leave without bodies (repeatable): a chain link, or one hanging off the chain
    /// (a finger).
    #[arg(long = "skip-link")]
    skip_links: Vec<String>,
    /// Overwrite --out if it exists.
    #[arg(long)]
    force: bool,
}

/// Write the configuration; print a summary to stderr.
pub(crate) fn command(a: InitArgs) -> Result<()> {
    let mut packages = Vec::new();
    for p in &a.packages {
        let Some((name, dir)) = p.split_once('=') else {
            bail!("--package {p:?}: give NAME=DIR, the package's name and its directory");
        };
        packages.push((name.to_string(), PathBuf::from(dir)));
    }
    let mut o = setik::init::InitOptions::new(a.urdf, &a.base, &a.tip);
    o.packages = setik::init::Packages::from_env(packages);
    o.max_joint_acceleration = a.max_joint_acceleration;
    o.joint_limits = a.joint_limits;
    o.table = a.table;
    o.home = a.home;
    o.samples = a.samples;
    o.seed = a.seed;
    o.skip_links = a.skip_links;
    if let Some(out) = &a.out {
        if out.exists() && !a.force {
            bail!(
                "--out {}: the file exists; pass --force to overwrite it",
                out.display()
            );
        }
        let dir = out
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        o.out_dir = Some(dir.to_path_buf());
    }
    let g = setik::init::init(&o)?;
    match &a.out {
        Some(out) => {
            std::fs::write(out, &g.yaml)
                .with_context(|| format!("--out {}: cannot write it", out.display()))?;
            eprintln!(
                "wrote {}: {} bodies, {} self-collision pairs, {} limited joints, manipulability σ_s {:.2e}; check it with `setik check {}`",
                out.display(),
                g.bodies.len(),
                g.pairs.len(),
                g.joints.len(),
                g.manipulability.0,
                out.display()
            );
        }
        None => say_part!("{}", g.yaml),
    }
    Ok(())
}
