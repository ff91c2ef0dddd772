//! Heartbeats and telemetry for every vehicle at the configured rates; SET_MESSAGE_INTERVAL;
//! unsupported commands; two clients at once; message contents against the ground truth.

use std::collections::HashMap;
use std::time::Duration;

use mavlink::dialects::common::{MavCmd, MavMessage, MavResult, MavType};
use wingman_sitl::TangentPlane;

use crate::common::{addr_of, config, start, Client};

const SPEEDUP: f64 = 10.0;

/// Counts messages by name whose reception (fleet sim time) falls in [t0, t0 + span).
async fn count_over(
    client: &mut Client,
    fleet: &wingman_sitl::Fleet,
    span_s: f64,
) -> HashMap<&'static str, usize> {
    let mut counts = HashMap::new();
    // Skip the start-up edge.
    let t0 = fleet.sim_time_s() + 0.5;
    let wall = Duration::from_secs_f64((span_s + 1.0) / SPEEDUP + 1.0);
    let deadline = tokio::time::Instant::now() + wall;
    loop {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        let Some((_, m)) = client.recv(left).await else {
            break;
        };
        let t = fleet.sim_time_s();
        if t >= t0 + span_s {
            break;
        }
        if t >= t0 {
            *counts.entry(name(&m)).or_insert(0) += 1;
        }
    }
    counts
}

fn name(m: &MavMessage) -> &'static str {
    use mavlink::Message;
    m.message_name()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_vehicle_streams_at_configured_rates() {
    let fleet = start(config(3, SPEEDUP, [15.0, 0.3, 0.0, 0.0], "")).await;
    let span = 20.0;
    let mut tasks = Vec::new();
    let fleet = std::sync::Arc::new(fleet);
    for sys in 1..=3u8 {
        let fleet = fleet.clone();
        tasks.push(tokio::spawn(async move {
            let mut c = Client::connect(addr_of(&fleet, sys)).await;
            (sys, count_over(&mut c, &fleet, span).await)
        }));
    }
    let expected = [
        ("HEARTBEAT", 1.0),
        ("GLOBAL_POSITION_INT", 10.0),
        ("LOCAL_POSITION_NED", 10.0),
        ("ATTITUDE", 20.0),
        ("VFR_HUD", 4.0),
        ("SYS_STATUS", 1.0),
    ];
    for t in tasks {
        let (sys, counts) = match t.await {
            Ok(r) => r,
            Err(e) => panic!("client task: {e}"),
        };
        for (msg, rate) in expected {
            let want = rate * span;
            let got = counts.get(msg).copied().unwrap_or(0) as f64;
            assert!(
                (got - want).abs() <= 0.2 * want,
                "sys {sys} {msg}: {got} in {span} s sim, expected {want} ±20%"
            );
        }
    }
}

#[tokio::test]
async fn messages_report_the_true_state() {
    let fleet = start(config(2, SPEEDUP, [15.0, 2.5, 30.0, -40.0], "")).await;
    let plane = TangentPlane::new(47.397742, 8.545594);
    for sys in 1..=2u8 {
        let mut c = Client::connect(addr_of(&fleet, sys)).await;
        let hb = c
            .wait_for(Duration::from_secs(2), |h, m| match m {
                MavMessage::HEARTBEAT(d)
                    if h.system_id == u32::from(sys) && h.component_id == 1 =>
                {
                    Some(d.clone())
                }
                _ => None,
            })
            .await;
        let hb = hb.unwrap_or_else(|| panic!("no heartbeat from {sys}"));
        assert_eq!(hb.mavtype, MavType::MAV_TYPE_FIXED_WING);
        assert_eq!(hb.custom_mode, 1);
        let gp = c
            .wait_for(Duration::from_secs(2), |_, m| match m {
                MavMessage::GLOBAL_POSITION_INT(d) => Some(d.clone()),
                _ => None,
            })
            .await
            .unwrap_or_else(|| panic!("no GLOBAL_POSITION_INT from {sys}"));
        let t = f64::from(gp.time_boot_ms) / 1000.0;
        let (x, y) = plane.to_local(f64::from(gp.lat) * 1e-7, f64::from(gp.lon) * 1e-7);
        let y0 = -40.0 + 10.0 * f64::from(sys);
        let (ex, ey) = (30.0 + 15.0 * 2.5f64.cos() * t, y0 + 15.0 * 2.5f64.sin() * t);
        assert!(
            (x - ex).abs() < 0.05 && (y - ey).abs() < 0.05,
            "({x}, {y}) vs ({ex}, {ey})"
        );
        assert_eq!(gp.alt, 588_000);
        assert_eq!(gp.relative_alt, 100_000);
        assert_eq!(gp.hdg, (2.5f64.to_degrees() * 100.0).round() as u16);
        assert!((f64::from(gp.vx) - 1500.0 * 2.5f64.cos()).abs() <= 1.0);
        assert!((f64::from(gp.vy) - 1500.0 * 2.5f64.sin()).abs() <= 1.0);
        let vfr = c
            .wait_for(Duration::from_secs(2), |_, m| match m {
                MavMessage::VFR_HUD(d) => Some(d.clone()),
                _ => None,
            })
            .await
            .unwrap_or_else(|| panic!("no VFR_HUD"));
        assert!((vfr.groundspeed - 15.0).abs() < 1e-4);
        assert_eq!(vfr.throttle, 33);
        assert_eq!(vfr.heading, 143);
    }
    fleet.shutdown().await;
}

