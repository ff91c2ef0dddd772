//! The `wingman` command line: `plan` (offline, against the model), `bench`, `fit` (aircraft
//! parameters from a recorded flight), and (with the companion) `run` and `demo`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use wingman::config::PlanConfig;
use wingman::progress::{Progress, ProgressLine};
use wingman::{plan, table};

#[derive(Parser)]
#[command(
    name = "wingman",
    version,
    about = "DE receding-horizon formation reconfiguration for MAVLink UAV fleets"
)]
struct Cli {
    /// Log more on stderr: -v info, -vv debug (default: warnings only; RUST_LOG overrides).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the reconfiguration offline against the model and print one row per horizon.
    Plan {
        /// Plan config (TOML), e.g. configs/paper_exp1.toml.
        config: PathBuf,
        /// Write the whole run (states, controls, fitness per generation) as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the paper's figures as SVG into this directory.
        #[arg(long)]
        plots: Option<PathBuf>,
        /// Override the solver seed.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Fly a mission over MAVLink: the companion-computer loop.
    Run {
        /// Mission config (TOML), e.g. configs/mission_ardupilot_sitl.toml.
        mission: PathBuf,
        /// Write flight.tlog (every frame sent and received), run.json and the figures here.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Log format on stderr.
        #[arg(long, value_enum, default_value_t = LogFormat::Text)]
        log_format: LogFormat,
    },
    /// Start the bundled fake autopilot fleet on loopback and fly the paper's experiment through
    /// it over real UDP; the record and figures go to out/demo/.
    #[cfg(feature = "demo")]
    Demo {
        /// exp1 (default) or exp2.
        #[arg(long, default_value = "exp1")]
        scenario: String,
        /// Fleet config for wingman-sitl (instead of a scenario).
        #[arg(long, requires = "mission")]
        fleet: Option<PathBuf>,
        /// Mission config (instead of a scenario).
        #[arg(long, requires = "fleet")]
        mission: Option<PathBuf>,
        /// With --real-time: simulated time runs this many times faster than the wall clock.
        #[arg(long)]
        speedup: Option<f64>,
        /// Fly on the wall clock (at --speedup) instead of in lock-step on simulated time.
        #[arg(long)]
        real_time: bool,
        /// Where to write the record.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        /// Log format on stderr.
        #[arg(long, value_enum, default_value_t = LogFormat::Text)]
        log_format: LogFormat,
    },
    /// Estimate the lagged aircraft model's parameters from a recorded flight (.tlog) and print
    /// them as an `[aircraft]` config fragment.
    Fit {
        /// The flight: a .tlog (`wingman run --record`, MAVProxy, QGroundControl).
        tlog: PathBuf,
        /// The vehicle's system id (default: the only vehicle in the log).
        #[arg(long)]
        sys_id: Option<u8>,
        /// Weight, N: not identifiable from the flight; thrust and drag scale with it.
        #[arg(long, default_value_t = 20.0)]
        weight_n: f64,
    },
    /// Time one horizon's solve: the table of N x p x threads (each row in a child process,
    /// for its peak memory), or with --one the config as it is.
    Bench {
        /// Plan config to take the problem from (its own fleet is the N = 5 row; larger N are
        /// line abreast to V with its solver).
        #[arg(default_value = "configs/paper_exp1.toml")]
        config: PathBuf,
        /// Timed solves per row, at most (a row also stops after --budget-s, 3 solves at least).
        #[arg(long, default_value_t = 30)]
        runs: usize,
        /// Seconds of solving per row before it stops early.
        #[arg(long, default_value_t = 5.0)]
        budget_s: f64,
        /// Fleet sizes.
        #[arg(long, value_delimiter = ',', default_value = "5,10,20,50,100")]
        n: Vec<usize>,
        /// Prediction lengths.
        #[arg(long, value_delimiter = ',', default_value = "1,3")]
        p: Vec<usize>,
        /// Thread counts.
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        threads: Vec<usize>,
        /// Population NP of every row (default: the config's).
        #[arg(long)]
        population: Option<usize>,
        /// Generations NC of every row (default: the config's).
        #[arg(long)]
        generations: Option<usize>,
        /// Print the rows as JSON instead of the text table.
        #[arg(long)]
        json: bool,
        /// Only the config as it is (its solver.threads), one line, in this process.
        #[arg(long, conflicts_with = "json")]
        one: bool,
        /// Measure one row `N,P,THREADS` in this process and print it as JSON (what each
        /// child process of the table runs).
        #[arg(long, hide = true, value_delimiter = ',', num_args = 1)]
        row: Option<Vec<usize>>,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum LogFormat {
    Text,
    Json,
}

/// `tracing` to stderr: warnings, `-v` info, `-vv` debug; `RUST_LOG` overrides.
fn init_logging(format: LogFormat, verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}

/// Exit status of a Ctrl-C during the hand-back (128 + SIGINT, as shells report it).
const EXIT_SECOND_INTERRUPT: i32 = 130;

/// Resolves on the first Ctrl-C (SIGINT) or SIGTERM: the run stops and hands the vehicles back.
/// A Ctrl-C after that (or during the hand-back that ends a run on its own, when nobody waits
/// for the stop any more) ends the process at once. Must be called inside the runtime.
fn stop_signal() -> impl std::future::Future<Output = ()> {
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        let ctrl_c = tokio::signal::ctrl_c();
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = ctrl_c => {},
                    _ = term.recv() => {},
                }
            }
            Err(_) => {
                let _ = ctrl_c.await;
            }
        }
        // Nobody waits: the run is already handing back.
        if tx.send(()).is_ok() && tokio::signal::ctrl_c().await.is_err() {
            return;
        }
        eprintln!(
            "interrupted during the hand-back: exiting now, before it finished (vehicles may still be in guided mode)"
        );
        std::process::exit(EXIT_SECOND_INTERRUPT);
    });
    async move {
        let _ = rx.await;
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Plan {
            config,
            json,
            plots,
            seed,
        } => cmd_plan(&config, json, plots, seed),
        Command::Bench {
            config,
            runs,
            budget_s,
            n,
            p,
            threads,
            population,
            generations,
            json,
            one,
            row,
        } => cmd_bench(
            &config,
            BenchArgs {
                runs,
                budget_s,
                n,
                p,
                threads,
                population,
                generations,
                json,
                one,
                row,
            },
        ),
        Command::Fit {
            tlog,
            sys_id,
            weight_n,
        } => cmd_fit(&tlog, sys_id, weight_n),
        Command::Run {
            mission,
            record,
            log_format,
        } => {
            init_logging(log_format, cli.verbose);
            runtime().and_then(|rt| rt.block_on(cmd_run(&mission, record)))
        }
        #[cfg(feature = "demo")]
        Command::Demo {
            scenario,
            fleet,
            mission,
            speedup,
            real_time,
            out,
            log_format,
        } => {
            init_logging(log_format, cli.verbose);
            let rt = if real_time {
                runtime()
            } else {
                wingman_common::lockstep_runtime().map_err(Into::into)
            };
            let demo = cmd_demo(&scenario, fleet, mission, speedup, !real_time, out);
            rt.and_then(|rt| rt.block_on(demo))
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

type AnyResult<T> = Result<T, Box<dyn std::error::Error>>;

fn cmd_plan(
    config: &std::path::Path,
    json: Option<PathBuf>,
    plots: Option<PathBuf>,
    seed: Option<u64>,
) -> AnyResult<ExitCode> {
    let mut cfg = PlanConfig::load(config)?;
    if let Some(seed) = seed {
        cfg.solver.seed = seed;
    }
    println!("{}", table::TABLE_HEADER);
    let total = cfg.tolerance.max_horizons;
    let mut line = ProgressLine::default();
    let record = plan::run(&cfg, &mut |h| {
        line.clear();
        println!("{}", table::table_row(h));
        line.show(&Progress::Flown {
            k: h.k,
            max: total,
            verdict: h.verdict.word(),
        });
    })?;
    line.clear();
    println!("{}", record.verdict);
    if let Some(path) = json {
        std::fs::write(&path, serde_json::to_string_pretty(&record)?)?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(dir) = plots {
        for p in wingman::plot::write_figures(&record, &dir)? {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(ExitCode::from(record.outcome.exit_code()))
}

struct BenchArgs {
    runs: usize,
    budget_s: f64,
    n: Vec<usize>,
    p: Vec<usize>,
    threads: Vec<usize>,
    population: Option<usize>,
    generations: Option<usize>,
    json: bool,
    one: bool,
    row: Option<Vec<usize>>,
}

fn cmd_bench(config: &std::path::Path, a: BenchArgs) -> AnyResult<ExitCode> {
    let cfg = PlanConfig::load(config)?;
    if a.one {
        let b = wingman::bench::one_horizon(&cfg, a.runs.max(1))?;
        println!("{b}");
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(r) = a.row {
        let [n, p, t] = r[..] else {
            return Err(format!("--row takes N,P,THREADS, not {r:?}").into());
        };
        let spec = wingman::bench::RowSpec {
            n,
            p,
            threads: t,
            population: a.population,
            generations: a.generations,
        };
        let row = wingman::bench::row(&cfg, spec, a.runs, a.budget_s)?;
        println!("{}", serde_json::to_string(&row)?);
        return Ok(ExitCode::SUCCESS);
    }
    for (name, v) in [("--n", &a.n), ("--p", &a.p), ("--threads", &a.threads)] {
        if v.contains(&0) {
            return Err(format!("{name}: every value must be >= 1, got {v:?}").into());
        }
    }
    let exe = std::env::current_exe()?;
    let mut rows = Vec::new();
    for &n in &a.n {
        for &p in &a.p {
            for &t in &a.threads {
                let mut child = std::process::Command::new(&exe);
                child.arg("bench").arg(config);
                if let Some(np) = a.population {
                    child.args(["--population", &np.to_string()]);
                }
                if let Some(nc) = a.generations {
                    child.args(["--generations", &nc.to_string()]);
                }
                let out = child
                    .args(["--runs", &a.runs.to_string()])
                    .args(["--budget-s", &a.budget_s.to_string()])
                    .args(["--row", &format!("{n},{p},{t}")])
                    .output()?;
                if !out.status.success() {
                    return Err(format!(
                        "bench row n = {n}, p = {p}, threads = {t} failed: {}",
                        String::from_utf8_lossy(&out.stderr).trim()
                    )
                    .into());
                }
                let row: wingman::bench::Row = serde_json::from_slice(&out.stdout)?;
                if !a.json {
                    eprintln!(
                        "n = {n}, p = {p}, threads = {t}: median {:.3} ms",
                        row.median_ms
                    );
                }
                rows.push(row);
            }
        }
    }
    if a.json {
        let doc = serde_json::json!({
            "cpu": wingman::bench::cpu_model(),
            "isa": wingman::cost::Isa::detect().name(),
            "config": config.display().to_string(),
            "spread": "min_ms / max_ms over the runs",
            "rows": rows,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "CPU: {}; cost build: {}; spread = min/max over the runs",
            wingman::bench::cpu_model(),
            wingman::cost::Isa::detect().name()
        );
        print!("{}", wingman::bench::table(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_fit(tlog: &std::path::Path, sys_id: Option<u8>, weight_n: f64) -> AnyResult<ExitCode> {
    let options = wingman::fit::FitOptions {
        sys_id,
        weight_n,
        ..Default::default()
    };
    let fit = wingman::fit::fit_file(tlog, options)?;
    print!("{}", fit.fragment());
    Ok(ExitCode::SUCCESS)
}

fn runtime() -> AnyResult<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

/// The table on stdout and the progress line on stderr, shared by `run` and `demo` (solve
/// times shown if `timing`): the line is cleared before each row.
struct Screen {
    line: std::sync::Arc<std::sync::Mutex<ProgressLine>>,
}

impl Screen {
    fn new() -> Self {
        println!("{}", table::TABLE_HEADER);
        Self {
            line: Default::default(),
        }
    }

    fn rows(&self, timing: bool) -> wingman::companion::HorizonCallback {
        let line = std::sync::Arc::clone(&self.line);
        Box::new(move |h| {
            let mut l = line.lock().unwrap_or_else(|p| p.into_inner());
            l.clear();
            println!("{}", table::row(h, timing));
        })
    }

    fn progress(&self) -> wingman::progress::ProgressCallback {
        let line = std::sync::Arc::clone(&self.line);
        Box::new(move |p| line.lock().unwrap_or_else(|p| p.into_inner()).show(p))
    }

    fn done(&self) {
        self.line.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }
}

async fn cmd_run(mission: &std::path::Path, record: Option<PathBuf>) -> AnyResult<ExitCode> {
    let cfg = wingman::mission::MissionConfig::load(mission)?;
    let screen = Screen::new();
    let opts = wingman::companion::RunOptions {
        record_dir: record.clone(),
        on_horizon: Some(screen.rows(true)),
        on_progress: Some(screen.progress()),
        keep_in_memory: false,
    };
    let r = wingman::companion::run(cfg, opts, stop_signal()).await;
    screen.done();
    let r = r?;
    println!("{}", r.verdict);
    if let Some(dir) = record {
        eprintln!("record written to {}", dir.display());
    }
    // A stop request is a clean hand-back: exit 0 whatever the verdict so far.
    Ok(if r.stopped {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(r.outcome.exit_code())
    })
}

#[cfg(feature = "demo")]
async fn cmd_demo(
    scenario: &str,
    fleet: Option<PathBuf>,
    mission: Option<PathBuf>,
    speedup: Option<f64>,
    lockstep: bool,
    out: PathBuf,
) -> AnyResult<ExitCode> {
    // The shipped configs: ./configs when run from the checkout, else the source tree's.
    let configs = if std::path::Path::new("configs/mission_paper_exp1.toml").is_file() {
        PathBuf::from("configs")
    } else {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs")
    };
    let mut setup = match (fleet, mission) {
        (Some(fleet), Some(mission)) => wingman::demo::DemoSetup {
            fleet,
            mission,
            speedup: None,
            lockstep,
        },
        _ => wingman::demo::DemoSetup::scenario(scenario, &configs)?,
    };
    setup.speedup = speedup;
    setup.lockstep = lockstep;
    let screen = Screen::new();
    let o = wingman::demo::run(
        &setup,
        Some(out.clone()),
        Some(screen.rows(!lockstep)),
        Some(screen.progress()),
        stop_signal(),
    )
    .await;
    screen.done();
    let o = o?;
    println!("{}", o.record.verdict);
    println!(
        "ground truth from the simulator: largest slot error {:.2} m, smallest pair distance {:.2} m (Dsafe {} m)",
        o.true_max_slot_error_m, o.true_min_pair_m, o.record.d_safe_m
    );
    eprintln!(
        "record (flight.tlog, run.json, figures) written to {}",
        out.display()
    );
    Ok(ExitCode::from(o.record.outcome.exit_code()))
}
