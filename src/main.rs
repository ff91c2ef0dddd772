//! The `wingman` command line: `plan` (offline, against the model), `bench`, and (with the
//! companion) `run` and `demo`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use wingman::config::PlanConfig;
use wingman::plan;

#[derive(Parser)]
#[command(
    name = "wingman",
    version,
    about = "DE receding-horizon formation reconfiguration for MAVLink UAV fleets"
)]
struct Cli {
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
    /// Time one horizon's solve (experiment 1, paper parameters) and print the median.
    Bench {
        /// Plan config to take the problem from.
        #[arg(default_value = "configs/paper_exp1.toml")]
        config: PathBuf,
        /// Number of timed solves.
        #[arg(long, default_value_t = 30)]
        runs: usize,
    },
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
        Command::Bench { config, runs } => cmd_bench(&config, runs),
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
    println!("{}", plan::TABLE_HEADER);
    let total = cfg.tolerance.max_horizons;
    let record = plan::run(&cfg, &mut |h| {
        println!("{}", plan::table_row(h));
        eprintln!(
            "[plan] horizon {}/{} done ({:.1} ms)",
            h.k + 1,
            total,
            h.solve_ms
        );
    })?;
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
    Ok(if record.reached {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn cmd_bench(config: &std::path::Path, runs: usize) -> AnyResult<ExitCode> {
    let cfg = PlanConfig::load(config)?;
    let b = wingman::bench::one_horizon(&cfg, runs.max(1))?;
    println!("{b}");
    Ok(ExitCode::SUCCESS)
}