#[tokio::test]
async fn set_message_interval_changes_rate_and_is_acked() {
    let fleet = start(config(1, SPEEDUP, [15.0, 0.0, 0.0, 0.0], "")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    // ATTITUDE (30) to 50 Hz = 20000 us.
    let r = c
        .command(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    // Measure over simulated time from time_boot_ms.
    let mut stamps = Vec::new();
    let first = c
        .wait_for(Duration::from_secs(2), |_, m| match m {
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            _ => None,
        })
        .await
        .unwrap_or(0);
    while let Some(t) = c
        .wait_for(Duration::from_secs(2), |_, m| match m {
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            _ => None,
        })
        .await
    {
        stamps.push(t);
        if t >= first + 10_000 {
            break;
        }
    }
    let n = stamps
        .iter()
        .filter(|&&t| t > first && t <= first + 10_000)
        .count() as f64;
    assert!(
        (n - 500.0).abs() <= 0.2 * 500.0,
        "{n} ATTITUDE in 10 s sim, expected 500"
    );
    // Disable it: after the ack, no more ATTITUDE (allow those already in flight).
    let r = c
        .command(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let mut after = 0;
    let mut others = 0;
    let deadline = tokio::time::Instant::now() + Duration::from_millis(500);
    while let Some((_, m)) = c
        .recv(deadline.saturating_duration_since(tokio::time::Instant::now()))
        .await
    {
        match m {
            MavMessage::ATTITUDE(_) => after += 1,
            _ => others += 1,
        }
    }
    assert!(after <= 2, "{after} ATTITUDE after disabling");
    assert!(others > 10, "other streams continue");
    // Back to default (0), and an id that is not a stream is denied.
    let r = c
        .command(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let r = c
        .command(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [9999.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_DENIED);
    assert!(c
        .wait_for(Duration::from_secs(1), |_, m| matches!(
            m,
            MavMessage::ATTITUDE(_)
        )
        .then_some(()))
        .await
        .is_some());
    // REQUEST_MESSAGE sends one VFR_HUD and acks.
    let r = c
        .command(
            1,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [74.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    fleet.shutdown().await;
}

#[tokio::test]
async fn unsupported_command_gets_unsupported_ack() {
    let fleet = start(config(1, SPEEDUP, [15.0, 0.0, 0.0, 0.0], "")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    let r = c.command(1, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]).await;
    assert_eq!(r, MavResult::MAV_RESULT_UNSUPPORTED);
    let r = c
        .command(
            1,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 7.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_DENIED, "unknown custom mode");
    // A command id outside the MAV_CMD enum still gets UNSUPPORTED (raw frames both ways).
    let mut f = vec![0xFD, 33, 0, 0, 0, 255, 190, 76, 0, 0];
    f.extend_from_slice(&[0u8; 28]);
    f.extend_from_slice(&45678u16.to_le_bytes());
    f.extend_from_slice(&[1, 1, 0]);
    let crc = mavlink::calculate_crc(&f[1..], 152);
    f.extend_from_slice(&crc.to_le_bytes());
    c.send_raw(&f).await;
    let mut buf = vec![0u8; 2048];
    let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
    let want = [45678u16.to_le_bytes()[0], 45678u16.to_le_bytes()[1], 3];
    loop {
        let r = tokio::time::timeout_at(deadline, c.sock.recv_from(&mut buf)).await;
        let Ok(Ok((n, _))) = r else {
            panic!("no ack for an unknown command id")
        };
        let d = &buf[..n];
        if n >= 15 && d[0] == 0xFD && d[7] == 77 && d[10..13] == want {
            assert_eq!(
                mavlink::calculate_crc(&d[1..13], 143),
                u16::from_le_bytes([d[13], d[14]])
            );
            break;
        }
    }
    fleet.shutdown().await;
}

#[tokio::test]
async fn two_clients_both_receive_telemetry() {
    let fleet = start(config(1, SPEEDUP, [15.0, 0.0, 0.0, 0.0], "")).await;
    let addr = addr_of(&fleet, 1);
    let mut a = Client::connect(addr).await;
    let mut b = Client::connect(addr).await;
    for c in [&mut a, &mut b] {
        let mut n = 0;
        while n < 20 {
            match c.recv(Duration::from_secs(2)).await {
                Some((_, MavMessage::GLOBAL_POSITION_INT(_))) => n += 1,
                Some(_) => {}
                None => panic!("client stopped receiving after {n} positions"),
            }
        }
    }
    fleet.shutdown().await;
}
