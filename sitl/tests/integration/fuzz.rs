//! Fuzzing the fake autopilot's receive path with the seeded inputs of
//! `tests/common/mutate.rs` (shared with the companion's harness): random datagrams and mutated
//! valid commands and setpoints (bit flips, truncation, splicing, length and flag bytes, NaN /
//! infinite / extreme fields with valid CRCs, junk signatures).
//!
//! - `parser_and_vehicle_survive_fuzzed_input`: the parser (each datagram alone, and the same
//!   bytes as one stream in random chunks) holds back less than a frame; every message it yields
//!   goes to the simulation, whose true state stays finite and roll within its limit (the
//!   paper's constant-drag model has no top speed: full thrust for an hour is 10 km/s);
//!   with a signing key not one fuzzed input yields a message.
//! - `running_vehicle_survives_fuzzed_datagrams`: the same over real loopback UDP into a running
//!   fleet; afterwards the vehicle still answers a command, its state is finite, and its
//!   warnings stayed a handful per interval.
//!
//! `WINGMAN_FUZZ_CASES=N` (default 50 000 in process, a tenth of that over the socket) and
//! `WINGMAN_FUZZ_SEED` set the budget and the seed.

#[path = "../../../tests/common/mutate.rs"]
mod mutate;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::common::{
    MavCmd, MavMessage, MavModeFlag, MavResult, COMMAND_INT_DATA, COMMAND_LONG_DATA,
};
use mavlink::MavHeader;
use rand::Rng;
use wingman_common::SigningKey;
use wingman_sitl::frame::{FrameParser, Parsed};
use wingman_sitl::setpoint::quaternion_from_euler;
use wingman_sitl::signing::VehicleSigning;
use wingman_sitl::sim::VehicleSim;
use wingman_sitl::FleetConfig;

use crate::common::{addr_of, attitude_target, command_long, config, gcs_heartbeat, start, Client};

const MAX_FRAME: usize = 280;

fn gcs(seq: u8) -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    }
}

fn v2(seq: u8, m: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    let _ = mavlink::write_v2_msg(&mut v, gcs(seq), m);
    v
}

fn v1(seq: u8, m: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    let _ = mavlink::write_v1_msg(&mut v, gcs(seq), m);
    v
}

