//! The ArduPlane SITL tier: wingman flies real ArduPlane SITL planes in formation. It runs only
//! when `ARDUPILOT_DIR` names an ArduPilot checkout with ArduPlane SITL built
//! (`build/sitl/bin/arduplane`); otherwise its tests are reported as ignored. ArduPilot itself is
//! not part of this project: build it as ArduPilot's documentation describes.
//!
//! Each plane is started with its SERIAL0 and SERIAL1 as TCP clients of this test's own
//! loopback listeners (`--serialN tcpclient:127.0.0.1:PORT`, ports from 127.0.0.1:0), so no
//! MAVLink port is fixed and none listens beyond loopback; the test checks that the plane's
//! other sockets (RC input) are on loopback too and refuses to fly a build that listens on all
//! addresses. A relay hands each connection to its client: `tests/py/arduplane_takeoff.py`
//! takes the planes off to GUIDED on SERIAL0, then `wingman run` flies
//! `configs/mission_ardupilot_5.toml` on SERIAL1, with a V to echelon change through its change
//! file, and `tests/py/formation_metrics.py` judges the flight from the planes' own
//! GLOBAL_POSITION_INT in the tlog.
//!
//! Environment: `ARDUPILOT_DIR` (required), `ARDUPLANE_SPEEDUP` (default 1), `ARDUPLANE_OUT`
//! (keep the record there instead of a temporary directory), `ARDUPLANE_LOSE=SYS@S` (the
//! relay of plane SYS's SERIAL1 stops carrying bytes either way S mission seconds after the
//! companion starts: a lost link; the flight is then judged on Dsafe between every two planes
//! before and after the loss, the lost plane's own track, which the relay records as
//! `lost.tlog`, included), `ARDUPLANE_LATENCY_MS=N` (every plane's SERIAL1 relay delays what
//! it carries by N ms each way: a link with latency, which the companion measures with
//! TIMESYNC; the flight is judged as without it), `ARDUPLANE_LOITER_S=S` (default 0: the
//! planes loiter S seconds more before the companion starts, so that it finds them at another
//! point of their loiter circles, on other headings).

mod common;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// ArduPilot SITL's default home (CMAC), heading North.
const HOME: (f64, f64, f64) = (-35.363261, 149.165230, 584.0);
/// Planes start in a line East-West this far apart, m.
const SPACING_M: f64 = 120.0;
/// SITL instance numbers start here, away from the rig's 0..9.
const FIRST_INSTANCE: usize = 40;

/// Kills the SITL processes however the test ends.
struct Planes(Vec<Child>);

impl Drop for Planes {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name}={v} is not a number"))
        })
        .unwrap_or(default)
}

fn listener() -> TcpListener {
    TcpListener::bind("127.0.0.1:0").expect("bind a loopback listener")
}

fn accept_within(l: &TcpListener, secs: u64, what: &str) -> TcpStream {
    l.set_nonblocking(true).expect("nonblocking");
    let t0 = Instant::now();
    loop {
        match l.accept() {
            Ok((s, _)) => {
                s.set_nonblocking(false).expect("blocking");
                return s;
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                assert!(
                    t0.elapsed() < Duration::from_secs(secs),
                    "{what} did not connect within {secs} s"
                );
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("accept for {what}: {e}"),
        }
    }
}

/// A lost link on one relay: from `at` on it carries nothing either way, and `record` gets every
/// frame ArduPilot sends, lost or not, as a tlog.
struct Cut {
    at: std::sync::Arc<std::sync::OnceLock<Instant>>,
    record: PathBuf,
}

/// The length of the MAVLink frame (v1 or v2) that starts `buf`, or None if `buf` does not
/// start with a start byte or holds too little to tell.
fn frame_len(buf: &[u8]) -> Option<usize> {
    match (buf.first(), buf.get(1), buf.get(2)) {
        (Some(0xFD), Some(&len), Some(&flags)) => {
            Some(12 + len as usize + if flags & 1 == 1 { 13 } else { 0 })
        }
        (Some(0xFE), Some(&len), _) => Some(8 + len as usize),
        _ => None,
    }
}

/// Complete MAVLink frames at the front of `buf` (bytes before a start byte are dropped),
/// taken out of it.
fn frames(buf: &mut Vec<u8>) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    loop {
        let Some(start) = buf.iter().position(|&b| b == 0xFD || b == 0xFE) else {
            buf.clear();
            return out;
        };
        buf.drain(..start);
        match frame_len(buf) {
            Some(need) if buf.len() >= need => out.push(buf.drain(..need).collect()),
            _ => return out,
        }
    }
}

