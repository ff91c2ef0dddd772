//! The protocol state machine fed frames and times by hand: no sockets, no tasks, no clock.

use mavlink::dialects::common::{
    MavCmd, MavMessage, MavModeFlag, MavResult, COMMAND_ACK_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA,
};
use mavlink::MavlinkVersion;

use super::{Output, Protocol};
use crate::link::config::{LinkConfig, Origin, Profile, VehicleLink};
use crate::link::error::LinkError;
use crate::link::events::LinkEvent;
use crate::link::framing::Frame;
use crate::link::ownership::{ControlState, Reacquire};
use crate::model::Control;

const LAT: f64 = 47.397742;
const LON: f64 = 8.545594;

fn vehicle(sys_id: u8) -> (VehicleLink, usize) {
    let v = VehicleLink {
        sys_id,
        component_id: 1,
        connection: "udpout:127.0.0.1:1".into(),
        profile: Profile::Generic,
        thrust_max_n: 6000.0,
        roll_max_rad: 1.0,
    };
    (v, 0)
}

fn protocol() -> Protocol {
    let cfg = LinkConfig {
        origin: Some(Origin {
            lat_deg: LAT,
            lon_deg: LON,
            alt_m: 488.0,
        }),
        ..LinkConfig::default()
    };
    Protocol::new(&cfg, &[vehicle(1), vehicle(2)], 1, 1.0)
}

fn frame(sys_id: u8, msg: MavMessage) -> Frame {
    Frame {
        version: MavlinkVersion::V2,
        sequence: 0,
        sys_id,
        comp_id: 1,
        msg_id: 0,
        msg,
        raw: Vec::new(),
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        ..HEARTBEAT_DATA::default()
    })
}

fn position(time_boot_ms: u32) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms,
        lat: (LAT * 1e7) as i32,
        lon: (LON * 1e7) as i32,
        alt: 588_000,
        relative_alt: 100_000,
        vx: 200,
        vy: 0,
        vz: 0,
        hdg: 0,
    })
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
}