/// Valid frames to vehicle 1: what the mutations start from.
#[allow(deprecated)] // SET_MODE: still sent by some ground stations
fn corpus() -> Vec<Vec<u8>> {
    let base = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
    let mode = |m: f32| {
        command_long(
            1,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [base, m, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    let q = quaternion_from_euler(0.4, 0.0, 0.0);
    let mut msgs = vec![
        gcs_heartbeat(),
        mode(2.0),
        mode(1.0),
        command_long(
            1,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        command_long(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [33.0, 1e5, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        command_long(
            1,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            target_system: 1,
            target_component: 1,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            ..Default::default()
        }),
        MavMessage::SET_MODE(mavlink::dialects::common::SET_MODE_DATA {
            custom_mode: 2,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        }),
    ];
    for mask in [0u8, 7, 0x40, 0x80, 0x86] {
        msgs.push(attitude_target(1, q, 0.5, mask));
        msgs.push(attitude_target(0, q, 0.9, mask));
    }
    let mut c: Vec<Vec<u8>> = msgs
        .iter()
        .enumerate()
        .map(|(i, m)| v2(i as u8, m))
        .collect();
    c.push(v1(1, &attitude_target(1, q, 0.5, 0)));
    c.push(v1(2, &mode(2.0)));
    // A COMMAND_LONG with a command id outside MAV_CMD.
    let mut unknown = v2(
        3,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    let at = 10 + 28;
    if unknown.len() > at + 2 {
        unknown[at..at + 2].copy_from_slice(&60_000u16.to_le_bytes());
        mutate::fix_crc(&mut unknown);
    }
    c.push(unknown);
    c
}

fn fleet_config() -> FleetConfig {
    config(2, 20.0, [20.0, 0.0, 0.0, 0.0], "")
}

fn check_state(sim: &VehicleSim, roll_max: f64, context: &str) {
    let t = sim.true_state();
    assert!(
        [t.v_mps, t.psi_rad, t.x_m, t.y_m, t.roll_rad, t.thrust_n]
            .iter()
            .all(|x| x.is_finite())
            && t.roll_rad.abs() <= roll_max + 1e-9
            && t.v_mps > 0.0,
        "{context}: {t:?}"
    );
}

#[test]
fn parser_and_vehicle_survive_fuzzed_input() {
    let cases = mutate::cases(50_000);
    let seed = mutate::seed(18);
    let cfg = fleet_config();
    let roll_max = cfg.aircraft.roll_max_rad;
    let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
    let mut m = mutate::Mutator::new(seed, corpus());
    let key = SigningKey::from_bytes([0x33; 32]);
    let signing = Arc::new(VehicleSigning::new(&key, 0));
    let mut stream = FrameParser::new();
    let (mut messages, mut bad, mut t) = (0u64, 0u64, 0.0);
    let mut replies = Vec::new();
    for case in 0..cases {
        let d = m.datagram();
        let mut out = Vec::new();
        let mut p = FrameParser::new();
        p.push(&d, &mut out);
        p.finish(&mut out);
        assert_eq!(p.pending(), 0, "case {case}");
        // The same bytes as a stream, in random chunks.
        let mut i = 0;
        let mut streamed = Vec::new();
        while i < d.len() {
            let n = m.rng().random_range(1..=d.len() - i);
            stream.push(&d[i..i + n], &mut streamed);
            i += n;
            assert!(
                stream.pending() < MAX_FRAME,
                "case {case}: {}",
                stream.pending()
            );
        }
        // With a key, nothing unsigned (or signed with junk) gets through.
        let mut signed = FrameParser::with_signing(Some(Arc::clone(&signing)));
        let mut sout = Vec::new();
        signed.push(&d, &mut sout);
        signed.finish(&mut sout);
        assert!(
            sout.iter().all(|p| !matches!(p, Parsed::Message(..))),
            "case {case}: an unsigned frame passed signing: {d:02x?}"
        );
        for p in out {
            match p {
                Parsed::Message(h, msg) => {
                    messages += 1;
                    replies.clear();
                    sim.handle(&h, &msg, &mut replies);
                }
                Parsed::Bad => bad += 1,
                _ => {}
            }
        }
        t += 0.01;
        sim.advance_to(t);
        check_state(&sim, roll_max, &format!("case {case}"));
    }
    let st = sim.stats();
    eprintln!(
        "sitl fuzz (seed {seed}): {cases} datagrams, {messages} messages, {bad} bad candidates, \
         {} setpoints accepted / {} rejected, {} commands, over {t:.0} simulated s",
        st.setpoints_accepted, st.setpoints_rejected, st.commands
    );
    assert!(
        messages > cases / 4,
        "the mutations rarely reach the vehicle"
    );
    assert!(
        st.setpoints_accepted > 0 && st.setpoints_rejected > 0,
        "{st:?}"
    );
}

#[test]
fn running_vehicle_survives_fuzzed_datagrams() {
    let cases = mutate::cases(50_000) / 10;
    let seed = mutate::seed(19);
    let lines = Arc::new(AtomicUsize::new(0));
    let writer = mutate::Lines(Arc::clone(&lines));
    let subscriber = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::WARN)
        .with_writer(move || writer.clone())
        .finish();
    // One thread: the fleet's tasks log to this subscriber.
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => panic!("runtime: {e}"),
    };
    let (sim_s, stats) = tracing::subscriber::with_default(subscriber, || {
        rt.block_on(async {
            let fleet = start(fleet_config()).await;
            let mut c = Client::connect(addr_of(&fleet, 1)).await;
            let mut m = mutate::Mutator::new(seed, corpus());
            for i in 0..cases {
                c.send_raw(&m.datagram()).await;
                if i % 64 == 0 {
                    tokio::task::yield_now().await;
                }
            }
            // Not stalled: it still answers, and its state is sane.
            // A command the corpus never holds, so its ack cannot be an earlier one's.
            let probe = MavCmd::MAV_CMD_NAV_LOITER_UNLIM;
            c.send(&command_long(1, probe, [0.0; 7])).await;
            let r = c
                .wait_for(Duration::from_secs(5), |_, msg| match msg {
                    MavMessage::COMMAND_ACK(a) if a.command == probe => Some(a.result),
                    _ => None,
                })
                .await;
            assert_eq!(
                r,
                Some(MavResult::MAV_RESULT_UNSUPPORTED),
                "no answer after the fuzz"
            );
            let st = fleet.stats(1).unwrap_or_default();
            let t = fleet.true_state(1);
            assert!(
                t.is_some_and(|t| [t.v_mps, t.x_m, t.y_m, t.roll_rad, t.thrust_n]
                    .iter()
                    .all(|x| x.is_finite())),
                "{t:?}"
            );
            let sim_s = fleet.sim_time_s();
            fleet.shutdown().await;
            (sim_s, st)
        })
    });
    let warned = lines.load(Ordering::Relaxed);
    eprintln!(
        "sitl socket fuzz (seed {seed}): {cases} datagrams, {} bad, {} messages, {} setpoints \
         rejected, {warned} warning lines over {sim_s:.0} simulated s",
        stats.frames_bad, stats.messages_in, stats.setpoints_rejected
    );
    assert!(stats.messages_in > cases / 10, "{stats:?}");
    // 5 lines per kind per 10 simulated s, not one per bad setpoint.
    let budget = 2 * 5 * (sim_s / 10.0 + 1.0) as usize + 8;
    assert!(
        warned <= budget && (stats.setpoints_rejected as usize) > warned,
        "{warned} warning lines, {} rejected setpoints (budget {budget})",
        stats.setpoints_rejected
    );
}