/// A tlog record: microseconds since the Unix epoch (big-endian), then the frame.
fn tlog_record(frame: &[u8]) -> Vec<u8> {
    let us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    let mut r = us.to_be_bytes().to_vec();
    r.extend_from_slice(frame);
    r
}

/// One direction of a relay: writes what it is given at once, or through a delay line (its
/// own thread writes each chunk `delay` after it was given, in order).
enum Out {
    Now(TcpStream),
    Later(std::sync::mpsc::Sender<(Instant, Vec<u8>)>, Duration),
}

impl Out {
    fn new(mut to: TcpStream, delay: Duration) -> Self {
        if delay.is_zero() {
            return Self::Now(to);
        }
        let (tx, rx) = std::sync::mpsc::channel::<(Instant, Vec<u8>)>();
        std::thread::spawn(move || {
            for (due, bytes) in rx {
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                if to.write_all(&bytes).is_err() {
                    break;
                }
            }
            let _ = to.shutdown(std::net::Shutdown::Both);
        });
        Self::Later(tx, delay)
    }

    /// False once the far side is gone.
    fn write(&mut self, bytes: &[u8]) -> bool {
        match self {
            Self::Now(to) => to.write_all(bytes).is_ok(),
            Self::Later(tx, delay) => tx.send((Instant::now() + *delay, bytes.to_vec())).is_ok(),
        }
    }

    /// Closes the far side once everything given has been written.
    fn close(self) {
        if let Self::Now(to) = self {
            let _ = to.shutdown(std::net::Shutdown::Both);
        }
    }
}

/// Copy bytes between ArduPilot's connection and the first client of `front`, both ways, on
/// two threads; ends when either side closes. Until the client comes, what ArduPilot sends is
/// read and dropped, so the client starts with current telemetry, not a buffer of old frames.
fn relay(ap: TcpStream, front: TcpListener) {
    relay_cut(ap, front, None, Duration::ZERO);
}

/// [`relay`], with a lost link from `cut.at` on when there is a `cut`, and `delay` added each
/// way.
fn relay_cut(mut ap: TcpStream, front: TcpListener, cut: Option<Cut>, delay: Duration) {
    std::thread::spawn(move || {
        let _ = front.set_nonblocking(true);
        let _ = ap.set_read_timeout(Some(Duration::from_millis(50)));
        let mut scratch = [0u8; 4096];
        let client = loop {
            match front.accept() {
                Ok((c, _)) => break c,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if let Ok(0) = ap.read(&mut scratch) {
                        return; // ArduPilot closed
                    }
                }
                Err(_) => return,
            }
        };
        let _ = client.set_nonblocking(false);
        let _ = ap.set_read_timeout(None);
        let lost = |cut: &Option<Cut>| {
            cut.as_ref()
                .and_then(|c| c.at.get().copied())
                .is_some_and(|at| Instant::now() >= at)
        };
        let (a2, c2) = match (ap.try_clone(), client.try_clone()) {
            (Ok(a), Ok(c)) => (a, c),
            _ => return,
        };
        let mut record = cut
            .as_ref()
            .and_then(|c| std::fs::File::create(&c.record).ok());
        let cut = std::sync::Arc::new(cut);
        let up_cut = cut.clone();
        // ArduPilot to the client, recorded when cut.
        let (mut from, mut to) = (ap, Out::new(client, delay));
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            let mut pending = Vec::new();
            while let Ok(n) = from.read(&mut buf) {
                if n == 0 {
                    break;
                }
                if let Some(f) = record.as_mut() {
                    pending.extend_from_slice(&buf[..n]);
                    for frame in frames(&mut pending) {
                        let _ = f.write_all(&tlog_record(&frame));
                    }
                }
                if !lost(&cut) && !to.write(&buf[..n]) {
                    break;
                }
            }
            to.close();
        });
        // The client to ArduPilot.
        let (mut from, mut to) = (c2, Out::new(a2, delay));
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = from.read(&mut buf) {
                if n == 0 {
                    break;
                }
                if !lost(&up_cut) && !to.write(&buf[..n]) {
                    break;
                }
            }
            to.close();
        });
    });
}

