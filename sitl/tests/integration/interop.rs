//! Interoperability with pymavlink, the reference MAVLink implementation: start the real
//! `wingman-sitl` binary on a paper config (ephemeral ports), then let `tests/py/check_fleet.py`
//! read HEARTBEAT and GLOBAL_POSITION_INT of every vehicle and check them against the configured
//! initial state; and let `tests/py/check_modes.py` name and switch the modes of the
//! `ardupilot-plane` fleet. If pymavlink is missing these tests FAIL (never pass by skipping).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

use wingman_sitl::FleetConfig;

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn require_pymavlink() {
    let ok = Command::new("python3")
        .args(["-c", "import pymavlink"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        ok,
        "pymavlink is not installed for python3: run `pip install -r tests/requirements.txt` (from the repository root)"
    );
}

/// Starts the binary on `configs/<file>` at `speedup`; returns it and each vehicle's UDP port.
fn launch(file: &str, speedup: &str) -> (FleetConfig, KillOnDrop, Vec<u16>) {
    let path = root().join("../configs").join(file);
    let cfg = FleetConfig::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
    let child = Command::new(env!("CARGO_BIN_EXE_wingman-sitl"))
        .arg(&path)
        .args(["--speedup", speedup])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start wingman-sitl: {e}"));
    let mut child = KillOnDrop(child);
    let stdout = child.0.stdout.take().unwrap_or_else(|| panic!("no stdout"));
    let mut lines = BufReader::new(stdout).lines();
    let mut ports = Vec::new();
    for v in &cfg.vehicles {
        let line = match lines.next() {
            Some(Ok(l)) => l,
            other => panic!(
                "wingman-sitl printed no address line for sys {}: {other:?}",
                v.sys_id
            ),
        };
        // "sys 1 udp 127.0.0.1:40123"
        let parts: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(parts.len(), 4, "bad line {line:?}");
        assert_eq!(parts[1], v.sys_id.to_string(), "{line}");
        assert_eq!(parts[2], "udp", "{line}");
        let addr: std::net::SocketAddr = parts[3].parse().unwrap_or_else(|e| panic!("{line}: {e}"));
        assert!(addr.ip().is_loopback() && addr.port() != 0, "{line}");
        ports.push(addr.port());
    }
    (cfg, child, ports)
}

fn check_config(file: &str) {
    let (cfg, _child, ports) = launch(file, "5");
    let mut specs = Vec::new();
    for (v, port) in cfg.vehicles.iter().zip(ports) {
        let [speed, psi, x, y] = v.state;
        specs.push(format!("{}:{port}:{speed}:{psi}:{x}:{y}", v.sys_id));
    }
    let out = Command::new("python3")
        .arg(root().join("tests/py/check_fleet.py"))
        .arg(cfg.origin.lat_deg.to_string())
        .arg(cfg.origin.lon_deg.to_string())
        .args(&specs)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "check_fleet.py failed for {file}:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("all vehicles ok"), "{stdout}");
}

#[test]
fn pymavlink_reads_the_paper_fleets() {
    require_pymavlink();
    check_config("fleet_paper_exp1.toml");
    check_config("fleet_paper_exp2.toml");
}

/// pymavlink (what MAVProxy uses) names the `ardupilot-plane` fleet's modes as ArduPlane's and
/// switches them with its own `set_mode("GUIDED")` etc.
#[test]
fn pymavlink_names_the_arduplane_modes() {
    require_pymavlink();
    // Fast: only heartbeats (1 Hz simulated) and mode changes are looked at.
    let (cfg, _child, ports) = launch("fleet_ardupilot_plane.toml", "20");
    let specs: Vec<String> = cfg
        .vehicles
        .iter()
        .zip(ports)
        .map(|(v, port)| format!("{}:{port}", v.sys_id))
        .collect();
    let out = Command::new("python3")
        .arg(root().join("tests/py/check_modes.py"))
        .args(&specs)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "check_modes.py failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("all vehicles ok"), "{stdout}");
}
