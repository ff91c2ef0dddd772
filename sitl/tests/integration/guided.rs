//! GUIDED mode: a +30° roll turns right at psi' = g sin(phi) / v; a stopped setpoint stream
//! reverts to CRUISE after setpoint_timeout_s; invalid setpoints are rejected and counted;
//! setpoints in CRUISE are refused; a lost vehicle stays silent but counts what it receives.

use std::time::Duration;

use mavlink::dialects::common::{MavMessage, MavResult};
use wingman_sitl::setpoint::quaternion_from_euler;
use wingman_sitl::{Faults, Mode};

use crate::common::{addr_of, attitude_target, config, start, Client};

const V: f64 = 20.0;
const TRIM: f32 = 2000.0 / 6000.0;

#[tokio::test]
async fn thirty_degree_roll_turns_right_at_model_rate() {
    let fleet = start(config(1, 10.0, [V, 0.0, 0.0, 0.0], "")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert_eq!(c.set_guided(1).await, MavResult::MAV_RESULT_ACCEPTED);
    let phi = 30f64.to_radians();
    // The quaternion carries a yaw too: only its roll matters.
    let q = quaternion_from_euler(phi, 0.0, 1.0);
    let sp = attitude_target(1, q, TRIM, 0);
    c.send(&sp).await;
    let expected = 9.8 * phi.sin() / V;
    // Setpoints are paced by telemetry (ATTITUDE at 20 Hz sim), never by sleeps.
    let mut samples: Vec<(f64, f64)> = Vec::new();
    let mut yaw_prev: Option<f64> = None;
    let mut unwrapped = 0.0;
    let mut truth_start = None;
    while samples.len() < 60 {
        let Some((_, m)) = c.recv(Duration::from_secs(2)).await else {
            panic!("telemetry stopped")
        };
        if let MavMessage::ATTITUDE(a) = m {
            c.send(&sp).await;
            if (f64::from(a.roll) - phi).abs() > 1e-4 {
                continue;
            }
            let yaw = f64::from(a.yaw);
            unwrapped += match yaw_prev {
                Some(p) => {
                    (yaw - p + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI
                }
                None => yaw,
            };
            yaw_prev = Some(yaw);
            assert!(
                (f64::from(a.yawspeed) - expected).abs() < 1e-4,
                "yawspeed {}",
                a.yawspeed
            );
            samples.push((f64::from(a.time_boot_ms) / 1000.0, unwrapped));
            if truth_start.is_none() {
                truth_start = fleet.true_state(1);
            }
        }
    }
    let (t0, y0) = samples[0];
    let (t1, y1) = samples[samples.len() - 1];
    let rate = (y1 - y0) / (t1 - t0);
    assert!(
        (rate - expected).abs() < 0.01 * expected,
        "telemetry turn rate {rate}, expected {expected}"
    );
    let (Some(a), Some(b)) = (truth_start, fleet.true_state(1)) else {
        panic!("no true state")
    };
    let truth_rate = (b.psi_rad - a.psi_rad) / (b.sim_time_s - a.sim_time_s);
    assert!(
        (truth_rate - expected).abs() < 1e-6,
        "true turn rate {truth_rate}, expected {expected}"
    );
    assert_eq!(b.mode, Mode::Guided);
    assert!((b.roll_rad - phi).abs() < 1e-6);
    assert!(b.y_m > 0.0, "a right turn from North goes East");
    let st = fleet.stats(1).unwrap_or_default();
    assert!(
        st.setpoints_accepted >= 60 && st.setpoints_rejected == 0,
        "{st:?}"
    );
    fleet.shutdown().await;
}

#[tokio::test]
async fn stopped_setpoints_revert_to_cruise_after_timeout() {
    let fleet = start(config(
        1,
        10.0,
        [V, 0.0, 0.0, 0.0],
        "[rates_hz]\nheartbeat = 20.0\n",
    ))
    .await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert_eq!(c.set_guided(1).await, MavResult::MAV_RESULT_ACCEPTED);
    let sp = attitude_target(1, quaternion_from_euler(0.3, 0.0, 0.0), 0.5, 0);
    let mut sent = 0;
    let mut last_sent_sim = 0.0;
    while sent < 20 {
        if let Some((_, MavMessage::ATTITUDE(_))) = c.recv(Duration::from_secs(2)).await {
            c.send(&sp).await;
            last_sent_sim = fleet.sim_time_s();
            sent += 1;
        }
    }
    // Guided shows in the heartbeat while the stream runs...
    let guided = c
        .wait_for(Duration::from_secs(1), |_, m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
            _ => None,
        })
        .await;
    assert_eq!(guided, Some(2));
    // ... and turns into CRUISE about setpoint_timeout_s (1 s sim) after the last setpoint.
    let back = c
        .wait_for(Duration::from_secs(3), |_, m| match m {
            MavMessage::HEARTBEAT(h) if h.custom_mode == 1 => Some(()),
            _ => None,
        })
        .await;
    assert!(back.is_some(), "never reverted to CRUISE");
    let dt = fleet.sim_time_s() - last_sent_sim;
    assert!(
        (0.95..1.4).contains(&dt),
        "reverted {dt} s (sim) after the last setpoint"
    );
    let ts = fleet.true_state(1).unwrap_or_else(|| panic!("no state"));
    assert_eq!(ts.mode, Mode::Cruise);
    assert_eq!(ts.roll_rad, 0.0);
    assert!((ts.thrust_n - 2000.0).abs() < 1e-9);
    assert_eq!(fleet.stats(1).map(|s| s.setpoint_timeouts), Some(1));
    fleet.shutdown().await;
}

#[tokio::test]
async fn invalid_and_unguided_setpoints_are_rejected() {
    let fleet = start(config(1, 10.0, [V, 0.0, 0.0, 0.0], "")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    let good = attitude_target(1, quaternion_from_euler(0.2, 0.0, 0.0), 0.5, 0);
    // In CRUISE: refused.
    c.send(&good).await;
    assert_eq!(c.set_guided(1).await, MavResult::MAV_RESULT_ACCEPTED);
    c.send(&good).await;
    c.send(&attitude_target(1, [1.1, 0.0, 0.0, 0.0], 0.5, 0))
        .await; // non-unit quaternion
    c.send(&attitude_target(
        1,
        quaternion_from_euler(-0.5, 0.0, 0.0),
        1.5,
        0,
    ))
    .await; // thrust > 1
    c.send(&attitude_target(1, [f32::NAN, 0.0, 0.0, 0.0], 0.5, 0))
        .await;
    c.send(&attitude_target(
        2,
        quaternion_from_euler(-0.5, 0.0, 0.0),
        0.5,
        0,
    ))
    .await; // not ours
            // THROTTLE_IGNORE: roll changes, thrust kept.
    c.send(&attitude_target(
        0,
        quaternion_from_euler(0.4, 0.0, 0.0),
        0.9,
        64,
    ))
    .await;
    // An ack after them proves they were all processed (in order, same socket).
    assert_eq!(c.set_guided(1).await, MavResult::MAV_RESULT_ACCEPTED);
    let st = fleet.stats(1).unwrap_or_default();
    assert_eq!(st.setpoints_received, 6, "{st:?}");
    assert_eq!(st.setpoints_accepted, 2, "{st:?}");
    assert_eq!(st.setpoints_rejected, 4, "{st:?}");
    assert_eq!(st.setpoints_rejected_not_guided, 1, "{st:?}");
    let ts = fleet.true_state(1).unwrap_or_else(|| panic!("no state"));
    assert!((ts.roll_rad - 0.4).abs() < 1e-6, "roll {}", ts.roll_rad);
    assert!(
        (ts.thrust_n - 3000.0).abs() < 1e-3,
        "thrust {}",
        ts.thrust_n
    );
    fleet.shutdown().await;
}

#[tokio::test]
async fn lost_vehicle_is_silent_but_counts_setpoints_then_resumes() {
    let fleet = start(config(1, 10.0, [V, 0.0, 0.0, 0.0], "")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert!(c.recv(Duration::from_secs(2)).await.is_some());
    let lost = Faults {
        lost: true,
        ..Faults::default()
    };
    if let Err(e) = fleet.set_faults(1, lost) {
        panic!("{e}");
    }
    // Drain what was in flight, then silence.
    let t_lost = tokio::time::Instant::now();
    while c.recv(Duration::from_millis(300)).await.is_some() {
        assert!(
            t_lost.elapsed() < Duration::from_secs(2),
            "still talking while lost"
        );
    }
    c.send(&attitude_target(
        1,
        quaternion_from_euler(0.2, 0.0, 0.0),
        0.5,
        0,
    ))
    .await;
    c.send(&crate::common::command_long(
        1,
        mavlink::dialects::common::MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0; 7],
    ))
    .await;
    assert!(
        c.recv(Duration::from_millis(300)).await.is_none(),
        "a lost vehicle answered"
    );
    assert_eq!(
        fleet
            .stats(1)
            .map(|s| (s.setpoints_received, s.setpoints_accepted)),
        Some((1, 0))
    );
    if let Err(e) = fleet.set_faults(1, Faults::default()) {
        panic!("{e}");
    }
    assert!(
        c.recv(Duration::from_secs(2)).await.is_some(),
        "did not resume"
    );
    assert!(fleet
        .set_faults(
            1,
            Faults {
                drop_in_fraction: 2.0,
                ..Faults::default()
            }
        )
        .is_err());
    assert!(fleet.set_faults(9, Faults::default()).is_err());
    fleet.shutdown().await;
}