/// Local sockets of `pid` bound to all addresses (from /proc: inode -> /proc/net/{tcp,udp}).
fn wildcard_sockets(pid: u32) -> Vec<String> {
    let mut inodes = Vec::new();
    if let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) {
        for fd in fds.flatten() {
            if let Ok(link) = std::fs::read_link(fd.path()) {
                let l = link.to_string_lossy().to_string();
                if let Some(i) = l.strip_prefix("socket:[").and_then(|r| r.strip_suffix(']')) {
                    inodes.push(i.to_string());
                }
            }
        }
    }
    let mut found = Vec::new();
    for table in ["tcp", "udp"] {
        let text = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")).unwrap_or_default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() > 9 && inodes.iter().any(|i| i == f[9]) && f[1].starts_with("00000000:") {
                let port = u16::from_str_radix(&f[1][9..], 16).unwrap_or(0);
                found.push(format!("{table} 0.0.0.0:{port}"));
            }
        }
    }
    found
}

/// Start plane `i` with both serial ports connecting to this test; returns it and the relay
/// ports for SERIAL0 (ground station) and SERIAL1 (companion).
fn start_plane(
    ap: &Path,
    run: &Path,
    i: usize,
    n: usize,
    speedup: f64,
    cut: Option<Cut>,
    delay: Duration,
) -> (Child, u16, u16) {
    let (s0, s1) = (listener(), listener());
    let (p0, p1) = (
        s0.local_addr().expect("addr").port(),
        s1.local_addr().expect("addr").port(),
    );
    let dir = run.join(format!("i{i}"));
    std::fs::create_dir_all(&dir).expect("run dir");
    // A line East-West centred on home, every plane heading North.
    let east = (i as f64 - (n as f64 - 1.0) / 2.0) * SPACING_M;
    let lon = HOME.1 + (east / (6_378_137.0 * HOME.0.to_radians().cos())).to_degrees();
    let log = std::fs::File::create(dir.join("arduplane.log")).expect("log");
    let child = Command::new(ap.join("build/sitl/bin/arduplane"))
        .current_dir(&dir)
        .args(["-w", "--model", "plane", "--speedup", &speedup.to_string()])
        .args(["-I", &(FIRST_INSTANCE + i).to_string()])
        .args(["--sysid", &(i + 1).to_string()])
        .arg("--defaults")
        .arg(ap.join("Tools/autotest/models/plane.parm"))
        .args(["--home", &format!("{},{lon:.7},{},0", HOME.0, HOME.2)])
        .args(["--serial0", &format!("tcpclient:127.0.0.1:{p0}")])
        .args(["--serial1", &format!("tcpclient:127.0.0.1:{p1}")])
        .args(["--serial2", "none"])
        .stdout(log.try_clone().expect("log"))
        .stderr(log)
        .spawn()
        .expect("start arduplane");
    let a0 = accept_within(&s0, 60, "SERIAL0");
    let a1 = accept_within(&s1, 60, "SERIAL1");
    let (f0, f1) = (listener(), listener());
    let ports = (
        f0.local_addr().expect("addr").port(),
        f1.local_addr().expect("addr").port(),
    );
    relay(a0, f0);
    relay_cut(a1, f1, cut, delay);
    (child, ports.0, ports.1)
}

/// Each vehicle's slot, by system id.
fn slots_by_sys(cfg: &wingman::mission::MissionConfig) -> Vec<(u8, [f64; 4])> {
    cfg.vehicles
        .iter()
        .map(|v| v.sys_id)
        .zip(cfg.slots().expect("slots"))
        .collect()
}

