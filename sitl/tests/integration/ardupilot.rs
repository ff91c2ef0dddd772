//! The `ardupilot-plane` personality over real loopback UDP: ArduPlane's HEARTBEAT (autopilot,
//! mode numbers, base_mode), DO_SET_MODE / SET_MODE with ArduPlane's numbers, SET_ATTITUDE_TARGET
//! read ArduPlane's way (only in GUIDED, inverted type_mask, thrust = throttle) and the per-axis
//! GUIDED fallback with the mode staying GUIDED. Setpoints are paced by telemetry, never by
//! sleeps; times are the vehicle's simulated `time_boot_ms`.

use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavType,
};
use wingman_sitl::setpoint::quaternion_from_euler;
use wingman_sitl::Mode;

use crate::common::{addr_of, attitude_target, config, start, Client};

const PLANE: &str = "personality = \"ardupilot-plane\"\n";
const V: f64 = 22.0;
const GUIDED: u32 = 15;
/// VFR_HUD throttle % of the default trim throttle (0.476: TECS's AIRSPEED_CRUISE).
const TRIM_PCT: u16 = 48;

fn plane_fleet(extra: &str) -> wingman_sitl::FleetConfig {
    config(1, 10.0, [V, 0.0, 0.0, 0.0], &format!("{PLANE}{extra}"))
}

