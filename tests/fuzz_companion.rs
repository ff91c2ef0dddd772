//! Fuzzing the companion's receive path with seeded inputs ([`mutate`]): random datagrams and
//! mutated valid frames (bit flips, truncation, splicing, length and flag bytes, NaN / infinite /
//! extreme fields and huge `time_boot_ms` with valid CRCs, junk signatures).
//!
//! - `decoder_and_protocol_survive_fuzzed_input`: the framing [`Decoder`] (datagrams, and the
//!   same bytes as a stream in random chunks) accounts for every byte and holds back less than a
//!   frame; the protocol state machine fed every decoded frame keeps every vehicle's state finite
//!   and on Earth, its outputs per input bounded, and its warnings a handful per interval.
//! - `running_link_survives_fuzzed_datagrams`: the same inputs over real loopback UDP into
//!   [`Links`]; afterwards a vehicle that was never fuzzed is still heard and tracked.
//!
//! `WINGMAN_FUZZ_CASES=N` (default 50 000 in process, a tenth of that over the socket) and
//! `WINGMAN_FUZZ_SEED` set the budget and the seed.

#[path = "common/mutate.rs"]
mod mutate;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, ATTITUDE_DATA,
    COMMAND_ACK_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, SYS_STATUS_DATA,
};
use mavlink::MavHeader;
use rand::Rng;
use tokio::net::UdpSocket;
use wingman::link::framing::{encode_v1, encode_v2, Decoded, Decoder, Encoder, Signing};
use wingman::link::protocol::{Output, Protocol};
use wingman::link::{LinkConfig, LinkEvent, Links, MissionClock, Origin, Profile, VehicleLink};
use wingman::vehicle::Telemetry;

const LAT0: f64 = 47.397742;
const LON0: f64 = 8.545594;
/// The longest MAVLink frame: 10 header + 255 payload + 2 CRC + 13 signature bytes.
const MAX_FRAME: usize = 280;

fn hdr(sys: u8, seq: u8) -> MavHeader {
    MavHeader {
        system_id: u32::from(sys),
        component_id: 1,
        sequence: seq,
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 2,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn fix(t_ms: u32, north_m: f64) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: t_ms,
        lat: (LAT0 * 1e7) as i32 + (north_m / 111_194.9 * 1e7) as i32,
        lon: (LON0 * 1e7) as i32,
        alt: 588_000,
        relative_alt: 100_000,
        vx: 2000,
        vy: 0,
        vz: 0,
        hdg: 0,
    })
}

/// Valid frames of vehicles 1..=3 (and a stranger, 77): what the mutations start from.
fn corpus() -> Vec<Vec<u8>> {
    let mut signer =
        Encoder::new(2, 1).with_signing(Some(Arc::new(Signing::new([9; 32], 0, false))));
    let mut c = Vec::new();
    for sys in [1u8, 2, 3, 77] {
        for (i, m) in [
            heartbeat(),
            fix(1000 * u32::from(sys), 10.0),
            fix(u32::MAX - 5, 3000.0),
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: 1500,
                roll: 0.3,
                yaw: 0.1,
                ..Default::default()
            }),
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                result: MavResult::MAV_RESULT_ACCEPTED,
            }),
            MavMessage::SYS_STATUS(SYS_STATUS_DATA::default()),
        ]
        .iter()
        .enumerate()
        {
            c.push(encode_v2(hdr(sys, i as u8), m));
        }
        c.push(encode_v1(hdr(sys, 9), &fix(2000, 20.0)));
    }
    c.push(signer.encode(&fix(3000, 30.0)));
    c
}

fn vehicle(sys_id: u8, connection: &str) -> VehicleLink {
    VehicleLink {
        sys_id,
        component_id: 1,
        connection: connection.into(),
        profile: Profile::Generic,
        thrust_max_n: 6000.0,
        roll_max_rad: 1.0,
    }
}

fn config() -> LinkConfig {
    LinkConfig {
        origin: Some(Origin {
            lat_deg: LAT0,
            lon_deg: LON0,
            alt_m: 0.0,
        }),
        ..LinkConfig::default()
    }
}

/// A state the controller could be handed: finite, on Earth, a sane speed.
fn check_telemetry(t: &Telemetry, context: &str) {
    let s = &t.state;
    assert!(
        t.time_s.is_finite()
            && s.is_finite()
            && s.x_m.abs() < 2.1e7
            && s.y_m.abs() < 2.1e7
            && s.v_mps.abs() < 1e4
            && t.roll_rad.is_none_or(f64::is_finite),
        "{context}: unbounded telemetry {t:?}"
    );
}