/// Metrics of the flight in `tlog` over [from, to] s, the wingmen in any order of the slots
/// (the mission assigns them itself); the whole series is in the result.
fn metrics(
    tlog: &Path,
    leader: u8,
    slots: &[(u8, [f64; 4])],
    from: f64,
    to: f64,
) -> serde_json::Value {
    let json = tlog.with_extension(format!("{from}-{to}.json"));
    let mut cmd = Command::new("python3");
    cmd.arg(common::root().join("tests/py/formation_metrics.py"))
        .arg(tlog)
        .args(["--leader", &leader.to_string(), "--any-assignment"])
        .args(["--from-s", &from.to_string(), "--to-s", &to.to_string()])
        .arg("--json")
        .arg(&json);
    for (s, slot) in slots {
        cmd.args(["--slot", &format!("{s}:{}:{}", slot[2], slot[3])]);
    }
    let out = cmd.output().expect("run formation_metrics.py");
    assert!(
        out.status.success(),
        "formation_metrics.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&json).expect("metrics JSON written");
    serde_json::from_str(&text).expect("metrics JSON")
}

#[test]
#[cfg_attr(
    not(arduplane_sitl),
    ignore = "set ARDUPILOT_DIR to an ArduPilot checkout with ArduPlane SITL built"
)]
fn five_arduplanes_form_a_v_hold_it_through_a_turn_and_change_to_an_echelon() {
    common::require_pymavlink();
    let ap = PathBuf::from(std::env::var("ARDUPILOT_DIR").expect("ARDUPILOT_DIR"));
    assert!(
        ap.join("build/sitl/bin/arduplane").is_file(),
        "no ArduPlane SITL binary at {}/build/sitl/bin/arduplane: build it first",
        ap.display()
    );
    let speedup = env_f64("ARDUPLANE_SPEEDUP", 1.0);
    let latency_ms = env_f64("ARDUPLANE_LATENCY_MS", 0.0);
    assert!(
        (0.0..=10_000.0).contains(&latency_ms),
        "ARDUPLANE_LATENCY_MS={latency_ms}: expected 0 to 10000 ms"
    );
    let latency = Duration::from_secs_f64(latency_ms / 1000.0);
    let loiter_s = env_f64("ARDUPLANE_LOITER_S", 0.0);
    assert!(
        (0.0..=600.0).contains(&loiter_s),
        "ARDUPLANE_LOITER_S={loiter_s}: expected 0 to 600 s"
    );
    let out = std::env::var_os("ARDUPLANE_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::env::temp_dir().join(format!("wingman-arduplane-{}", std::process::id()))
        });
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).expect("out dir");
    let n = 5;
    // ARDUPLANE_LOSE=SYS@S: that plane's SERIAL1 link is lost S mission seconds in.
    let lose: Option<(u8, f64)> = std::env::var("ARDUPLANE_LOSE").ok().map(|v| {
        let (sys, at) = v
            .split_once('@')
            .unwrap_or_else(|| panic!("ARDUPLANE_LOSE={v}: expected SYS@S"));
        (
            sys.parse()
                .unwrap_or_else(|_| panic!("ARDUPLANE_LOSE={v}: SYS")),
            at.parse()
                .unwrap_or_else(|_| panic!("ARDUPLANE_LOSE={v}: S")),
        )
    });
    let cut_at = std::sync::Arc::new(std::sync::OnceLock::new());
    let lost_tlog = out.join("lost.tlog");
    let mut planes = Planes(Vec::new());
    let mut ports = Vec::new();
    for i in 0..n {
        let cut = lose
            .filter(|&(sys, _)| usize::from(sys) == i + 1)
            .map(|_| Cut {
                at: cut_at.clone(),
                record: lost_tlog.clone(),
            });
        let (child, p0, p1) = start_plane(&ap, &out, i, n, speedup, cut, latency);
        let wild = wildcard_sockets(child.id());
        planes.0.push(child);
        assert!(
            wild.is_empty(),
            "ArduPlane SITL instance {i} listens beyond loopback ({wild:?}); build it to bind \
             127.0.0.1 only (README, ArduPlane SITL tier)"
        );
        ports.push((p0, p1));
    }
    // Take off on SERIAL0.
    let mut takeoff = Command::new("python3");
    takeoff.arg(common::root().join("tests/py/arduplane_takeoff.py"));
    for (i, (p0, _)) in ports.iter().enumerate() {
        takeoff.args(["--plane", &format!("{}=tcp:127.0.0.1:{p0}", i + 1)]);
    }
    let st = takeoff
        .args(["--timeout", &(300.0 / speedup).to_string()])
        .status()
        .expect("run arduplane_takeoff.py");
    assert!(st.success(), "take-off failed: {st}");
    // Again now that every plane is up: some sockets (RC input) open only after boot.
    for (i, child) in planes.0.iter().enumerate() {
        let wild = wildcard_sockets(child.id());
        assert!(
            wild.is_empty(),
            "ArduPlane SITL instance {i} listens beyond loopback ({wild:?}); build it to bind \
             127.0.0.1 only (README, ArduPlane SITL tier)"
        );
    }

    // The shipped mission, pointed at SERIAL1 of each plane, with a change file.
    let text = std::fs::read_to_string(common::root().join("configs/mission_ardupilot_5.toml"))
        .expect("mission");
    let mut mission: toml::Table = toml::from_str(&text).expect("mission TOML");
    let change = out.join("formation.toml");
    mission["mission"]
        .as_table_mut()
        .expect("[mission]")
        .insert("time_scale".into(), toml::Value::Float(speedup));
    let formation = mission["formation"].as_table_mut().expect("[formation]");
    formation.insert(
        "change_file".into(),
        toml::Value::String(change.display().to_string()),
    );
    for (v, (_, p1)) in mission["vehicle"]
        .as_array_mut()
        .expect("[[vehicle]]")
        .iter_mut()
        .zip(&ports)
    {
        v.as_table_mut().expect("vehicle").insert(
            "connection".into(),
            toml::Value::String(format!("tcpout:127.0.0.1:{p1}")),
        );
    }
    let mission_path = out.join("mission.toml");
    std::fs::write(&mission_path, toml::to_string(&mission).expect("TOML")).expect("write");
    let cfg = wingman::mission::MissionConfig::load(&mission_path).expect("mission loads");

    let wall = |s: f64| Duration::from_secs_f64(s / speedup);
    std::thread::sleep(wall(loiter_s));
    let record = out.join("record");
    let mut run = Command::new(env!("CARGO_BIN_EXE_wingman"))
        .arg("run")
        .arg(&mission_path)
        .arg("--record")
        .arg(&record)
        .stdout(Stdio::null())
        .spawn()
        .expect("start wingman run");
    if let Some((sys, at)) = lose {
        let _ = cut_at.set(Instant::now() + wall(at));
        std::thread::sleep(wall(at + 40.0));
        let pid = run.id().to_string();
        let _ = Command::new("kill").args(["-TERM", &pid]).status();
        let st = run.wait().expect("wingman exits");
        assert!(st.success(), "wingman run exited with {st}");
        drop(planes);
        judge_loss(&cfg, &record.join("flight.tlog"), &lost_tlog, sys, at);
        return;
    }
    // 60 s to form, 120 s of hold with the turn at 100 s, then the echelon for 40 s.
    std::thread::sleep(wall(200.0));
    std::fs::write(&change, "shape = \"echelon_right\"\nspacing_m = 35.0\n").expect("change");
    std::thread::sleep(wall(40.0));
    let pid = run.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let st = run.wait().expect("wingman exits");
    assert!(st.success(), "wingman run exited with {st}");
    drop(planes);

    let tlog = record.join("flight.tlog");
    let slots = slots_by_sys(&cfg);
    let all = metrics(&tlog, cfg.formation.leader, &slots, 0.0, 200.0);
    eprintln!("V phase: closest pair {} m", all["closest_pair_all_m"]);
    let series = all["series"].as_array().cloned().unwrap_or_default();
    let reached = series
        .iter()
        .filter_map(|r| Some((r[0].as_f64()?, r[1].as_f64()?)))
        .find(|&(_, e)| e <= cfg.tolerance.tolerance_m)
        .map(|(t, _)| t);
    let reached = reached.expect("the V was never reached");
    let hold = metrics(
        &tlog,
        cfg.formation.leader,
        &slots,
        reached,
        reached + 120.0,
    );
    eprintln!(
        "V reached at {reached:.1} s; hold: p50 {} m, p95 {} m, max {} m, closest pair {} m, slowest {} m/s",
        hold["slot_error_p50_m"],
        hold["slot_error_p95_m"],
        hold["slot_error_max_m"],
        hold["closest_pair_m"],
        hold["slowest_ground_speed_mps"]
    );
    let p95 = hold["slot_error_p95_m"].as_f64().expect("p95");
    let closest = all["closest_pair_all_m"].as_f64().expect("closest");
    let slowest = hold["slowest_ground_speed_mps"].as_f64().expect("slowest");
    let mut echelon_cfg = cfg.clone();
    echelon_cfg.formation.shape = wingman::formation::Shape::EchelonRight;
    let echelon: Vec<(u8, [f64; 4])> = cfg
        .vehicles
        .iter()
        .map(|v| v.sys_id)
        .zip(echelon_cfg.slots().expect("echelon slots"))
        .collect();
    let after = metrics(&tlog, cfg.formation.leader, &echelon, 200.0, 240.0);
    let first_in = after["series"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|r| Some((r[0].as_f64()?, r[1].as_f64()?)))
        .find(|&(t, e)| t >= 200.0 && e <= cfg.tolerance.tolerance_m)
        .map(|(t, _)| t);
    eprintln!("echelon within tolerance from {first_in:?} s (change at 200 s)");
    assert!(reached <= 60.0, "V reached only after {reached:.1} s");
    assert!(p95 <= 5.0, "slot error p95 {p95:.2} m over the hold");
    assert!(
        closest >= cfg.controller.d_safe_m,
        "closest pair {closest:.1} m < Dsafe {}",
        cfg.controller.d_safe_m
    );
    let floor = cfg.controller.speed_floor_mps.unwrap_or(0.0);
    assert!(
        slowest >= floor,
        "ground speed {slowest:.1} m/s below the floor {floor}"
    );
    let echelon_reached = after["series"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|r| Some((r[0].as_f64()?, r[1].as_f64()?)))
        .any(|(t, e)| (200.0..=230.0).contains(&t) && e <= cfg.tolerance.tolerance_m);
    assert!(
        echelon_reached,
        "the echelon was not reached within 30 s of the change"
    );
}

