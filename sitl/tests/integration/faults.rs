//! Fault injection from the config: a scheduled loss window (`lost_at_s` .. `resume_at_s`),
//! latency (each way, simulated seconds) and dropping every outgoing frame.

use std::time::Duration;

use mavlink::dialects::common::{MavCmd, MavMessage, MavResult};
use wingman_sitl::FleetConfig;

use crate::common::{addr_of, start, Client};

fn one_vehicle(faults: &str) -> FleetConfig {
    let s = format!(
        "speedup = 10.0\n[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n\
         [[vehicle]]\nsys_id = 1\nstate = [15.0, 0.0, 0.0, 0.0]\n[vehicle.faults]\n{faults}\n"
    );
    FleetConfig::from_toml_str(&s).unwrap_or_else(|e| panic!("{e}"))
}

#[tokio::test]
async fn scheduled_loss_window_silences_then_resumes() {
    let fleet = start(one_vehicle("lost_at_s = 2.0\nresume_at_s = 4.0")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    let mut last_before = 0;
    let mut first_after = None;
    while first_after.is_none() {
        let Some((_, m)) = c.recv(Duration::from_secs(2)).await else {
            panic!("no telemetry")
        };
        if let MavMessage::ATTITUDE(a) = m {
            if a.time_boot_ms < 3000 {
                last_before = a.time_boot_ms;
            } else {
                first_after = Some(a.time_boot_ms);
            }
        }
    }
    assert!(
        (1900..2000).contains(&last_before),
        "last before loss at {last_before} ms"
    );
    assert!(
        first_after.is_some_and(|t| (4000..4100).contains(&t)),
        "first after resume {first_after:?}"
    );
    fleet.shutdown().await;
}

#[tokio::test]
async fn latency_delays_both_ways() {
    let fleet = start(one_vehicle("latency_s = 0.5")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert!(c.recv(Duration::from_secs(2)).await.is_some());
    let t0 = fleet.sim_time_s();
    assert_eq!(
        c.command(1, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]).await,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    let rtt = fleet.sim_time_s() - t0;
    assert!(
        (0.95..1.3).contains(&rtt),
        "round trip {rtt} s sim, expected 1.0"
    );
    fleet.shutdown().await;
}

#[tokio::test]
async fn dropping_everything_out_means_silence() {
    let fleet = start(one_vehicle("drop_out_fraction = 1.0")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    assert!(c.recv(Duration::from_millis(500)).await.is_none());
    let st = fleet.stats(1).unwrap_or_default();
    assert!(st.dropped_out > 50 && st.frames_out == 0, "{st:?}");
    fleet.shutdown().await;
}

#[tokio::test]
async fn jitter_duplicates_and_reorders_each_way() {
    let fleet = start(one_vehicle(
        "latency_s = 0.1\njitter_s = 0.05\nduplicate_fraction = 0.3\nreorder_fraction = 0.3\nreorder_delay_s = 0.2",
    ))
    .await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    let (mut seen, mut dups, mut back, mut last) = (Vec::new(), 0, 0, 0u32);
    while seen.len() < 200 {
        let Some((_, m)) = c.recv(Duration::from_secs(2)).await else {
            panic!("no telemetry")
        };
        if let MavMessage::ATTITUDE(a) = m {
            if seen.contains(&a.time_boot_ms) {
                dups += 1;
            } else if a.time_boot_ms < last {
                back += 1;
            }
            last = last.max(a.time_boot_ms);
            seen.push(a.time_boot_ms);
        }
    }
    assert!((30..90).contains(&dups), "{dups} duplicates of 200");
    assert!(back >= 20, "only {back} of 200 arrived out of order");
    // Incoming: commands are duplicated too (two acks for some of them).
    let st0 = fleet.stats(1).unwrap_or_default();
    for _ in 0..20 {
        c.command(1, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]).await;
    }
    // The duplicates come up to latency + jitter + reorder delay later: wait for them (a
    // loaded machine can delay them further), giving up after a few seconds.
    let mut st = fleet.stats(1).unwrap_or_default();
    for _ in 0..50 {
        if st.commands - st0.commands > 20 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        st = fleet.stats(1).unwrap_or_default();
    }
    assert!(st.commands - st0.commands > 20, "{st:?}");
    fleet.shutdown().await;
}

#[test]
fn fault_ranges_are_checked_by_name() {
    for (toml, field) in [
        (
            "latency_s = 0.1\njitter_s = 0.2",
            "vehicle[0].faults.jitter_s",
        ),
        (
            "duplicate_fraction = -0.1",
            "vehicle[0].faults.duplicate_fraction",
        ),
        (
            "reorder_fraction = 2.0",
            "vehicle[0].faults.reorder_fraction",
        ),
        ("reorder_delay_s = 1e9", "vehicle[0].faults.reorder_delay_s"),
    ] {
        let s = format!(
            "[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n\
             [[vehicle]]\nsys_id = 1\nstate = [15.0, 0.0, 0.0, 0.0]\n[vehicle.faults]\n{toml}\n"
        );
        let e = FleetConfig::from_toml_str(&s).expect_err(toml).to_string();
        assert!(e.contains(field), "{toml}: {e}");
    }
}