#[test]
fn decoder_and_protocol_survive_fuzzed_input() {
    let cases = mutate::cases(50_000);
    let seed = mutate::seed(8);
    let lines = Arc::new(AtomicUsize::new(0));
    let writer = mutate::Lines(Arc::clone(&lines));
    let subscriber = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::WARN)
        .with_writer(move || writer.clone())
        .finish();
    let mut m = mutate::Mutator::new(seed, corpus());
    let vehicles: Vec<_> = (1..=3u8)
        .map(|s| (vehicle(s, "udpin:127.0.0.1:0"), 0))
        .collect();
    let mut p = Protocol::new(&config(), &vehicles, 1, 1.0);
    let mut stream = Decoder::new();
    let (mut pushed, mut accounted) = (0usize, 0usize);
    let (mut frames, mut telemetry) = (0u64, 0u64);
    let mut sim_s = 0.0;
    tracing::subscriber::with_default(subscriber, || {
        for case in 0..cases {
            let d = m.datagram();
            sim_s += 0.001;
            // One datagram on its own: every byte is a frame or a discard.
            let out = Decoder::datagram(&d);
            let mut bytes = 0;
            for x in &out {
                bytes += match x {
                    Decoded::Frame(f) => f.raw.len(),
                    Decoded::Discard(dis) => dis.bytes,
                };
            }
            assert_eq!(
                bytes,
                d.len(),
                "case {case}: bytes lost or invented: {d:02x?}"
            );
            // The same bytes as a stream, in random chunks.
            let mut i = 0;
            while i < d.len() {
                let n = m.rng().random_range(1..=d.len() - i);
                for x in stream.push(&d[i..i + n], false) {
                    accounted += match &x {
                        Decoded::Frame(f) => f.raw.len(),
                        Decoded::Discard(dis) => dis.bytes,
                    };
                }
                i += n;
                assert!(
                    stream.pending() < MAX_FRAME,
                    "case {case}: {} held",
                    stream.pending()
                );
            }
            pushed += d.len();
            // The protocol judges every frame.
            let mut outs = Vec::new();
            for x in out {
                match x {
                    Decoded::Frame(f) => {
                        frames += 1;
                        p.on_frame(0, "fuzz", &f, sim_s, &mut outs);
                    }
                    Decoded::Discard(dis) => p.on_discard("fuzz", &dis, sim_s, &mut outs),
                }
            }
            if case % 50 == 0 {
                p.tick(sim_s, &mut outs);
            }
            assert!(outs.len() < 64, "case {case}: {} outputs", outs.len());
            for o in &outs {
                if let Output::Event(LinkEvent::Telemetry(t)) = o {
                    telemetry += 1;
                    check_telemetry(t, &format!("case {case} event"));
                }
            }
            for sys in 1..=3 {
                if let Some(t) = p.health(sys, sim_s).and_then(|h| h.telemetry) {
                    check_telemetry(&t, &format!("case {case} vehicle {sys}"));
                }
            }
        }
    });
    assert_eq!(
        accounted + stream.pending(),
        pushed,
        "the stream decoder lost bytes"
    );
    let warned = lines.load(Ordering::Relaxed);
    eprintln!(
        "fuzz (seed {seed}): {cases} datagrams, {pushed} bytes, {frames} CRC-valid frames, \
         {telemetry} telemetry accepted, {warned} warning lines over {sim_s:.0} s"
    );
    assert!(
        frames > cases / 4,
        "the mutations rarely reach the decoders: {frames}"
    );
    // Per source a handful of lines per 10 s, not one per bad input.
    // Sources: the link, and each vehicle's refused telemetry, reboots and going stale (5 lines
    // per 10 s each), plus the stranger's lines (1st, 2nd, 4th, 8th...).
    let budget = 10 * 5 * (sim_s / 10.0 + 1.0) as usize + 64;
    assert!(
        warned <= budget,
        "{warned} warning lines for {cases} inputs (budget {budget})"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn running_link_survives_fuzzed_datagrams() {
    let cases = mutate::cases(50_000) / 10;
    let seed = mutate::seed(9);
    let conn = "udpin:127.0.0.1:0";
    let cfg = LinkConfig {
        telemetry_timeout_s: 30.0,
        ..config()
    };
    let vehicles = [vehicle(1, conn), vehicle(2, conn), vehicle(9, conn)];
    let (links, mut rx) = Links::open(
        &cfg,
        &vehicles,
        MissionClock::new(1.0).expect("clock"),
        None,
    )
    .await
    .expect("open");
    let to = links.local_addr(conn).expect("addr");
    let seen = Arc::new(std::sync::Mutex::new((0u64, 0u64)));
    let drain = {
        let seen = Arc::clone(&seen);
        tokio::spawn(async move {
            while let Some(ev) = rx.recv().await {
                let nine = match &ev {
                    LinkEvent::Telemetry(t) => {
                        check_telemetry(t, "socket");
                        u64::from(t.sys_id == 9)
                    }
                    _ => 0,
                };
                let mut g = seen.lock().unwrap_or_else(|p| p.into_inner());
                g.0 += 1;
                g.1 += nine;
            }
        })
    };
    let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let mut m = mutate::Mutator::new(seed, corpus());
    let mut bytes = 0;
    for i in 0..cases {
        let d = m.datagram();
        bytes += d.len();
        let _ = sock.send_to(&d, to).await;
        if i % 256 == 0 {
            tokio::task::yield_now().await;
        }
    }
    // Not stalled: a vehicle the fuzzer never claimed to be is heard and tracked.
    let mut seq = 0u8;
    let mut send = |m: MavMessage| {
        seq = seq.wrapping_add(1);
        encode_v2(hdr(9, seq), &m)
    };
    let clean = [
        send(heartbeat()),
        send(fix(1000, 0.0)),
        send(fix(1100, 2.0)),
        send(fix(1200, 4.0)),
    ];
    let mut heard = false;
    for _ in 0..50 {
        for f in &clean {
            sock.send_to(f, to).await.expect("send");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
        if links.health(9).and_then(|h| h.telemetry).is_some() {
            heard = true;
            break;
        }
    }
    assert!(heard, "the link stopped hearing vehicle 9 after the fuzz");
    for sys in [1, 2, 9] {
        if let Some(t) = links.health(sys).and_then(|h| h.telemetry) {
            check_telemetry(&t, &format!("vehicle {sys} after the fuzz"));
        }
    }
    links.close().await.expect("close");
    drain.abort();
    if let Err(e) = drain.await {
        assert!(e.is_cancelled(), "the event check failed: {e}");
    }
    let (events, nine) = *seen.lock().unwrap_or_else(|p| p.into_inner());
    eprintln!("socket fuzz (seed {seed}): {cases} datagrams, {bytes} bytes, {events} events");
    assert!(nine > 0, "no telemetry event for vehicle 9");
}