async fn set_mode(c: &mut Client, custom_mode: u32) -> MavResult {
    let base = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
    c.command(
        1,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [base, custom_mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
    .await
}

/// The next HEARTBEAT's (custom_mode, base_mode bits).
async fn heartbeat(c: &mut Client) -> (u32, u8) {
    let hb = c
        .wait_for(Duration::from_secs(3), |h, m| match m {
            MavMessage::HEARTBEAT(hb) if h.system_id == 1 => Some(hb.clone()),
            _ => None,
        })
        .await;
    let Some(hb) = hb else { panic!("no HEARTBEAT") };
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_FIXED_WING);
    (hb.custom_mode, hb.base_mode.bits())
}

/// Streams `sp` at the ATTITUDE rate for `span_s` simulated seconds (by `time_boot_ms`);
/// returns the last (roll, VFR_HUD throttle %, sim time s).
async fn stream(c: &mut Client, sp: Option<&MavMessage>, span_s: f64) -> (f64, u16, f64) {
    let mut t0 = None;
    let mut throttle = u16::MAX;
    loop {
        let Some((_, m)) = c.recv(Duration::from_secs(2)).await else {
            panic!("telemetry stopped")
        };
        match m {
            MavMessage::VFR_HUD(h) => throttle = h.throttle,
            MavMessage::ATTITUDE(a) => {
                if let Some(sp) = sp {
                    c.send(sp).await;
                }
                let t = f64::from(a.time_boot_ms) / 1000.0;
                let start = *t0.get_or_insert(t);
                if t - start >= span_s && throttle != u16::MAX {
                    return (f64::from(a.roll), throttle, t);
                }
            }
            _ => {}
        }
    }
}

#[tokio::test]
async fn heartbeat_and_modes_are_arduplanes() {
    let fleet = start(plane_fleet("")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    // Spawned armed and flying in LOITER (12): CUSTOM_MODE | STABILIZE | GUIDED | MANUAL_INPUT
    // | SAFETY_ARMED, as ArduPlane's base_mode() sends it.
    assert_eq!(heartbeat(&mut c).await, (12, 1 | 8 | 16 | 64 | 128));
    for (mode, base) in [(15, 217), (7, 209), (5, 209), (11, 217), (12, 217)] {
        assert_eq!(set_mode(&mut c, mode).await, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(heartbeat(&mut c).await, (mode, base), "mode {mode}");
    }
    // ArduPlane modes this fake does not fly, and unknown numbers, are refused.
    for mode in [0, 1, 2, 3, 4, 6, 8, 10, 13, 14, 16, 99] {
        assert_eq!(
            set_mode(&mut c, mode).await,
            MavResult::MAV_RESULT_DENIED,
            "mode {mode}"
        );
    }
    assert_eq!(
        set_mode(&mut c, GUIDED).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(heartbeat(&mut c).await.0, GUIDED);
    assert_eq!(fleet.true_state(1).map(|t| t.mode), Some(Mode::Guided));
    fleet.shutdown().await;
}

#[tokio::test]
async fn roll_and_thrust_0x86_obeyed_only_in_guided() {
    let fleet = start(plane_fleet("")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    let phi = 0.3;
    // A quaternion carrying pitch and yaw too: 0x86 takes only its roll.
    let sp = attitude_target(1, quaternion_from_euler(phi, 0.2, 1.0), 0.8, 0x86);
    // In LOITER and CRUISE: ignored; the plane keeps loitering / flying level at trim throttle.
    let (_, throttle, _) = stream(&mut c, Some(&sp), 1.0).await;
    assert_eq!(throttle, TRIM_PCT);
    assert_eq!(set_mode(&mut c, 7).await, MavResult::MAV_RESULT_ACCEPTED);
    let (roll, throttle, _) = stream(&mut c, Some(&sp), 6.0).await;
    assert!(
        roll.abs() < 1e-3 && throttle == TRIM_PCT,
        "{roll} {throttle}"
    );
    let st = fleet.stats(1).unwrap_or_default();
    assert!(st.setpoints_rejected_not_guided > 0, "{st:?}");
    assert_eq!(st.setpoints_accepted, 0, "{st:?}");
    // In GUIDED: roll -> 0.3 through the lag, throttle 80 %.
    assert_eq!(
        set_mode(&mut c, GUIDED).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let (roll, throttle, _) = stream(&mut c, Some(&sp), 5.0).await;
    assert!((roll - phi).abs() < 1e-3, "roll {roll}");
    assert_eq!(throttle, 80);
    let t = fleet.true_state(1).unwrap_or_else(|| panic!("no state"));
    let ap = wingman_sitl::ArdupilotPlaneConfig::default();
    assert!((t.thrust_n - 0.8 * ap.thrust_max_n).abs() < 1e-5, "{t:?}");
    // The turn: psi' = 0.75 g tan(phi) / v as measured on ArduPlane SITL (v is still
    // accelerating towards the 0.8-throttle trim, so read both at one instant).
    let (rate, v) = loop {
        let Some((_, m)) = c.recv(Duration::from_secs(2)).await else {
            panic!("telemetry stopped")
        };
        if let MavMessage::ATTITUDE(a) = m {
            c.send(&sp).await;
            let t = fleet.true_state(1).unwrap_or_else(|| panic!("no state"));
            if (f64::from(a.roll) - phi).abs() < 1e-3 {
                break (f64::from(a.yawspeed), t.v_mps);
            }
        }
    };
    let want = ap.turn_rate_factor * 9.80665 * phi.tan() / v;
    assert!(
        (rate - want).abs() < 0.02 * want,
        "turn rate {rate}, want {want}"
    );
    // Out of GUIDED the same setpoints are ignored again.
    assert_eq!(set_mode(&mut c, 5).await, MavResult::MAV_RESULT_ACCEPTED);
    let (roll, throttle, _) = stream(&mut c, Some(&sp), 5.0).await;
    assert!(roll.abs() < 1e-3, "FBWA levels the wings: {roll}");
    assert_eq!(throttle, 80, "FBWA holds the throttle");
    fleet.shutdown().await;
}

#[tokio::test]
async fn ignore_bits_select_the_axes() {
    let fleet = start(plane_fleet("")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert_eq!(
        set_mode(&mut c, GUIDED).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let q = |r: f64| quaternion_from_euler(r, 0.0, 0.0);
    // 0x86 sets both.
    let both = attitude_target(1, q(0.3), 0.8, 0x86);
    let (roll, throttle, _) = stream(&mut c, Some(&both), 5.0).await;
    assert!(
        (roll - 0.3).abs() < 1e-3 && throttle == 80,
        "{roll} {throttle}"
    );
    // 0x87 = 0x80 | roll, pitch, yaw ignored: thrust only; the roll target stays 0.3 (it is
    // refreshed by the interleaved 0xC6 below so that it does not time out).
    let thrust_only = attitude_target(1, q(-0.5), 0.4, 0x87);
    let roll_only = attitude_target(1, q(0.3), 1.0, 0xC6);
    let mut last = (f64::NAN, 0);
    for _ in 0..30 {
        let (r, u, _) = stream(&mut c, Some(&thrust_only), 0.1).await;
        c.send(&roll_only).await;
        last = (r, u);
    }
    assert!((last.0 - 0.3).abs() < 1e-3 && last.1 == 40, "{last:?}");
    // 0xC6 = 0x80 | pitch, yaw ignored | throttle ignored: roll only; the throttle stays 40 %
    // (for less than the 3 s GUIDED timeout of the last thrust target).
    let roll_only = attitude_target(1, q(-0.2), 1.0, 0xC6);
    let (roll, throttle, _) = stream(&mut c, Some(&roll_only), 2.8).await;
    assert!(
        (roll + 0.2).abs() < 3e-3 && throttle == 40,
        "{roll} {throttle}"
    );
    // Bit 7 clear: roll from q whatever bits 0..2 say (0x47: thrust ignored). Meanwhile the
    // thrust target has timed out: trim throttle.
    let all_q = attitude_target(1, q(0.25), 1.0, 0x47);
    let (roll, throttle, _) = stream(&mut c, Some(&all_q), 4.0).await;
    assert!(
        (roll - 0.25).abs() < 1e-3 && throttle == TRIM_PCT,
        "{roll} {throttle}"
    );
    let st = fleet.stats(1).unwrap_or_default();
    assert_eq!(st.setpoints_rejected, 0, "{st:?}");
    assert_eq!((st.throttle_fallbacks, st.roll_fallbacks), (1, 0), "{st:?}");
    fleet.shutdown().await;
}

#[tokio::test]
async fn each_axis_falls_back_after_guided_timeout_and_mode_stays_guided() {
    let fleet = start(plane_fleet("[rates_hz]\nheartbeat = 10.0\n")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert_eq!(
        set_mode(&mut c, GUIDED).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let both = attitude_target(1, quaternion_from_euler(-0.3, 0.0, 0.0), 0.8, 0x86);
    let (roll, throttle, _) = stream(&mut c, Some(&both), 4.0).await;
    assert!(
        (roll + 0.3).abs() < 1e-3 && throttle == 80,
        "{roll} {throttle}"
    );
    // Only roll from now on: the throttle target ages out 3 s after the last 0x86 and TECS's
    // trim throttle takes over, while the roll stays on its target.
    let roll_only = attitude_target(1, quaternion_from_euler(-0.3, 0.0, 0.0), 0.8, 0xC6);
    let (roll, throttle, _) = stream(&mut c, Some(&roll_only), 5.0).await;
    assert!((roll + 0.3).abs() < 1e-3, "roll {roll}");
    assert_eq!(throttle, TRIM_PCT, "throttle fell back to trim");
    let st = fleet.stats(1).unwrap_or_default();
    assert_eq!((st.throttle_fallbacks, st.roll_fallbacks), (1, 0), "{st:?}");
    assert_eq!(heartbeat(&mut c).await.0, GUIDED);
    // No targets at all: the roll falls back too, to the GUIDED loiter around where GUIDED was
    // entered (the start, about 200 m behind on the left by now): it turns back to it at its
    // roll limit, as ArduPlane SITL does, and the mode is still GUIDED.
    let (roll, throttle, _) = stream(&mut c, None, 10.0).await;
    assert!(roll < -0.7, "turning back left: roll {roll}");
    assert_eq!(throttle, TRIM_PCT);
    let st = fleet.stats(1).unwrap_or_default();
    assert_eq!((st.throttle_fallbacks, st.roll_fallbacks), (1, 1), "{st:?}");
    assert_eq!(heartbeat(&mut c).await.0, GUIDED);
    assert_eq!(fleet.true_state(1).map(|t| t.mode), Some(Mode::Guided));
    // Then it circles that point clockwise (a right bank).
    let (roll, _, _) = stream(&mut c, None, 60.0).await;
    let t = fleet.true_state(1).expect("state");
    let from_start = t.x_m.hypot(t.y_m);
    assert!(
        roll > 0.3 && from_start < 150.0,
        "roll {roll}, {from_start:.0} m from where GUIDED was entered"
    );
    fleet.shutdown().await;
}

#[tokio::test]
async fn loiter_circles_where_it_was_entered_and_rtl_around_home() {
    let cfg = config(
        1,
        60.0,
        [V, 0.0, 500.0, 300.0],
        &format!("{PLANE}[ardupilot_plane]\ninitial_mode = \"CRUISE\"\n"),
    );
    // loiter_radius_m, widened (as ArduPlane does) if the roll limit cannot hold it at the trim
    // speed.
    let ap = cfg.ardupilot_plane();
    let params = ap.plane_params();
    let v_trim = params.trim_airspeed_mps(ap.trim_throttle_frac);
    let radius =
        wingman_sitl::ardupilot::loiter_min_radius_m(v_trim, &params).max(ap.loiter_radius_m);
    let fleet = start(cfg).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert_eq!(heartbeat(&mut c).await.0, 7);
    assert_eq!(set_mode(&mut c, 12).await, MavResult::MAV_RESULT_ACCEPTED);
    let Some(entry) = fleet.true_state(1) else {
        panic!("no state")
    };
    let _ = stream(&mut c, None, 60.0).await;
    let mut far: f64 = 0.0;
    for _ in 0..20 {
        let _ = stream(&mut c, None, 1.0).await;
        let t = fleet.true_state(1).unwrap_or_else(|| panic!("no state"));
        let d = (t.x_m - entry.x_m).hypot(t.y_m - entry.y_m);
        far = far.max((d - radius).abs());
    }
    assert!(far < 5.0, "LOITER off its {radius} m circle by {far} m");
    assert_eq!(set_mode(&mut c, 11).await, MavResult::MAV_RESULT_ACCEPTED);
    let _ = stream(&mut c, None, 90.0).await;
    let t = fleet.true_state(1).unwrap_or_else(|| panic!("no state"));
    let d = t.x_m.hypot(t.y_m);
    assert!((d - radius).abs() < 10.0, "RTL circles home: {d} m from it");
    assert_eq!(heartbeat(&mut c).await.0, 11);
    fleet.shutdown().await;
}