/// The flight of `tlog` with plane `sys` lost at `at` s: the survivors' fixes from the tlog and
/// the lost plane's own, as its relay recorded them (`lost`), merged into one tlog by time;
/// from the loss on no pair may come within Dsafe.
fn judge_loss(cfg: &wingman::mission::MissionConfig, tlog: &Path, lost: &Path, sys: u8, at: f64) {
    let records = |path: &Path, keep: &dyn Fn(u8) -> bool| -> Vec<(u64, Vec<u8>)> {
        let bytes = std::fs::read(path).unwrap_or_default();
        let (mut out, mut i) = (Vec::new(), 0);
        // Each record is a stamp and the frame right after it (tlogs hold nothing else).
        while let Some(len) = bytes.get(i + 8..).and_then(frame_len) {
            let Some(frame) = bytes.get(i + 8..i + 8 + len) else {
                break;
            };
            let t = u64::from_be_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
            i += 8 + len;
            let src = if frame[0] == 0xFD { frame[5] } else { frame[3] };
            if keep(src) {
                out.push((t, frame.to_vec()));
            }
        }
        out
    };
    let mut all = records(tlog, &|src| src != sys);
    all.extend(records(lost, &|src| src == sys));
    all.sort_by_key(|r| r.0);
    let merged = tlog.with_file_name("merged.tlog");
    let bytes: Vec<u8> = all
        .iter()
        .flat_map(|(t, f)| t.to_be_bytes().into_iter().chain(f.iter().copied()))
        .collect();
    std::fs::write(&merged, bytes).expect("merged tlog");
    let slots = slots_by_sys(cfg);
    let before = metrics(&merged, cfg.formation.leader, &slots, 0.0, at);
    let after = metrics(&merged, cfg.formation.leader, &slots, at, at + 40.0);
    let closest = after["closest_pair_m"].as_f64().expect("closest");
    let closest_before = before["closest_pair_m"].as_f64().expect("closest before");
    eprintln!(
        "sys {sys} lost at {at} s: closest pair before {closest_before:.2} m, from the loss on (its own track included) {closest:.2} m",
    );
    // Dsafe holds over the whole flight, as in the flight without a loss.
    for (when, d) in [("before", closest_before), ("after", closest)] {
        assert!(
            d >= cfg.controller.d_safe_m,
            "closest pair {d:.1} m {when} the loss < Dsafe {}",
            cfg.controller.d_safe_m
        );
    }
}
