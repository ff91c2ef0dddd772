//! `wingman-sitl <fleet.toml> [--speedup X]`: runs a simulated MAVLink fleet until Ctrl-C and
//! prints one line per vehicle with its bound address, e.g. `sys 1 udp 127.0.0.1:40123`.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use wingman_sitl::FleetConfig;

#[derive(Debug, Parser)]
#[command(name = "wingman-sitl", about = "A MAVLink 2 fake autopilot fleet")]
struct Args {
    /// Fleet description (TOML), e.g. configs/fleet_paper_exp1.toml.
    config: PathBuf,
    /// Override the config's speedup (simulated seconds per wall second).
    #[arg(long)]
    speedup: Option<f64>,
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let mut cfg = match FleetConfig::from_file(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("wingman-sitl: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(s) = args.speedup {
        cfg.speedup = s;
    }
    let fleet = match wingman_sitl::spawn(cfg).await {
        Ok(f) => f,
        Err(e) => {
            eprintln!("wingman-sitl: {e}");
            return ExitCode::from(1);
        }
    };
    {
        let mut out = std::io::stdout().lock();
        for (sys_id, transport, addr) in fleet.endpoints_with_transport() {
            let _ = writeln!(out, "sys {sys_id} {transport} {addr}");
        }
        let _ = out.flush();
    }
    if let Err(e) = tokio::signal::ctrl_c().await {
        eprintln!("wingman-sitl: cannot wait for Ctrl-C: {e}");
    }
    fleet.shutdown().await;
    ExitCode::SUCCESS
}