/// The COMMAND_LONGs among `out`: (command, confirmation).
fn commands(out: &[Output]) -> Vec<(MavCmd, u8)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send { out, .. } => match &out.msg {
                MavMessage::COMMAND_LONG(c) => Some((c.command, c.confirmation)),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

fn setpoints(out: &[Output]) -> usize {
    out.iter()
        .filter(|o| {
            matches!(o, Output::Send { out, .. } if matches!(out.msg, MavMessage::SET_ATTITUDE_TARGET(_)))
        })
        .count()
}

fn events(out: &[Output]) -> Vec<&LinkEvent> {
    out.iter()
        .filter_map(|o| match o {
            Output::Event(e) => Some(e),
            _ => None,
        })
        .collect()
}

#[test]
fn first_heartbeat_connects_and_requests_telemetry_one_command_at_a_time() {
    let mut p = protocol();
    let mut out = Vec::new();
    p.on_frame(0, "l", &frame(1, heartbeat()), 0.0, &mut out);
    assert!(events(&out)
        .iter()
        .any(|e| matches!(e, LinkEvent::Connected { sys_id: 1 })));
    // Two SET_MESSAGE_INTERVALs, but the second waits for the first's ack.
    let interval = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
    assert_eq!(commands(&out), vec![(interval, 0)]);
    out.clear();
    p.on_frame(
        0,
        "l",
        &frame(1, ack(interval, MavResult::MAV_RESULT_ACCEPTED)),
        0.1,
        &mut out,
    );
    assert_eq!(commands(&out), vec![(interval, 0)]);
    // A second heartbeat is not a new connection.
    out.clear();
    p.on_frame(0, "l", &frame(1, heartbeat()), 1.0, &mut out);
    assert!(commands(&out).is_empty() && events(&out).is_empty());
}

#[test]
fn setpoints_flow_only_while_telemetry_is_fresh() {
    let mut p = protocol();
    let mut out = Vec::new();
    p.set_setpoint(1, Control::new(2000.0, 0.1), 0.0, &mut out)
        .expect("known vehicle");
    p.tick(0.1, &mut out);
    assert_eq!(setpoints(&out), 0, "no setpoint before any telemetry");
    assert!(p.is_stale(1, 0.1));
    out.clear();
    p.on_frame(0, "l", &frame(1, position(100)), 0.2, &mut out);
    assert!(events(&out)
        .iter()
        .any(|e| matches!(e, LinkEvent::Telemetry(t) if t.sys_id == 1)));
    p.tick(0.3, &mut out);
    assert_eq!(setpoints(&out), 1);
    assert!(!p.is_stale(1, 1.2) && p.is_stale(1, 1.21));
    // One period past the timeout: stale once (one event), no setpoint, until telemetry returns.
    out.clear();
    p.tick(1.3, &mut out);
    p.tick(1.4, &mut out);
    assert_eq!(setpoints(&out), 0);
    let stale: Vec<_> = events(&out)
        .into_iter()
        .filter(|e| matches!(e, LinkEvent::Stale { sys_id: 1, .. }))
        .collect();
    assert_eq!(stale.len(), 1);
    assert_eq!(
        p.health(1, 1.4).and_then(|h| h.setpoint),
        Some(Control::new(2000.0, 0.1))
    );
    p.stop(Some(1));
    assert_eq!(p.health(1, 1.4).and_then(|h| h.setpoint), None);
}

#[test]
fn commands_retry_then_time_out_or_finish_on_the_ack() {
    let mut p = protocol();
    let mut out = Vec::new();
    let mode = MavCmd::MAV_CMD_DO_SET_MODE;
    let id = p.command(2, mode, [0.0; 7], 0.0, &mut out).expect("known");
    assert_eq!(commands(&out), vec![(mode, 0)]);
    out.clear();
    p.tick(0.4, &mut out);
    assert!(commands(&out).is_empty(), "not overdue yet");
    p.tick(0.5, &mut out);
    p.tick(1.0, &mut out);
    assert_eq!(commands(&out), vec![(mode, 1), (mode, 2)]);
    out.clear();
    p.tick(1.5, &mut out);
    let done: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::CommandDone { id: d, result } => Some((*d, result)),
            _ => None,
        })
        .collect();
    assert!(
        matches!(done[..], [(d, Err(LinkError::CommandTimeout { sys_id: 2, attempts: 3, .. }))] if d == id)
    );

    out.clear();
    let id = p.command(2, mode, [0.0; 7], 2.0, &mut out).expect("known");
    p.on_frame(
        0,
        "l",
        &frame(2, ack(mode, MavResult::MAV_RESULT_DENIED)),
        2.1,
        &mut out,
    );
    assert!(out.iter().any(|o| matches!(o, Output::CommandDone { id: d, result: Err(LinkError::CommandRefused { .. }) } if *d == id)));
    out.clear();
    let id = p.command(2, mode, [0.0; 7], 3.0, &mut out).expect("known");
    p.on_frame(
        0,
        "l",
        &frame(2, ack(mode, MavResult::MAV_RESULT_ACCEPTED)),
        3.1,
        &mut out,
    );
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::CommandDone { id: d, result: Ok(()) } if *d == id)));
    assert!(matches!(
        p.command(9, mode, [0.0; 7], 3.0, &mut out),
        Err(LinkError::UnknownVehicle(9))
    ));
}

#[test]
fn strangers_and_other_components_are_not_believed() {
    let mut p = protocol();
    let mut out = Vec::new();
    p.on_frame(0, "l", &frame(77, position(100)), 0.0, &mut out);
    assert!(matches!(
        events(&out)[..],
        [LinkEvent::Rejected {
            sys_id: Some(77),
            ..
        }]
    ));
    out.clear();
    let mut f = frame(1, position(100));
    f.comp_id = 42;
    p.on_frame(0, "l", &f, 0.0, &mut out);
    assert!(out.is_empty());
    assert!(p.is_stale(1, 0.0));
    // A frame from a configured vehicle on another link is ignored too.
    p.on_frame(3, "other", &frame(1, position(100)), 0.0, &mut out);
    assert!(out.is_empty());
}

