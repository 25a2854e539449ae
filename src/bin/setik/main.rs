//! `setik`: the command-line front of the set-based multi-task priority IK library.
//!
//! Subcommands: `check` (validate and print a hierarchy), `fk` (pose and Jacobian of a chain),
//! `bench` (time the allocation-free solver step).

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};

/// `println!` for a command's output, without its panic when the reader has gone: Rust ignores
/// SIGPIPE, so `setik check | head -3` makes the write fail with EPIPE, and `println!` panics
/// on that. The error goes up with `?`, and [`main`] ends quietly on a broken pipe, as a filter
/// ended by SIGPIPE does.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?
    }};
}

/// [`say!`] without the newline (`print!`).
macro_rules! say_part {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($arg)*)?
    }};
}

mod bench;
mod demo;
mod init;
mod plots;
mod scene;
mod simulate;

/// The global allocator: the system's, with a counter that only `setik bench` switches on.
///
/// Off (every other command, the node among them) an allocation costs one relaxed load of a
/// flag that is never written, so its cache line stays shared by every core: no atomic
/// read-modify-write and no contention between threads. On, each allocation also increments a
/// shared counter, which is what `setik bench` reports per solver step.
struct CountingAllocator;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

#[inline]
fn count() {
    if COUNTING.load(Ordering::Relaxed) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call unchanged to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Start counting heap allocations (`setik bench` only).
pub(crate) fn count_allocations() {
    COUNTING.store(true, Ordering::Relaxed);
}

/// Heap allocations counted since [`count_allocations`] (0 if it was never called).
pub(crate) fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

#[derive(Parser, Debug)]
#[command(
    name = "setik",
    version,
    about = "Set-based multi-task priority inverse kinematics (Di Lillo, Chiaverini, Antonelli 2019)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Write a commented configuration for an arm from its URDF: joint limits, collision bodies
    /// from its own geometry, self-collision pairs, manipulability thresholds and a home.
    Init(init::InitArgs),
    /// Validate a configuration and print the resolved hierarchy (the embedded Jaco² default if
    /// CONFIG is omitted).
    Check {
        /// Configuration YAML.
        config: Option<PathBuf>,
    },
    /// Forward kinematics: the tip pose and the 6×n geometric Jacobian (rows [linear; angular],
    /// base frame).
    Fk {
        /// URDF file.
        #[arg(long)]
        urdf: PathBuf,
        /// Base link.
        #[arg(long)]
        base: String,
        /// Tip link.
        #[arg(long)]
        tip: String,
        /// Joint positions, comma separated, chain order [rad or m].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        q: Vec<String>,
        /// A tool frame on the tip: x,y,z,roll,pitch,yaw [m, rad] in the tip's frame (as
        /// `robot.tool`); the pose and Jacobian are then the tool's.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        tool: Option<Vec<String>>,
        /// Print exactly one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Closed-loop kinematic simulation of a hierarchy following a waypoint file; writes
    /// timeseries.csv, summary.json and plots to --out.
    Simulate {
        /// Configuration YAML (default: the embedded Jaco² hierarchy).
        config: Option<PathBuf>,
        /// Waypoint YAML.
        #[arg(long)]
        waypoints: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out/simulate")]
        out: PathBuf,
        /// Simulated time [s] (default: until the path ends, plus 1 s).
        #[arg(long)]
        duration: Option<f64>,
        /// First-order actuator lag time constant [s].
        #[arg(long, default_value_t = 0.0)]
        actuator_lag: f64,
        /// Feedback delay [control steps].
        #[arg(long, default_value_t = 0)]
        feedback_delay: usize,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// Run the paper's four experiments (case studies 1 and 2, with and without optimization
    /// tasks) and print the comparison table.
    Reproduce {
        /// Output directory (one sub-directory per experiment).
        #[arg(long, default_value = "out/reproduce")]
        out: PathBuf,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// The ROS 2 controller node `ik_controller` (default: the embedded Jaco² configuration).
    /// Domain from ROS_DOMAIN_ID; ROS_LOCALHOST_ONLY=1 keeps it on loopback.
    ///
    /// ROS arguments follow, as for any ROS 2 node: `--ros-args -r from:=to -r __node:=NAME
    /// -r __ns:=/NS -p name:=value --params-file FILE --log-level LEVEL`.
    Run {
        /// Configuration YAML.
        config: Option<PathBuf>,
    },
    /// The kinematic loopback node: integrates the commands, publishes joint states.
    Loopback {
        /// Configuration YAML (the command adapter and topic come from its `node:` section).
        config: Option<PathBuf>,
        /// Joint-state rate [Hz] (default: the config's node.loopback_rate_hz).
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Extra latency of each joint state [ms].
        #[arg(long, default_value_t = 0.0)]
        latency_ms: f64,
        /// Fraction of joint states dropped (seeded), 0..1.
        #[arg(long, default_value_t = 0.0)]
        drop: f64,
        /// Take each command as one 10 ms point (the kinova driver) instead of holding it
        /// (ros2_control).
        #[arg(long)]
        point_per_message: bool,
        /// Subscribe to commands reliably while holding the last one, as ros2_control does
        /// (default: best effort when holding the last command, which needs only the latest;
        /// --point-per-message always subscribes reliably).
        #[arg(long)]
        reliable_commands: bool,
        /// Publish the state when each command arrives instead of at --rate-hz: the node then
        /// has exactly one step of delay, as `simulate --feedback-delay 1`.
        #[arg(long)]
        sample_on_command: bool,
        /// Start configuration, comma separated [rad] (default: Jaco² Home or limit mid-points).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        initial_q: Option<Vec<f64>>,
    },
    /// The main job with no robot: node + loopback over DDS on a domain of their own, localhost
    /// only, fed the case-study-1 square as waypoints; prints progress and the tracking figures.
    Demo {
        /// The configuration to run (default: the embedded Jaco² one); the arm starts at its
        /// `robot.home`.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Give up after this long [s].
        #[arg(long, default_value_t = 90.0)]
        timeout: f64,
    },
    /// A bare loop sleeping to absolute deadlines (the node's sleep method): the reference for
    /// the node's loop lateness. Prints p50/p99/p99.9 lateness.
    ///
    /// With --publish, every cycle also hands a zero command to a publisher thread that
    /// publishes it through the configuration's command adapter, as `setik run` does with
    /// nothing solved: the floor of the node's CPU (DDS and the hand-off). Prints the CPU too.
    SleepBench {
        /// Rate [Hz].
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        /// Duration [s].
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Print exactly one JSON object.
        #[arg(long)]
        json: bool,
        /// Publish a command every cycle (node `setik_publish_floor`; DDS, so on this
        /// project's machines under ../shared/netns-run).
        #[arg(long)]
        publish: bool,
        /// Configuration YAML: the node's real-time settings (`thread_priority`,
        /// `cpu_affinity`), so that the loop runs as the node's would, and for --publish the
        /// command adapter and topic.
        #[arg(long)]
        config: Option<PathBuf>,
        /// With --publish: publish from the loop itself, without the node's hand-off to a
        /// publisher thread (what the node does not do: it would allocate and lock per cycle).
        #[arg(long)]
        from_loop: bool,
    },
    /// Time the solver step over a fixed pseudo-random set of configurations and targets.
    Bench {
        /// Configuration YAML (default: the embedded Jaco² hierarchy).
        config: Option<PathBuf>,
        /// Steps per scenario.
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        /// Print exactly one JSON object.
        #[arg(long)]
        json: bool,
    },
}

fn load(config: Option<&PathBuf>) -> anyhow::Result<setik::config::Config> {
    Ok(match config {
        Some(p) => setik::config::load_path(p)?,
        None => setik::config::load_default()?,
    })
}

fn run() -> anyhow::Result<()> {
    // `--ros-args ...` belongs to ROS, not to clap: split it off first, as rclcpp strips it.
    let mut argv: Vec<String> = std::env::args().collect();
    let ros_args = match argv.iter().position(|a| a == "--ros-args") {
        Some(i) => argv.split_off(i),
        None => Vec::new(),
    };
    let cli = Cli::parse_from(argv);
    match cli.command {
        Command::Check { config } => {
            if let Some(path) = &config {
                if let Some(topic) = setik::config::urdf_topic(path)? {
                    say!(
                        "config: {}\nrobot: URDF from {topic}: every key, type and task kind parses; \
                         the rest (links, joints, thresholds, collision bodies, the solver) needs \
                         the chain and is checked when `setik run` receives it",
                        path.display()
                    );
                    return Ok(());
                }
            }
            let cfg = load(config.as_ref())?;
            // Building the solver checks what validation cannot (e.g. target types).
            cfg.solver()?;
            say_part!("{}", cfg.describe());
        }
        Command::Fk {
            urdf,
            base,
            tip,
            q,
            tool,
            json,
        } => fk(&urdf, &base, &tip, &q, tool.as_deref(), json)?,
        Command::Simulate {
            config,
            waypoints,
            out,
            duration,
            actuator_lag,
            feedback_delay,
            no_plots,
        } => {
            let options = setik::simulation::SimOptions {
                duration_s: duration,
                integrator: setik::sim::IntegratorOptions {
                    actuator_lag_s: actuator_lag,
                    feedback_delay_steps: feedback_delay,
                },
                ..Default::default()
            };
            let cfg = load(config.as_ref())?;
            let name = config
                .as_ref()
                .and_then(|p| p.file_stem())
                .map_or("jaco2_default".into(), |s| s.to_string_lossy().into_owned());
            simulate::run_one(&cfg, &name, &waypoints, &out, options, !no_plots)?;
        }
        Command::Reproduce { out, no_plots } => simulate::reproduce(&out, !no_plots)?,
        Command::Run { config } => {
            let args = setik::ros::args::RosArgs::parse(&ros_args, "ik_controller")?;
            let urdf_topic = match &config {
                Some(p) => setik::config::urdf_topic(p)?,
                None => None,
            };
            let enclave = args.enclave.clone();
            on_dds("setik", enclave.as_deref(), |network, context| async move {
                let mut cfg = match (urdf_topic, &config) {
                    (Some(topic), Some(path)) => {
                        let Some(cfg) = wait_for_urdf(&context, &args, &topic, path).await? else {
                            return Ok(());
                        };
                        cfg
                    }
                    _ => load(config.as_ref())?,
                };
                setik::ros::args::apply(&mut cfg, &args)?;
                eprintln!(
                    "setik: {} on domain {}, discovery range {:?}",
                    cfg.node.name, network.domain_id, network.range
                );
                setik::ros::node::run_process(cfg, context, setik::ros::shutdown_signal()).await?;
                Ok(())
            })?;
        }
        Command::Loopback {
            config,
            rate_hz,
            latency_ms,
            drop,
            point_per_message,
            reliable_commands,
            sample_on_command,
            initial_q,
        } => {
            let cfg = load(config.as_ref())?;
            let mut options = demo::loopback_options(
                &cfg,
                rate_hz,
                latency_ms,
                drop,
                point_per_message,
                initial_q,
            )?;
            options.reliable_commands = reliable_commands;
            options.sample_on_command = sample_on_command;
            // The loopback stands in for a driver: the same environment secures it.
            on_dds("setik loopback", None, |_, context| async move {
                setik::ros::loopback::run(cfg, options, context, setik::ros::shutdown_signal())
                    .await?;
                Ok(())
            })?;
        }
        Command::SleepBench {
            rate_hz,
            seconds,
            json,
            publish,
            config,
            from_loop,
        } => sleep_bench(rate_hz, seconds, json, publish, config, from_loop)?,
        Command::Init(args) => init::command(args)?,
        Command::Demo { config, timeout } => {
            runtime()?.block_on(demo::run(config.as_deref(), timeout))?
        }
        Command::Bench {
            config,
            steps,
            json,
        } => bench_command(config, steps, json)?,
    }
    Ok(())
}

/// `setik sleep-bench`: the control loop's deadline sleep alone, or with the node's publishing.
fn sleep_bench(
    rate_hz: f64,
    seconds: f64,
    json: bool,
    publish: bool,
    config: Option<PathBuf>,
    from_loop: bool,
) -> anyhow::Result<()> {
    if !(rate_hz > 0.0 && rate_hz <= 100_000.0 && seconds > 0.0 && seconds <= 3600.0) {
        bail!("--rate-hz must be in (0, 100000] and --seconds in (0, 3600]");
    }
    let cfg = load(config.as_ref())?;
    let (paced, cpu) = if publish {
        let network = setik::ros::Network::from_env()?;
        runtime()?.block_on(async move {
            let context = setik::ros::context(network)?;
            setik::ros::node::publish_floor(&cfg, &context, rate_hz, seconds, from_loop).await
        })?
    } else {
        if from_loop {
            bail!("--from-loop is for --publish only");
        }
        setik::ros::realtime::pin_process(&cfg.node.cpu_affinity)?;
        if let Err(e) = setik::ros::realtime::set_fifo(cfg.node.thread_priority) {
            eprintln!("setik: warning: {e}");
        }
        (setik::ros::stats::bare_loop(rate_hz, seconds), f64::NAN)
    };
    let h = &paced.lateness;
    if json {
        let cpu = if cpu.is_nan() {
            "null".into()
        } else {
            format!("{cpu:.2}")
        };
        say!(
            "{{\"rate_hz\":{rate_hz},\"lateness\":{},\"overruns\":{},\"cpu_percent\":{cpu}}}",
            h.json(),
            paced.overruns
        );
    } else {
        say!(
            "{} at {rate_hz} Hz for {seconds} s: lateness p50 {:.0} µs p99 {:.0} µs p99.9 {:.0} µs, {} overruns{}",
            if publish { "publishing loop" } else { "bare loop" },
            h.percentile(0.5),
            h.percentile(0.99),
            h.percentile(0.999),
            paced.overruns,
            if publish { format!("; CPU {cpu:.1} % of a core") } else { String::new() }
        );
    }
    Ok(())
}

/// `setik bench`: the solver's and the controller's step, timed, with allocations counted.
fn bench_command(config: Option<PathBuf>, steps: usize, json: bool) -> anyhow::Result<()> {
    if steps == 0 {
        bail!("--steps 0: give at least one step");
    }
    let cfg = load(config.as_ref())?;
    count_allocations();
    // A zero per step must mean the step allocates nothing, not that nothing counts.
    let before = allocations();
    drop(std::hint::black_box(Box::new(0u64)));
    if allocations() == before {
        bail!("the allocation counter did not count a Box::new: allocation figures would be wrong");
    }
    let report = bench::run(&cfg, steps)?;
    if json {
        say!("{}", serde_json::to_string(&report.to_json())?);
    } else {
        say_part!("{}", report.to_text());
    }
    Ok(())
}

/// The DDS network and security the environment gives (as rcl reads them: `ROS_DOMAIN_ID`,
/// the discovery range, `ROS_SECURITY_*`, the enclave), the security said on stderr by `who`,
/// then `body` with the network and its participant, on the runtime. `setik run` and `setik
/// loopback` start so.
fn on_dds<F, Fut>(who: &str, enclave: Option<&str>, body: F) -> anyhow::Result<()>
where
    F: FnOnce(setik::ros::Network, ros2_client::Context) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<()>>,
{
    let network = setik::ros::Network::from_env()?;
    let security = setik::ros::Security::from_env(enclave)?;
    if let Some(line) = security.describe() {
        eprintln!("{who}: {line}");
    }
    runtime()?.block_on(async move {
        let context = setik::ros::secured_context(network, &security)?;
        body(network, context).await
    })
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// `setik run` of a configuration with `robot.urdf_topic`: the configuration once its URDF has
/// come (`None` on a shutdown before), waited for by a node of the name the node will have.
async fn wait_for_urdf(
    context: &ros2_client::Context,
    args: &setik::ros::args::RosArgs,
    topic: &str,
    path: &std::path::Path,
) -> anyhow::Result<Option<setik::config::Config>> {
    let name = args.node_name.as_deref().unwrap_or("ik_controller");
    let namespace = args.namespace.as_deref().unwrap_or("");
    let mut node = setik::ros::spawn_node(context, namespace, name, true)?;
    let topic = args.remap(topic).to_string();
    let cfg = setik::ros::robot_description::wait_for_config(
        &mut node,
        &topic,
        |urdf| setik::config::load_path_with_urdf(path, urdf),
        setik::ros::shutdown_signal(),
    )
    .await?;
    Ok(cfg)
}

fn fk(
    urdf: &std::path::Path,
    base: &str,
    tip: &str,
    q: &[String],
    tool: Option<&[String]>,
    json: bool,
) -> anyhow::Result<()> {
    let mut model = setik::Model::from_urdf_file(urdf, base, tip)?;
    if let Some(t) = tool {
        let v = finite_list("--tool", t, "tool offsets")?;
        let [x, y, z, roll, pitch, yaw] = v[..] else {
            bail!(
                "--tool has {} values: give x,y,z,roll,pitch,yaw [m, rad] in the tip's frame",
                v.len()
            );
        };
        let offset = setik::config::tool::offset([x, y, z], [roll, pitch, yaw]);
        model = model.with_tool(setik::config::tool::DEFAULT_TOOL_NAME, offset)?;
    }
    let n = model.dof();
    let values = finite_list("--q", q, "joint positions")?;
    if values.len() != n {
        bail!(
            "--q has {} values; the chain {base} -> {tip} has {n} joints: {}",
            values.len(),
            model.joint_names().join(", ")
        );
    }
    let mut data = model.data();
    setik::model::forward_kinematics(&model, &mut data, &values);
    let p = data.tip.translation.vector;
    let r = data.tip.rotation;
    let jac: Vec<Vec<f64>> = (0..6)
        .map(|i| (0..n).map(|j| data.jacobian[(i, j)]).collect())
        .collect();
    if json {
        let obj = serde_json::json!({
            "position": [p.x, p.y, p.z],
            "quaternion_xyzw": [r.i, r.j, r.k, r.w],
            "jacobian": jac,
        });
        say!("{}", serde_json::to_string(&obj)?);
    } else {
        let (roll, pitch, yaw) = r.euler_angles();
        say!(
            "chain: {base} -> {tip} ({n} joints: {})",
            model.joint_names().join(", ")
        );
        if let Some(t) = &model.tool {
            let o = t.link_from_tool.translation.vector;
            let (r, p, y) = t.link_from_tool.rotation.euler_angles();
            say!(
                "tool: {:?} on {} at xyz {:.6} {:.6} {:.6}, rpy {r:.6} {p:.6} {y:.6} (the pose below is the tool's)",
                t.name, t.link, o.x, o.y, o.z
            );
        }
        say!("position [m]:          {:.6} {:.6} {:.6}", p.x, p.y, p.z);
        say!(
            "quaternion xyzw:       {:.6} {:.6} {:.6} {:.6}",
            r.i,
            r.j,
            r.k,
            r.w
        );
        say!("rpy [rad]:             {roll:.6} {pitch:.6} {yaw:.6}");
        say!("jacobian (6x{n}, rows vx vy vz wx wy wz, base frame):");
        for (row, name) in jac.iter().zip(["vx", "vy", "vz", "wx", "wy", "wz"]) {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:>10.6}")).collect();
            say!("  {name} {}", cells.join(" "));
        }
    }
    Ok(())
}

/// Comma-separated numbers of the option `flag`, each finite.
fn finite_list(flag: &str, items: &[String], what: &str) -> anyhow::Result<Vec<f64>> {
    let mut values = Vec::with_capacity(items.len());
    for (i, s) in items.iter().enumerate() {
        let v: f64 = s
            .trim()
            .parse()
            .with_context(|| format!("{flag} entry {i} ({s:?}) is not a number"))?;
        if !v.is_finite() {
            bail!("{flag} entry {i} is {v}: {what} must be finite");
        }
        values.push(v);
    }
    Ok(values)
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output has gone (`setik check | head`): nothing is wrong here.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("setik: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Whether `e` is, or was caused by, a write to a pipe nobody reads any more.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
