//! Forming the V from a loiter with the ArduPlane mission's model and controller
//! (`configs/mission_ardupilot_5.toml`), offline: `wingman plan`'s loop with the model as the
//! plant. Five planes in a line abreast 120 m apart East to West, as the ArduPlane SITL rig
//! launches them, all on the same loiter heading, the leader commanded North. On a heading of
//! 75 degrees the outer right wingman starts 240 m to the leader's right flying away from its
//! slot, and must turn round; with a 3 s prediction alone the planner takes the long way. The
//! rollout (`[controller] rollout_steps`: each wingman's flight continued by a plain guidance
//! law while forming) turns it the short way, and so does the approach term
//! (`approach_weight`). The mission leaves both off (on ArduPlane SITL the approach term did
//! not help, and the rollout formed sooner but came closer; see the README).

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

/// The mission with a rollout of 30 horizons (radius 60 m) while forming.
fn with_rollout(m: &MissionConfig) -> MissionConfig {
    let mut on = m.clone();
    on.controller.rollout_steps = 30;
    on
}

/// The mission with the approach term (3000 per m beyond 100 m).
fn with_approach(m: &MissionConfig) -> MissionConfig {
    let mut on = m.clone();
    on.controller.approach_weight = 3000.0;
    on.controller.approach_radius_m = 100.0;
    on
}

fn closest(r: &RunRecord) -> f64 {
    r.horizons
        .iter()
        .map(|h| h.min_pair_m)
        .fold(f64::INFINITY, f64::min)
}

/// The V within 40 horizons with no pair below Dsafe.
fn assert_formed(m: &MissionConfig, r: &RunRecord, what: &str) {
    let n = r.horizons_to_reach;
    assert!(
        n.is_some_and(|n| n <= 40),
        "{what}: the V after {n:?} horizons"
    );
    let c = closest(r);
    assert!(c >= m.controller.d_safe_m, "{what}: a pair at {c:.1} m");
}

/// With the rollout, and with the approach term instead, the V is reached within 40 horizons,
/// no pair below Dsafe; with neither (the mission as shipped; printed, not asserted) this
/// start took 63.
#[test]
fn a_wingman_flying_away_from_its_slot_turns_round_the_short_way() {
    let m = mission();
    assert_eq!(
        m.controller.rollout_steps, 0,
        "the mission leaves the rollout off"
    );
    let rollout = form(&with_rollout(&m), 75.0);
    let approach = form(&with_approach(&m), 75.0);
    let neither = form(&m, 75.0);
    eprintln!(
        "V from a line abreast on 75 degrees: reached after {:?} horizons with the rollout \
         (closest pair {:.1} m), {:?} with the approach term instead ({:.1} m), {:?} with \
         neither ({:.1} m)",
        rollout.horizons_to_reach,
        closest(&rollout),
        approach.horizons_to_reach,
        closest(&approach),
        neither.horizons_to_reach,
        closest(&neither),
    );
    assert_formed(&m, &rollout, "with the rollout");
    assert_formed(&m, &approach, "with the approach term");
}

/// Every loiter heading in steps of 15 degrees, the mission with a rollout and without,
/// printed (slow, about five minutes: `cargo test --release --test forming -- --ignored
/// --nocapture`). Asserts only what holds for every heading with it: reached within 60
/// horizons (the SITL test's 60 s), no pair below Dsafe.
#[test]
#[ignore = "slow: every loiter heading, both ways"]
fn forming_from_every_loiter_heading() {
    let m = mission();
    let on = with_rollout(&m);
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for heading in (0..360).step_by(15) {
        let (a, b) = (form(&on, heading as f64), form(&m, heading as f64));
        let c = closest(&a);
        eprintln!(
            "heading {heading:3} deg: the V after {:?} horizons with the rollout, {:?} \
             without; closest pair with it {c:.1} m",
            a.horizons_to_reach, b.horizons_to_reach
        );
        assert!(c >= m.controller.d_safe_m, "heading {heading}");
        with.push(a.horizons_to_reach.unwrap_or(usize::MAX));
        without.push(b.horizons_to_reach.unwrap_or(usize::MAX));
    }
    let summary = |v: &mut Vec<usize>| {
        v.sort_unstable();
        (v[v.len() / 2], v[v.len() - 1])
    };
    let (w, wo) = (summary(&mut with), summary(&mut without));
    eprintln!("median and slowest: {w:?} with the rollout, {wo:?} without");
    assert!(w.1 <= 60, "slowest with the rollout: {} horizons", w.1);
}
