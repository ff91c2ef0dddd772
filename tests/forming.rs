//! Forming the V from a loiter with the ArduPlane mission's model and controller
//! (`configs/mission_ardupilot_5.toml`), offline: `wingman plan`'s loop with the model as the
//! plant. Five planes in a line abreast 120 m apart East to West, as the ArduPlane SITL rig
//! launches them, all on the same loiter heading, the leader commanded North. On a heading of
//! 75 degrees the outer right wingman starts 240 m to the leader's right flying away from its
//! slot, and must turn round; with a 3 s prediction the planner alone takes the long way. The
//! approach term (`[controller] approach_weight`, which the mission leaves off: on ArduPlane
//! SITL it did not help, see the README) turns it the short way here.

use std::path::PathBuf;

use wingman::config::{FleetSection, PlanConfig};
use wingman::mission::MissionConfig;
use wingman::record::RunRecord;

fn mission() -> MissionConfig {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    MissionConfig::load(&root.join("configs/mission_ardupilot_5.toml")).expect("shipped config")
}

/// The mission's planner from the line abreast on `heading_deg`, at 24.3 m/s (the loiter's
/// ground speed in the SITL flights).
fn form(m: &MissionConfig, heading_deg: f64) -> RunRecord {
    let leader = m.index_of(m.formation.leader).expect("the leader flies");
    let cfg = PlanConfig {
        aircraft: m.aircraft,
        controller: m.controller.clone(),
        solver: m.solver.clone(),
        tolerance: m.tolerance.clone(),
        leader: m.leader.clone(),
        fleet: FleetSection {
            leader: leader + 1,
            initial_states: (0..m.vehicles.len())
                .map(|i| {
                    let east_m = 120.0 * (i as f64 - leader as f64);
                    [24.3, heading_deg.to_radians(), 0.0, east_m]
                })
                .collect(),
            slots: m.slots().expect("the mission's V"),
            stop_when_reached: true,
            assignment: m.formation.assignment,
        },
    };
    wingman::plan::run(&cfg, &mut |_| {}).expect("plan runs")
}

/// The mission with the approach term: 3000 per m beyond 100 m.
fn with_approach(m: &MissionConfig) -> MissionConfig {
    let mut on = m.clone();
    on.controller.approach_weight = 3000.0;
    on.controller.approach_radius_m = 100.0;
    on
}

/// With the approach term the V is reached within 40 horizons, no pair below Dsafe; without
/// it (printed, not asserted) this start took 63.
#[test]
fn a_wingman_flying_away_from_its_slot_turns_round_the_short_way() {
    let m = mission();
    let mut off = m.clone();
    off.controller.approach_weight = 0.0;
    let with = form(&with_approach(&m), 75.0);
    let without = form(&off, 75.0);
    let closest = |r: &RunRecord| {
        r.horizons
            .iter()
            .map(|h| h.min_pair_m)
            .fold(f64::INFINITY, f64::min)
    };
    eprintln!(
        "V from a line abreast on 75 degrees: reached after {:?} horizons with the approach \
         term (closest pair {:.1} m), {:?} without ({:.1} m)",
        with.horizons_to_reach,
        closest(&with),
        without.horizons_to_reach,
        closest(&without),
    );
    assert!(
        with.reached,
        "not reached in {} horizons",
        with.horizons.len()
    );
    let n = with.horizons_to_reach.expect("reached");
    assert!(n <= 40, "the V after {n} horizons");
    assert!(
        closest(&with) >= m.controller.d_safe_m,
        "a pair at {:.1} m",
        closest(&with)
    );
}

/// Every loiter heading in steps of 15 degrees, with the approach term and without, printed
/// (slow, about five minutes: `cargo test --release --test forming -- --ignored --nocapture`).
/// Asserts only what holds for every heading with it: reached within 60 horizons (the SITL
/// test's 60 s), no pair below Dsafe.
#[test]
#[ignore = "slow: every loiter heading, both ways"]
fn forming_from_every_loiter_heading() {
    let m = mission();
    let on = with_approach(&m);
    let mut off = m.clone();
    off.controller.approach_weight = 0.0;
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for heading in (0..360).step_by(15) {
        let (a, b) = (form(&on, heading as f64), form(&off, heading as f64));
        let closest = a
            .horizons
            .iter()
            .map(|h| h.min_pair_m)
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "heading {heading:3} deg: the V after {:?} horizons with the approach term, {:?} \
             without; closest pair with it {closest:.1} m",
            a.horizons_to_reach, b.horizons_to_reach
        );
        assert!(closest >= m.controller.d_safe_m, "heading {heading}");
        with.push(a.horizons_to_reach.unwrap_or(usize::MAX));
        without.push(b.horizons_to_reach.unwrap_or(usize::MAX));
    }
    let summary = |v: &mut Vec<usize>| {
        v.sort_unstable();
        (v[v.len() / 2], v[v.len() - 1])
    };
    let (w, wo) = (summary(&mut with), summary(&mut without));
    eprintln!("median and slowest: {w:?} with the approach term, {wo:?} without");
    assert!(
        w.1 <= 60,
        "slowest with the approach term: {} horizons",
        w.1
    );
}
