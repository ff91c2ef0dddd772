//! Link layer over real loopback UDP with fake vehicles (plain sockets sending real MAVLink 2
//! bytes): several vehicles behind one udpin port, heartbeats, telemetry conversion, modes,
//! and rejections that leave the other vehicles undisturbed.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::{
    MavCmd, MavMessage, MavModeFlag, MavResult, MavType, ATTITUDE_DATA, COMMAND_ACK_DATA,
    GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
};
use mavlink::MavHeader;
use tokio::net::UdpSocket;
use tokio::sync::mpsc::Receiver;
use wingman::frames::TangentPlane;
use wingman::link::framing::{encode_v2, Decoded, Decoder, Frame};
use wingman::link::{
    LinkConfig, LinkEvent, Links, MissionClock, ModeRequest, Origin, Profile, VehicleLink,
};
use wingman::vehicle::Setpoint;

const LAT0: f64 = 47.397742;
const LON0: f64 = 8.545594;
const SCALE: f64 = 20.0;

fn config() -> LinkConfig {
    LinkConfig {
        origin: Some(Origin {
            lat_deg: LAT0,
            lon_deg: LON0,
            alt_m: 0.0,
        }),
        // 20 mission s = 1 wall s at SCALE: generous, so slow CI never goes stale.
        telemetry_timeout_s: 20.0,
        command_ack_timeout_s: 0.2,
        ..LinkConfig::default()
    }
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

/// A fake vehicle: a UDP socket that records what it receives and acks commands.
struct FakeVehicle {
    sys_id: u8,
    sock: Arc<UdpSocket>,
    to: SocketAddr,
    got: Arc<Mutex<Vec<Frame>>>,
    seq: Mutex<u8>,
}

impl FakeVehicle {
    async fn new(sys_id: u8, to: SocketAddr, refuse_mode: bool) -> Arc<Self> {
        let local = if to.is_ipv4() {
            "127.0.0.1:0"
        } else {
            "[::1]:0"
        };
        let sock = Arc::new(UdpSocket::bind(local).await.expect("bind"));
        let v = Arc::new(FakeVehicle {
            sys_id,
            sock,
            to,
            got: Arc::new(Mutex::new(Vec::new())),
            seq: Mutex::new(0),
        });
        let me = Arc::clone(&v);
        tokio::spawn(async move {
            let mut buf = vec![0u8; 2048];
            while let Ok((n, _)) = me.sock.recv_from(&mut buf).await {
                for d in Decoder::datagram(&buf[..n]) {
                    if let Decoded::Frame(f) = d {
                        if let MavMessage::COMMAND_LONG(c) = &f.msg {
                            let result = if refuse_mode && c.command == MavCmd::MAV_CMD_DO_SET_MODE
                            {
                                MavResult::MAV_RESULT_DENIED
                            } else {
                                MavResult::MAV_RESULT_ACCEPTED
                            };
                            me.send(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                                command: c.command,
                                result,
                            }))
                            .await;
                        }
                        me.got.lock().expect("lock").push(*f);
                    }
                }
            }
        });
        v
    }

    fn frame(&self, msg: &MavMessage) -> Vec<u8> {
        let mut s = self.seq.lock().expect("lock");
        *s = s.wrapping_add(1);
        encode_v2(
            MavHeader {
                system_id: u32::from(self.sys_id),
                component_id: 1,
                sequence: *s,
            },
            msg,
        )
    }

    async fn send(&self, msg: MavMessage) {
        let b = self.frame(&msg);
        self.raw(&b).await;
    }

    async fn raw(&self, bytes: &[u8]) {
        self.sock.send_to(bytes, self.to).await.expect("send");
    }

    async fn heartbeat(&self) {
        self.send(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 2,
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            ..Default::default()
        }))
        .await;
    }

    fn frames(&self) -> Vec<Frame> {
        self.got.lock().expect("lock").clone()
    }
}