fn heartbeat_in(custom_mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        ..HEARTBEAT_DATA::default()
    })
}

/// DO_SET_MODEs among `out`: their custom mode (param2).
fn mode_requests(out: &[Output]) -> Vec<f32> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send { out, .. } => match &out.msg {
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                    Some(c.param2)
                }
                _ => None,
            },
            _ => None,
        })
        .collect()
}

/// The TIMESYNC requests among `out`: their ts1.
fn timesync_requests(out: &[Output]) -> Vec<i64> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send { out, .. } => match &out.msg {
                MavMessage::TIMESYNC(t) if t.tc1 == 0 => Some(t.ts1),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

/// Vehicle `s` in GUIDED (generic: 2), fresh, claimed after our accepted request, streaming.
fn owned(p: &mut Protocol, s: u8, now: f64) {
    let mut out = Vec::new();
    p.on_frame(0, "l", &frame(s, heartbeat_in(2)), now, &mut out);
    p.on_frame(0, "l", &frame(s, position(100)), now, &mut out);
    p.claim(s, Some(true), Reacquire::default(), now)
        .expect("known");
    p.set_setpoint(s, Control::new(2000.0, 0.1), now, &mut out)
        .expect("known");
}

#[test]
fn a_mode_change_on_a_healthy_link_stops_setpoints_and_is_never_fought() {
    let mut p = protocol();
    owned(&mut p, 1, 0.0);
    let mut out = Vec::new();
    p.tick(0.1, &mut out);
    assert_eq!(setpoints(&out), 1);
    out.clear();
    p.on_frame(0, "l", &frame(1, heartbeat_in(1)), 0.2, &mut out);
    let mut boot_ms = 200;
    for k in 0..100 {
        let now = 0.3 + 0.1 * k as f64;
        boot_ms += 100;
        p.on_frame(0, "l", &frame(1, position(boot_ms)), now, &mut out);
        if k % 10 == 0 {
            p.on_frame(0, "l", &frame(1, heartbeat_in(1)), now, &mut out);
        }
        p.tick(now, &mut out);
    }
    assert_eq!(setpoints(&out), 0, "no setpoint out of GUIDED");
    assert!(mode_requests(&out).is_empty(), "no GUIDED request, ever");
    let h = p.health(1, 10.0).expect("known");
    assert!(matches!(h.control, ControlState::Released { mode: 1, .. }));
    assert!(!h.control.controlled());
    // Put back in GUIDED by someone else: commanded again.
    p.on_frame(0, "l", &frame(1, heartbeat_in(2)), 10.5, &mut out);
    p.tick(10.5, &mut out);
    assert_eq!(setpoints(&out), 1);
}

#[test]
fn after_a_link_loss_guided_is_requested_with_backoff_until_accepted() {
    let mut p = protocol();
    owned(&mut p, 2, 0.0);
    let mut out = Vec::new();
    // Silent past the timeout: stale, interrupted.
    p.tick(1.5, &mut out);
    assert!(p.is_stale(2, 1.5));
    out.clear();
    // Heard again, in CRUISE (its setpoint timeout ran out while we were cut off).
    p.on_frame(0, "l", &frame(2, position(5000)), 5.0, &mut out);
    p.tick(5.05, &mut out);
    assert_eq!(setpoints(&out), 0, "mode unknown until its heartbeat");
    p.on_frame(0, "l", &frame(2, heartbeat_in(1)), 5.1, &mut out);
    out.clear();
    p.tick(5.1, &mut out);
    assert_eq!(mode_requests(&out), vec![2.0], "GUIDED requested");
    assert_eq!(setpoints(&out), 0);
    let mode = MavCmd::MAV_CMD_DO_SET_MODE;
    out.clear();
    p.on_frame(
        0,
        "l",
        &frame(2, ack(mode, MavResult::MAV_RESULT_DENIED)),
        5.2,
        &mut out,
    );
    for k in 1..10 {
        let now = 5.2 + 0.1 * k as f64;
        p.on_frame(0, "l", &frame(2, position(5000 + 100 * k)), now, &mut out);
        p.tick(now, &mut out);
    }
    assert!(mode_requests(&out).is_empty(), "waits out the backoff");
    p.on_frame(0, "l", &frame(2, position(6100)), 6.2, &mut out);
    p.tick(6.2, &mut out);
    assert_eq!(mode_requests(&out), vec![2.0], "asked again after 1 s");
    out.clear();
    p.on_frame(
        0,
        "l",
        &frame(2, ack(mode, MavResult::MAV_RESULT_ACCEPTED)),
        6.3,
        &mut out,
    );
    p.tick(6.3, &mut out);
    assert_eq!(setpoints(&out), 1, "ours again");
    assert_eq!(
        p.health(2, 6.3).map(|h| h.control),
        Some(ControlState::Owned)
    );
}

#[test]
fn the_hand_back_setpoint_goes_out_even_to_a_stale_vehicle() {
    let mut p = protocol();
    owned(&mut p, 1, 0.0);
    let mut out = Vec::new();
    p.tick(2.0, &mut out);
    assert!(p.is_stale(1, 2.0));
    out.clear();
    p.set_setpoint(1, Control::new(2000.0, 0.0), 2.1, &mut out)
        .expect("known");
    assert_eq!(setpoints(&out), 0);
    p.hand_back_setpoint(1, Control::new(2000.0, 0.0), 2.1, &mut out)
        .expect("known");
    assert_eq!(setpoints(&out), 1);
}

#[test]
fn timesync_measures_the_delay_dates_telemetry_and_stamps_setpoints() {
    use mavlink::dialects::common::TIMESYNC_DATA;
    let mut p = protocol();
    let mut out = Vec::new();
    // The vehicle's clock reads mission time - 3 s; the link takes 0.2 s each way.
    let vehicle_s = |mission: f64| mission - 3.0;
    p.tick(10.0, &mut out);
    let ts1 = *timesync_requests(&out).first().expect("a TIMESYNC request");
    assert_eq!(ts1, 10_000_000_000);
    // A forged reply (to no request of ours) is ignored; the real one counts.
    let reply = |ts1: i64, at: f64| {
        let tc1 = (vehicle_s(at - 0.2) * 1e9) as i64;
        frame(1, MavMessage::TIMESYNC(TIMESYNC_DATA { tc1, ts1 }))
    };
    p.on_frame(0, "l", &reply(9_000_000_000, 10.4), 10.4, &mut out);
    assert_eq!(p.latency_s(1), 0.0, "no sample from a forged reply");
    p.on_frame(0, "l", &reply(ts1, 10.4), 10.4, &mut out);
    assert!((p.latency_s(1) - 0.2).abs() < 1e-9, "{}", p.latency_s(1));
    // A fix taken at mission 10.5 (vehicle 7.5 s) arrives at 10.7: dated 10.5.
    out.clear();
    p.on_frame(0, "l", &frame(1, position(7500)), 10.7, &mut out);
    let tel = events(&out)
        .iter()
        .find_map(|e| match e {
            LinkEvent::Telemetry(t) => Some(*t),
            _ => None,
        })
        .expect("telemetry");
    assert!((tel.time_s - 10.5).abs() < 1e-6, "{}", tel.time_s);
    // A setpoint sent at 10.8 is stamped with the vehicle time it takes effect: 7.8 + 0.2.
    out.clear();
    p.set_setpoint(1, Control::new(3000.0, 0.1), 10.8, &mut out)
        .expect("setpoint");
    let stamp = out
        .iter()
        .find_map(|o| match o {
            Output::Send { out, .. } => match &out.msg {
                MavMessage::SET_ATTITUDE_TARGET(s) => Some(s.time_boot_ms),
                _ => None,
            },
            _ => None,
        })
        .expect("a setpoint");
    assert_eq!(stamp, 8000);
}
