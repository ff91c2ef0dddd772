//! Interoperability with pymavlink, the reference implementation: a pymavlink fake vehicle on
//! a udpin port that the companion reaches with udpout decodes SET_ATTITUDE_TARGET and checks
//! roll (from the w, x, y, z quaternion) and thrust; the `.tlog` written meanwhile is read back
//! by pymavlink with every frame intact. Needs `pip install -r tests/requirements.txt`.

mod common;
use common::{require_pymavlink, root};

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use mavlink::Message;
use wingman::link::framing::{Decoded, Decoder};
use wingman::link::{LinkConfig, Links, MissionClock, Origin, Profile, VehicleLink};
use wingman::vehicle::Setpoint;

/// Our own reading of a tlog: (timestamp µs, message name) per frame.
fn read_tlog(path: &Path) -> Vec<(u64, &'static str)> {
    let bytes = std::fs::read(path).expect("read tlog");
    let mut out = Vec::new();
    let mut i = 0;
    while i + 8 <= bytes.len() {
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&bytes[i..i + 8]);
        let rest = &bytes[i + 8..];
        let len = match rest.first() {
            Some(0xFD) => 12 + rest[1] as usize,
            Some(0xFE) => 8 + rest[1] as usize,
            other => panic!("no frame after timestamp at {i}: {other:?}"),
        };
        let d = Decoder::datagram(&rest[..len]);
        match d.as_slice() {
            [Decoded::Frame(f)] => out.push((u64::from_be_bytes(ts), f.msg.message_name())),
            other => panic!("frame at {i} not intact: {other:?}"),
        }
        i += 8 + len;
    }
    assert_eq!(i, bytes.len(), "trailing bytes in the tlog");
    out
}

async fn run_against_pymavlink(profile: Profile, type_mask: u8) {
    require_pymavlink();
    let (roll, thrust_n, thrust_max_n) = (0.35, 1500.0, 6000.0);
    let mut child = Command::new("python3")
        .arg(root().join("tests/py/check_setpoints.py"))
        .args(["--sysid", "1", "--companion", "250", "--count", "5"])
        .args([
            "--roll",
            &roll.to_string(),
            "--thrust",
            &(thrust_n / thrust_max_n).to_string(),
        ])
        .args(["--type-mask", &type_mask.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn python3");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().and_then(|l| l.ok()).unwrap_or_default();
    let port: u16 = first
        .strip_prefix("PORT ")
        .and_then(|p| p.trim().parse().ok())
        .unwrap_or_else(|| panic!("pymavlink script did not start: {first:?}"));

    let dir = std::env::temp_dir().join(format!("wingman-link-{}-{port}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let tlog = dir.join("run.tlog");
    let cfg = LinkConfig {
        origin: Some(Origin {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 0.0,
        }),
        telemetry_timeout_s: 5.0,
        ..LinkConfig::default()
    };
    let vehicles = [VehicleLink {
        sys_id: 1,
        component_id: 1,
        connection: format!("udpout:127.0.0.1:{port}"),
        profile,
        thrust_max_n,
        roll_max_rad: 1.0,
    }];
    let clock = MissionClock::new(5.0).expect("clock");
    let (links, mut rx) = Links::open(&cfg, &vehicles, clock, Some(tlog.clone()))
        .await
        .expect("open");
    links
        .set_setpoint(1, Setpoint::new(thrust_n, roll))
        .expect("setpoint");
    let events = tokio::spawn(async move {
        let mut n = 0;
        while rx.recv().await.is_some() {
            n += 1;
        }
        n
    });
    let status = tokio::task::spawn_blocking(move || {
        let rest: Vec<String> = lines.map_while(Result::ok).collect();
        (child.wait().expect("wait"), rest)
    });
    let (status, rest) = tokio::time::timeout(Duration::from_secs(20), status)
        .await
        .expect("pymavlink script timed out")
        .expect("join");
    links.close().await.expect("close");
    assert!(status.success(), "pymavlink check failed: {rest:?}");
    assert!(rest.iter().any(|l| l.starts_with("OK 5")), "{rest:?}");
    let _ = events.await;

    // The tlog, read by us and by pymavlink.
    let ours = read_tlog(&tlog);
    assert!(ours.len() >= 10, "{} frames", ours.len());
    assert!(
        ours.windows(2).all(|w| w[0].0 <= w[1].0),
        "timestamps not monotonic"
    );
    let out = Command::new("python3")
        .arg(root().join("tests/py/read_tlog.py"))
        .arg(&tlog)
        .output()
        .expect("run read_tlog.py");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "pymavlink could not read the tlog: {text}"
    );
    let mut words = text.split_whitespace();
    let count: usize = words.next().and_then(|w| w.parse().ok()).expect("count");
    assert_eq!(count, ours.len(), "pymavlink: {text}");
    let mut mine = std::collections::BTreeMap::new();
    for (_, name) in &ours {
        *mine.entry(name.to_string()).or_insert(0usize) += 1;
    }
    let theirs: std::collections::BTreeMap<String, usize> = words
        .filter_map(|w| w.split_once('='))
        .map(|(k, v)| (k.to_string(), v.parse().unwrap_or(0)))
        .collect();
    assert_eq!(mine, theirs);
    for t in [
        "HEARTBEAT",
        "SET_ATTITUDE_TARGET",
        "GLOBAL_POSITION_INT",
        "COMMAND_LONG",
        "COMMAND_ACK",
    ] {
        assert!(theirs.contains_key(t), "{t} missing from the tlog: {text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymavlink_decodes_generic_setpoints_and_reads_the_tlog() {
    run_against_pymavlink(Profile::Generic, 7).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymavlink_decodes_ardupilot_plane_setpoints() {
    run_against_pymavlink(Profile::ArdupilotPlane, 134).await;
}