fn gpi(boot_ms: u32, x_m: f64, y_m: f64, vx_cm: i16, vy_cm: i16, hdg: u16) -> MavMessage {
    let tp = TangentPlane::new(LAT0, LON0);
    let (lat, lon) = tp.to_geodetic(x_m, y_m);
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms,
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: 500_000,
        relative_alt: 100_000,
        vx: vx_cm,
        vy: vy_cm,
        vz: 0,
        hdg,
    })
}

/// Collect events for `wall` seconds.
async fn drain(rx: &mut Receiver<LinkEvent>, wall_s: f64) -> Vec<LinkEvent> {
    let mut out = Vec::new();
    let end = tokio::time::Instant::now() + Duration::from_secs_f64(wall_s);
    while let Ok(Some(e)) = tokio::time::timeout_at(end, rx.recv()).await {
        out.push(e);
    }
    out
}

/// Feed a vehicle heartbeat + telemetry flying North at 20 m/s, `n` steps of 1 mission s.
async fn fly(v: &FakeVehicle, start_boot_ms: u32, n: u32) {
    for i in 0..n {
        let boot = start_boot_ms + i * 1000;
        v.heartbeat().await;
        v.send(gpi(boot, 20.0 * f64::from(boot) / 1000.0, 0.0, 2000, 0, 0))
            .await;
        tokio::time::sleep(Duration::from_secs_f64(1.0 / SCALE)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_vehicles_behind_one_udpin_port_get_only_their_own_setpoints() {
    let clock = MissionClock::new(SCALE).expect("clock");
    let conn = "udpin:127.0.0.1:0";
    let (links, mut rx) = Links::open(
        &config(),
        &[vehicle(1, conn), vehicle(2, conn)],
        clock,
        None,
    )
    .await
    .expect("open");
    let addr = links.local_addr(conn).expect("local addr");
    let a = FakeVehicle::new(1, addr, false).await;
    let b = FakeVehicle::new(2, addr, true).await;
    let (fa, fb) = (Arc::clone(&a), Arc::clone(&b));
    let flying = tokio::spawn(async move {
        tokio::join!(fly(&fa, 1000, 30), fly(&fb, 1000, 30));
    });
    tokio::time::sleep(Duration::from_millis(200)).await;
    let sa = links
        .set_setpoint(1, Setpoint::new(3000.0, 0.3))
        .expect("sp a");
    let sb = links
        .set_setpoint(2, Setpoint::new(9000.0, -1.5))
        .expect("sp b");
    assert_eq!(sa, Setpoint::new(3000.0, 0.3));
    assert_eq!(sb, Setpoint::new(6000.0, -1.0), "clamped to the limits");
    links
        .set_mode(1, ModeRequest::Guided)
        .await
        .expect("vehicle 1 accepts GUIDED");
    let refused = links
        .set_mode(2, ModeRequest::Guided)
        .await
        .expect_err("vehicle 2 refuses");
    assert!(refused.to_string().contains("DENIED"), "{refused}");
    let events = drain(&mut rx, 0.6).await;
    flying.await.expect("fly");

    for (v, roll, thrust) in [(&a, 0.3, 0.5), (&b, -1.0, 1.0)] {
        let frames = v.frames();
        let sats: Vec<_> = frames
            .iter()
            .filter_map(|f| match &f.msg {
                MavMessage::SET_ATTITUDE_TARGET(s) => Some(s.clone()),
                _ => None,
            })
            .collect();
        assert!(
            sats.len() >= 5,
            "vehicle {}: {} setpoints",
            v.sys_id,
            sats.len()
        );
        for s in &sats {
            assert_eq!(
                s.target_system, v.sys_id,
                "a setpoint for another vehicle arrived"
            );
            assert_eq!(s.target_component, 1);
            assert_eq!(s.type_mask.bits(), 7);
            let q = s.q.map(f64::from);
            let (r, _, _) = wingman::frames::euler_from_quaternion(q).expect("q");
            assert!((r - roll).abs() < 1e-5, "roll {r} vs {roll}");
            assert!((f64::from(s.thrust) - thrust).abs() < 1e-6);
        }
        let hbs: Vec<_> = frames
            .iter()
            .filter(|f| matches!(&f.msg, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER))
            .collect();
        // ~1.7 wall s at 20 Hz (1 mission Hz x 20): expect roughly 34.
        assert!(
            (8..=60).contains(&hbs.len()),
            "vehicle {}: {} heartbeats",
            v.sys_id,
            hbs.len()
        );
        assert!(hbs.iter().all(|f| f.sys_id == 250 && f.comp_id == 191));
        let intervals: Vec<f32> = frames
            .iter()
            .filter_map(|f| match &f.msg {
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
                {
                    Some(c.param1)
                }
                _ => None,
            })
            .collect();
        assert_eq!(intervals, vec![33.0, 30.0], "vehicle {}", v.sys_id);
        let modes: Vec<_> = frames
            .iter()
            .filter_map(|f| match &f.msg {
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                    Some((c.param1, c.param2, c.target_system))
                }
                _ => None,
            })
            .collect();
        assert_eq!(modes.first(), Some(&(1.0, 2.0, v.sys_id)));
    }
    for s in [1, 2] {
        assert!(
            events.contains(&LinkEvent::Connected { sys_id: s }),
            "{s} connected"
        );
        assert!(events
            .iter()
            .any(|e| matches!(e, LinkEvent::Mode { sys_id, custom_mode: 2, .. } if *sys_id == s)));
        assert!(events
            .iter()
            .any(|e| matches!(e, LinkEvent::Telemetry(t) if t.sys_id == s)));
        let h = links.health(s).expect("health");
        assert!(h.telemetry_accepted >= 10 && h.setpoints_sent >= 5, "{h:?}");
    }

    // Stopped: no more setpoints.
    links.stop(1);
    tokio::time::sleep(Duration::from_millis(50)).await;
    let count = |v: &FakeVehicle| {
        v.frames()
            .iter()
            .filter(|f| matches!(f.msg, MavMessage::SET_ATTITUDE_TARGET(_)))
            .count()
    };
    let before = count(&a);
    // Keep vehicle 1 fresh while stopped, so only the stop can explain silence.
    fly(&a, 40_000, 4).await;
    assert_eq!(count(&a), before, "a stopped vehicle got setpoints");
    links.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_is_converted_to_the_shared_frame() {
    let clock = MissionClock::new(SCALE).expect("clock");
    let conn = "udpin:127.0.0.1:0";
    // The fake vehicle stops dead within 0.1 s: allow it that acceleration.
    let cfg = LinkConfig {
        max_accel_mps2: Some(200.0),
        ..config()
    };
    let (links, mut rx) = Links::open(&cfg, &[vehicle(3, conn)], clock, None)
        .await
        .expect("open");
    let v = FakeVehicle::new(3, links.local_addr(conn).expect("addr"), false).await;
    v.heartbeat().await;
    // 10 m/s East at (120 m N, -80 m E).
    v.send(gpi(5000, 120.0, -80.0, 0, 1000, 12345)).await;
    v.send(MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: 5050,
        roll: 0.25,
        yaw: 2.0,
        ..Default::default()
    }))
    .await;
    // Nearly still: course from hdg (90.00 deg), not from the velocity.
    tokio::time::sleep(Duration::from_secs_f64(0.1 / SCALE)).await;
    v.send(gpi(5100, 120.0, -79.0, 10, -10, 9000)).await;
    let tels: Vec<_> = drain(&mut rx, 0.3)
        .await
        .into_iter()
        .filter_map(|e| match e {
            LinkEvent::Telemetry(t) => Some(t),
            _ => None,
        })
        .collect();
    assert_eq!(tels.len(), 2, "{tels:?}");
    let t = tels[0];
    assert_eq!(t.sys_id, 3);
    assert!(
        (t.state.x_m - 120.0).abs() < 0.02 && (t.state.y_m + 80.0).abs() < 0.02,
        "{t:?}"
    );
    assert!((t.state.v_mps - 10.0).abs() < 1e-9);
    assert!((t.state.psi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert!(t.time_s > 0.0 && t.time_s <= clock.now_s());
    let t2 = tels[1];
    assert!(
        (t2.state.psi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-6,
        "hdg fallback {t2:?}"
    );
    assert!(t2.state.v_mps < 0.5);
    assert_eq!(t2.roll_rad, Some(f64::from(0.25_f32)));
    // Mapped by boot time with the least-delay offset: at most the 0.1 s boot-time spacing.
    let dt = t2.time_s - t.time_s;
    assert!(dt > 0.0 && dt <= 0.1 + 1e-3, "{dt}");
    assert_eq!(links.origin().map(|o| o.origin_deg()), Some((LAT0, LON0)));
    links.close().await.expect("close");
}

/// A `tracing` writer that keeps everything in memory.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Captured {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("lock").extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Captured {
    type Writer = Captured;
    fn make_writer(&'a self) -> Self::Writer {
        self.clone()
    }
}

// Current-thread runtime, so the thread-local log subscriber sees every task.
#[tokio::test]
async fn bad_input_is_rejected_with_a_warning_and_others_continue() {
    let logs = Captured::default();
    let sub = tracing_subscriber::fmt()
        .with_writer(logs.clone())
        .with_ansi(false)
        .with_max_level(tracing::Level::WARN)
        .finish();
    let _guard = tracing::subscriber::set_default(sub);

    let clock = MissionClock::new(SCALE).expect("clock");
    let conn = "udpin:127.0.0.1:0";
    let (links, mut rx) = Links::open(
        &config(),
        &[vehicle(1, conn), vehicle(2, conn)],
        clock,
        None,
    )
    .await
    .expect("open");
    let addr = links.local_addr(conn).expect("addr");
    let bad = FakeVehicle::new(1, addr, false).await;
    let good = FakeVehicle::new(2, addr, false).await;
    let stranger = FakeVehicle::new(77, addr, false).await;
    let good2 = Arc::clone(&good);
    let flying = tokio::spawn(async move { fly(&good2, 1000, 12).await });

    // Each fix is sent once its time_boot_ms has come (a fix dated after it arrived is refused).
    let second = || tokio::time::sleep(Duration::from_secs_f64(1.0 / SCALE));
    bad.heartbeat().await;
    bad.send(gpi(1000, 0.0, 0.0, 2000, 0, 0)).await;
    second().await;
    // Garbage, then a frame with a broken CRC, in one datagram with a good frame after them.
    bad.raw(&[0x55, 0x01, 0x02, 0x03, 0x04]).await;
    let mut dg = vec![0x55, 0x66];
    let mut broken = bad.frame(&gpi(1500, 10.0, 0.0, 2000, 0, 0));
    let n = broken.len();
    broken[n - 2] ^= 0x5A;
    dg.extend(&broken);
    dg.extend(bad.frame(&gpi(2000, 20.0, 0.0, 2000, 0, 0)));
    bad.raw(&dg).await;
    second().await;
    // Latitude out of range.
    let mut m = gpi(3000, 40.0, 0.0, 2000, 0, 0);
    if let MavMessage::GLOBAL_POSITION_INT(g) = &mut m {
        g.lat = 950_000_000;
    }
    bad.send(m).await;
    // NaN roll.
    bad.send(MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: 3100,
        roll: f32::NAN,
        ..Default::default()
    }))
    .await;
    second().await;
    // 5 km in one second.
    bad.send(gpi(4000, 5000.0, 0.0, 2000, 0, 0)).await;
    // Telemetry from a system id nobody configured.
    stranger.send(gpi(1000, 0.0, 0.0, 0, 0, 0)).await;
    second().await;
    // And a plausible fix afterwards is accepted again.
    bad.send(gpi(5000, 100.0, 0.0, 2000, 0, 0)).await;

    flying.await.expect("fly");
    let events = drain(&mut rx, 0.2).await;
    let rejected: Vec<String> = events
        .iter()
        .filter_map(|e| match e {
            LinkEvent::Rejected { reason, .. } => Some(reason.clone()),
            _ => None,
        })
        .collect();
    let has = |s: &str| rejected.iter().any(|r| r.contains(s));
    assert!(has("garbage"), "{rejected:?}");
    assert!(has("bad CRC"), "{rejected:?}");
    assert!(
        has("vehicle 1: GLOBAL_POSITION_INT.lat = 95 deg"),
        "{rejected:?}"
    );
    assert!(has("vehicle 1: ATTITUDE.roll = NaN"), "{rejected:?}");
    assert!(has("off the track predicted"), "{rejected:?}");
    assert!(has("unknown system id 77"), "{rejected:?}");
    let boots_1: Vec<f64> = events
        .iter()
        .filter_map(|e| match e {
            LinkEvent::Telemetry(t) if t.sys_id == 1 => Some(t.state.x_m),
            _ => None,
        })
        .collect();
    assert_eq!(
        boots_1.len(),
        3,
        "the good frames of vehicle 1 survive: {boots_1:?}"
    );
    assert!((boots_1[1] - 20.0).abs() < 0.05 && (boots_1[2] - 100.0).abs() < 0.05);
    let good_count = events
        .iter()
        .filter(|e| matches!(e, LinkEvent::Telemetry(t) if t.sys_id == 2))
        .count();
    assert_eq!(good_count, 12, "vehicle 2 undisturbed");
    let text = String::from_utf8(logs.0.lock().expect("lock").clone()).expect("utf8");
    for needle in [
        "WARN",
        "vehicle 1: telemetry rejected",
        "field=\"GLOBAL_POSITION_INT.lat\"",
        "value=95 deg",
        "field=\"ATTITUDE.roll\"",
        "unknown system id 77",
        "bad CRC",
    ] {
        assert!(text.contains(needle), "log lacks {needle:?}:\n{text}");
    }
    links.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stale_vehicle_gets_no_setpoints_and_reports_stale() {
    let clock = MissionClock::new(SCALE).expect("clock");
    let conn = "udpin:127.0.0.1:0";
    let cfg = LinkConfig {
        telemetry_timeout_s: 2.0,
        ..config()
    };
    let (links, mut rx) = Links::open(&cfg, &[vehicle(5, conn)], clock, None)
        .await
        .expect("open");
    let v = FakeVehicle::new(5, links.local_addr(conn).expect("addr"), false).await;
    links
        .set_setpoint(5, Setpoint::new(2000.0, 0.1))
        .expect("sp");
    fly(&v, 1000, 4).await;
    assert!(!links.is_stale(5));
    // Silence for 6 mission s (0.3 wall s): stale after 2.
    let events = drain(&mut rx, 0.3).await;
    assert!(links.is_stale(5));
    assert!(
        events
            .iter()
            .any(|e| matches!(e, LinkEvent::Stale { sys_id: 5, .. })),
        "{events:?}"
    );
    let count = || {
        v.frames()
            .iter()
            .filter(|f| matches!(f.msg, MavMessage::SET_ATTITUDE_TARGET(_)))
            .count()
    };
    let before = count();
    assert!(before > 0);
    tokio::time::sleep(Duration::from_millis(150)).await;
    assert_eq!(count(), before, "a stale vehicle got setpoints");
    // It comes back: streaming resumes, and it is asked for telemetry again.
    fly(&v, 20_000, 4).await;
    assert!(count() > before);
    let events = drain(&mut rx, 0.05).await;
    assert!(
        events.contains(&LinkEvent::Connected { sys_id: 5 }),
        "{events:?}"
    );
    links.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeats_go_out_on_every_link_at_one_mission_hz() {
    let clock = MissionClock::new(SCALE).expect("clock");
    // Two distinct connection strings: two links (the ports differ once bound).
    let (c1, c2) = ("udpin:127.0.0.1:0", "udpin:localhost:0");
    let (links, _rx) = Links::open(&config(), &[vehicle(1, c1), vehicle(2, c2)], clock, None)
        .await
        .expect("open");
    let (a1, a2) = (
        links.local_addr(c1).expect("a1"),
        links.local_addr(c2).expect("a2"),
    );
    assert_ne!(a1, a2, "one link per connection string");
    let a = FakeVehicle::new(1, a1, false).await;
    let b = FakeVehicle::new(2, a2, false).await;
    // The vehicles speak first (udpin learns their addresses).
    a.heartbeat().await;
    b.heartbeat().await;
    let t0 = tokio::time::Instant::now();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let wall = t0.elapsed().as_secs_f64();
    for v in [&a, &b] {
        let n = v
            .frames()
            .iter()
            .filter(|f| matches!(f.msg, MavMessage::HEARTBEAT(_)) && f.sys_id == 250)
            .count() as f64;
        // 1 mission Hz at SCALE = 20 wall Hz.
        let expected = wall * SCALE;
        assert!(
            n >= expected * 0.4 && n <= expected * 1.5 + 1.0,
            "vehicle {}: {n} heartbeats in {wall:.2} s",
            v.sys_id
        );
    }
    links.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signed_links_sign_everything_and_reject_unsigned_telemetry() {
    use wingman::link::framing::{Encoder, Signing};
    use wingman::link::SigningSettings;
    let key = [0x42u8; 32];
    let cfg = LinkConfig {
        signing: Some(SigningSettings {
            link_id: 3,
            ..SigningSettings::with_key(wingman_common::SigningKey::from_bytes(key))
        }),
        ..config()
    };
    let clock = MissionClock::new(SCALE).expect("clock");
    let conn = "udpin:127.0.0.1:0";
    let (links, mut rx) = Links::open(&cfg, &[vehicle(1, conn)], clock, None)
        .await
        .expect("open");
    let v = FakeVehicle::new(1, links.local_addr(conn).expect("addr"), false).await;
    let mut signer = Encoder::new(1, 1).with_signing(Some(Arc::new(Signing::new(key, 0, false))));
    // Unsigned telemetry is rejected; signed telemetry is accepted.
    v.send(gpi(1000, 0.0, 0.0, 1000, 0, 0)).await;
    v.raw(&signer.encode(&gpi(1100, 1.0, 0.0, 1000, 0, 0)))
        .await;
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        ..Default::default()
    });
    v.raw(&signer.encode(&hb)).await;
    links
        .set_setpoint(1, Setpoint::new(100.0, 0.0))
        .expect("sp");
    let events = drain(&mut rx, 0.3).await;
    let tels: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            LinkEvent::Telemetry(t) => Some(t.time_s),
            _ => None,
        })
        .collect();
    assert_eq!(tels.len(), 1, "{events:?}");
    assert!(events.iter().any(|e| matches!(e,
        LinkEvent::Rejected { sys_id: Some(1), reason } if reason.contains("unsigned frame"))));
    // Everything the companion sent verifies with the key.
    let frames = v.frames();
    assert!(!frames.is_empty());
    let check = Signing::new(key, 0, false);
    for f in &frames {
        assert_eq!(check.verify(f), Ok(()), "{:?}", f.msg);
    }
    assert!(frames
        .iter()
        .any(|f| matches!(f.msg, MavMessage::SET_ATTITUDE_TARGET(_))));
    links.close().await.expect("close");
}
