//! Control ownership against the bundled fleet, over real loopback UDP in lock-step simulated
//! time: lost vehicles (never commanded after detection, kept clear of on their tracks), an
//! autopilot reboot (GUIDED regained, the formation re-forms), a mode change by another ground
//! station (obeyed, never overridden, the verdict says so) and telemetry that resumes after a
//! fallback to CRUISE (GUIDED regained, no setpoint sent into CRUISE), and a lost vehicle
//! whose track a wingman's slot crosses (kept at Dsafe as an obstacle, flown through without
//! one). The fleet's faults are
//! its own scheduled ones (`wingman_sitl::faults`); every number is the simulator's ground truth
//! or its counters.

mod common;
use common::root;

use std::collections::BTreeMap;
use std::time::Duration;

use wingman::companion::{self, RunOptions};
use wingman::mission::MissionConfig;
use wingman::record::RunRecord;
use wingman::verdict::Verdict;
use wingman_sitl::faults::{FaultMode, ModeChange};
use wingman_sitl::{Fleet, FleetConfig, Mode, VehicleStats};

const SPEEDUP: f64 = 5.0;

/// The paper's fleet with `faults` applied to its config, and the pacer of the lock-step clock.
async fn start_fleet(faults: impl FnOnce(&mut FleetConfig)) -> Fleet {
    let mut cfg =
        FleetConfig::from_file(root().join("configs/fleet_paper_exp1.toml")).expect("fleet config");
    cfg.speedup = SPEEDUP;
    faults(&mut cfg);
    tokio::spawn(wingman_common::pace(
        wingman_common::ScaledClock::starting_now(1.0),
        wingman_common::PACE_STEP_S,
    ));
    wingman_sitl::spawn(cfg).await.expect("fleet starts")
}

fn vehicle(cfg: &mut FleetConfig, sys: u8) -> &mut wingman_sitl::config::VehicleConfig {
    cfg.vehicles
        .iter_mut()
        .find(|v| v.sys_id == sys)
        .expect("vehicle in fleet")
}

fn mission(fleet: &Fleet, max_horizons: usize) -> MissionConfig {
    let mut m = MissionConfig::load(&root().join("configs/mission_paper_exp1.toml"))
        .expect("mission config");
    m.mission.time_scale = SPEEDUP;
    m.tolerance.max_horizons = max_horizons;
    m.mission.handback_mode = None;
    // Two prediction steps (p = 2), where the paper has one: with p = 1 a plan looks one
    // horizon (1 s) ahead, and at the paper's 2 m/s with banks of up to 60 degrees that is too
    // little to keep clear of a vehicle that stops hearing us in the middle of a turn: over
    // seeds 1 to 8, 26 of the 40 seed-test pairs of this file's first five tests passed with
    // p = 1 and 39 with p = 2, and the loss-time sweep came as close as 1.73 m with p = 1
    // (measured with the shadows of `wingman::obstacle`). The seed is fixed so that a run
    // repeats; `WINGMAN_TEST_SEED` runs them with another.
    m.controller.prediction_steps = 2;
    m.solver.seed = match std::env::var("WINGMAN_TEST_SEED") {
        Ok(s) => s.parse().expect("WINGMAN_TEST_SEED is a number"),
        Err(_) => 6,
    };
    for (sys, addr) in fleet.endpoints() {
        let v = m
            .vehicles
            .iter_mut()
            .find(|v| v.sys_id == sys)
            .expect("vehicle in mission");
        v.connection = format!("udpout:{addr}");
    }
    m
}

/// Each vehicle's true position and mode at one instant.
type Positions = BTreeMap<u8, (f64, f64, Mode)>;

/// What the watcher saw, sampled every 10 ms of simulated time.
#[derive(Default)]
struct Seen {
    /// (sim time, sys id -> (x, y, mode)).
    samples: Vec<(f64, Positions)>,
    /// (sim time, sys id -> counters).
    stats: Vec<(f64, BTreeMap<u8, VehicleStats>)>,
}

impl Seen {
    /// The smallest true distance from `a` to any other vehicle in `[from, to)`.
    fn closest_to(&self, a: u8, from: f64, to: f64) -> f64 {
        let mut m = f64::INFINITY;
        for (t, s) in &self.samples {
            if *t < from || *t >= to {
                continue;
            }
            let Some(&(xa, ya, _)) = s.get(&a) else {
                continue;
            };
            for (&b, &(xb, yb, _)) in s {
                if b != a {
                    m = m.min((xa - xb).hypot(ya - yb));
                }
            }
        }
        m
    }

    /// The smallest true distance of any pair with at least one of `of` in it, over `[from, to)`.
    fn closest_pair(&self, of: &[u8], from: f64, to: f64) -> f64 {
        of.iter()
            .map(|&a| self.closest_to(a, from, to))
            .fold(f64::INFINITY, f64::min)
    }

    /// Counters of `sys` at the first sample at or after `t`.
    fn stats_at(&self, sys: u8, t: f64) -> VehicleStats {
        self.stats
            .iter()
            .find(|(s, _)| *s >= t)
            .or(self.stats.last())
            .and_then(|(_, m)| m.get(&sys).copied())
            .expect("stats sampled")
    }

    /// The first sample time at or after `from` at which `sys` is in `mode`.
    fn first_in(&self, sys: u8, mode: Mode, from: f64) -> Option<f64> {
        self.samples
            .iter()
            .find(|(t, s)| *t >= from && s.get(&sys).is_some_and(|v| v.2 == mode))
            .map(|(t, _)| *t)
    }

    /// `sys` was in `mode` at every sample from `from` on.
    fn always_in(&self, sys: u8, mode: Mode, from: f64) -> bool {
        self.samples
            .iter()
            .filter(|(t, _)| *t >= from)
            .all(|(_, s)| s.get(&sys).is_some_and(|v| v.2 == mode))
    }
}

/// Fly `m` against `fleet`, watching the ground truth; the record and what was seen.
async fn fly(fleet: &Fleet, m: MissionConfig) -> (RunRecord, Seen) {
    let seen = std::cell::RefCell::new(Seen::default());
    let watch = async {
        loop {
            let t = fleet.sim_time_s();
            let states = fleet
                .true_states()
                .into_iter()
                .map(|(id, s)| (id, (s.x_m, s.y_m, s.mode)))
                .collect();
            let stats = fleet
                .endpoints()
                .iter()
                .filter_map(|(id, _)| fleet.stats(*id).map(|s| (*id, s)))
                .collect();
            {
                let mut w = seen.borrow_mut();
                w.samples.push((t, states));
                w.stats.push((t, stats));
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    };
    let run = companion::run(
        m,
        RunOptions {
            keep_in_memory: true,
            ..RunOptions::default()
        },
        std::future::pending(),
    );
    let record = tokio::select! {
        r = run => r.expect("the companion flies"),
        _ = watch => unreachable!(),
    };
    (record, seen.into_inner())
}

/// Horizons whose record leaves out fleet index `i`.
fn left_out(r: &RunRecord, i: usize) -> Vec<usize> {
    r.horizons
        .iter()
        .filter(|h| h.excluded.contains(&i))
        .map(|h| h.k)
        .collect()
}

/// What a flight that loses wingmen 1 and 5 at one time and the leader 3 four seconds later
/// showed.
struct Losses {
    lost_wingmen_at: f64,
    lost_leader_at: f64,
    m: MissionConfig,
    record: RunRecord,
    /// (sys id, setpoints it received after its loss was detected).
    after_detection: Vec<(u8, u64)>,
    /// (sys id, setpoints it received at the hand-back).
    hand_back: Vec<(u8, u64)>,
    /// Closest true distance from 2 or 4 to any vehicle (the lost ones' actual tracks too).
    closest_live: f64,
    closest_all: f64,
}

async fn lose_two_wingmen_then_the_leader(lost_wingmen_at: f64) -> Losses {
    let lost_leader_at = lost_wingmen_at + 4.0;
    let fleet = start_fleet(|c| {
        for s in [1, 5] {
            vehicle(c, s).faults.lost_at_s = Some(lost_wingmen_at);
        }
        vehicle(c, 3).faults.lost_at_s = Some(lost_leader_at);
    })
    .await;
    let m = mission(&fleet, 14);
    let timeout = m.link.telemetry_timeout_s;
    let (record, seen) = fly(&fleet, m.clone()).await;
    let end = seen.samples.last().map_or(0.0, |s| s.0);
    // The flight ends with the last horizon; then comes the hand-back (mission and simulated
    // time start within milliseconds of each other).
    let flown = record.horizons.last().map_or(0.0, |h| h.t_start_s) + 1.0 - 0.05;
    // Detected within the telemetry timeout (+ one setpoint period): nothing reaches them after,
    // until the hand-back tries its one last setpoint on every vehicle it held.
    let mut after_detection = Vec::new();
    let mut hand_back = Vec::new();
    for (s, at) in [
        (1, lost_wingmen_at),
        (5, lost_wingmen_at),
        (3, lost_leader_at),
    ] {
        let detected = at + timeout + 0.2;
        let n = |t| seen.stats_at(s, t).setpoints_received;
        after_detection.push((s, n(flown) - n(detected)));
        hand_back.push((s, n(end) - n(flown)));
    }
    let closest_live = seen.closest_pair(&[2, 4], 0.0, end);
    let closest_all = seen.closest_pair(&[1, 2, 3, 4, 5], 0.0, end);
    fleet.shutdown().await;
    Losses {
        lost_wingmen_at,
        lost_leader_at,
        m,
        record,
        after_detection,
        hand_back,
        closest_live,
        closest_all,
    }
}

#[tokio::test(start_paused = true)]
async fn two_wingmen_lost_then_the_leader_are_never_commanded_and_kept_clear_of() {
    let l = lose_two_wingmen_then_the_leader(3.0).await;
    let (m, record) = (&l.m, &l.record);
    let (lost_wingmen_at, lost_leader_at) = (l.lost_wingmen_at, l.lost_leader_at);
    let (after_detection, hand_back) = (&l.after_detection, &l.hand_back);
    let (closest_live, closest_all) = (l.closest_live, l.closest_all);
    let timeout = m.link.telemetry_timeout_s;
    let last = record.horizons.last().expect("horizons");
    let leader_after = record
        .horizons
        .iter()
        .filter(|h| h.t_start_s > lost_leader_at + timeout + 1.0)
        .map(|h| h.leader)
        .collect::<Vec<_>>();
    eprintln!(
        "lost 1, 5 at {lost_wingmen_at} s and 3 at {lost_leader_at} s: setpoints received after detection {after_detection:?}, at the hand-back {hand_back:?}; \
         closest true distance from 2 or 4 to any vehicle (lost ones' actual tracks included) {closest_live:.2} m, any pair {closest_all:.2} m; \
         left out: 1 {:?}, 3 {:?}; leaders after the leader's loss {leader_after:?}; verdict: {}",
        left_out(record, 0),
        left_out(record, 2),
        record.verdict
    );
    assert!(
        after_detection.iter().all(|&(_, n)| n == 0),
        "{after_detection:?}"
    );
    assert!(
        hand_back.iter().all(|&(_, n)| n == 1),
        "hand-back to stale vehicles: {hand_back:?}"
    );
    assert!(
        closest_live >= m.controller.d_safe_m,
        "a live vehicle came within {closest_live:.2} m of another (Dsafe {})",
        m.controller.d_safe_m
    );
    assert!(
        !leader_after.is_empty() && leader_after.iter().all(|&l| l == 1),
        "sys 2 (fleet index 1) leads once 3 is lost: {leader_after:?}"
    );
    assert_eq!(last.excluded, vec![0, 2, 4]);
    assert!(
        matches!(record.outcome, Verdict::Incomplete { missing: 3, .. }),
        "{:?}",
        record.outcome
    );
    assert_ne!(
        record.outcome.exit_code(),
        0,
        "three vehicles lost cannot exit 0"
    );
    assert!(record.verdict.contains("sys 1") && record.verdict.contains("sys 5"));
}

/// The same losses at any time of the flight, from before the V is formed to after: a loss
/// just before a horizon starts goes unseen through that horizon, so this is where the
/// prediction of a vehicle that stopped hearing us (its shadows) matters.
#[tokio::test(start_paused = true)]
async fn losses_at_any_time_keep_the_survivors_clear() {
    let mut closest = Vec::new();
    let mut d_safe = 0.0;
    for tenth in (5..=60).step_by(5) {
        let l = lose_two_wingmen_then_the_leader(f64::from(tenth) / 10.0).await;
        closest.push((l.lost_wingmen_at, l.closest_live));
        d_safe = l.m.controller.d_safe_m;
        assert!(
            l.after_detection.iter().all(|&(_, n)| n == 0),
            "lost at {} s: {:?}",
            l.lost_wingmen_at,
            l.after_detection
        );
    }
    let line: Vec<String> = closest
        .iter()
        .map(|(t, d)| format!("{t} s: {d:.2} m"))
        .collect();
    eprintln!(
        "wingmen lost at (leader 4 s later): closest true distance of a survivor to any vehicle {}",
        line.join(", ")
    );
    assert!(
        closest.iter().all(|&(_, d)| d >= d_safe),
        "below Dsafe {d_safe} m: {line:?}"
    );
}

/// Horizons from the first whose start is at or after `t` until one ends with every vehicle
/// in it and within `tol_m` of its slot.
fn horizons_to_reform(r: &RunRecord, t: f64, tol_m: f64) -> Option<usize> {
    let from = r.horizons.iter().position(|h| h.t_start_s >= t)?;
    r.horizons[from..]
        .iter()
        .position(|h| h.excluded.is_empty() && h.max_slot_error_m <= tol_m)
        .map(|n| n + 1)
}

#[tokio::test(start_paused = true)]
async fn an_autopilot_reboot_is_reacquired_and_the_formation_reforms() {
    let (reboot_at, silent) = (12.0, 2.0);
    let fleet = start_fleet(|c| {
        let f = &mut vehicle(c, 4).faults;
        f.reboot_at_s = Some(reboot_at);
        f.reboot_silent_s = silent;
    })
    .await;
    let m = mission(&fleet, 22);
    let (record, seen) = fly(&fleet, m.clone()).await;
    let end = seen.samples.last().map_or(0.0, |s| s.0);
    let fell = seen.first_in(4, Mode::Cruise, reboot_at);
    let back = seen.first_in(4, Mode::Guided, reboot_at + 0.01);
    let st = seen.stats_at(4, end);
    let refused = st.setpoints_rejected_not_guided
        - seen.stats_at(4, reboot_at).setpoints_rejected_not_guided;
    let tol = m.tolerance.tolerance_m;
    let reform = horizons_to_reform(&record, back.unwrap_or(end), tol);
    let before: Vec<usize> = record
        .horizons
        .iter()
        .filter(|h| h.t_start_s + 1.0 <= reboot_at && h.max_slot_error_m <= tol)
        .map(|h| h.k)
        .collect();
    let errors: Vec<String> = record
        .horizons
        .iter()
        .map(|h| {
            format!(
                "{}:{:.1}{}",
                h.k,
                h.max_slot_error_m,
                if h.excluded.is_empty() { "" } else { "x" }
            )
        })
        .collect();
    eprintln!(
        "slot errors per horizon (x: someone left out): {}",
        errors.join(" ")
    );
    let closest = seen.closest_pair(&[1, 2, 3, 4, 5], 0.0, end);
    eprintln!(
        "reboot of 4 at {reboot_at} s: CRUISE at {fell:?}, GUIDED again at {back:?} ({:.2} s after the reboot); \
         {} reboots; every slot within {tol} m before it in horizons {before:?}; left out in horizons {:?}; re-formed {reform:?} horizons after GUIDED was regained; \
         setpoints refused in CRUISE after the reboot {}; closest true pair {closest:.2} m; verdict: {}",
        back.map_or(f64::NAN, |b| b - reboot_at),
        st.reboots,
        left_out(&record, 3),
        refused,
        record.verdict
    );
    assert!(
        before.len() >= 5,
        "not in formation before the reboot: {before:?}"
    );
    assert_eq!(st.reboots, 1);
    assert!(fell.is_some(), "the reboot put it in CRUISE");
    let back = back.expect("GUIDED regained without operator action");
    assert!(
        back > reboot_at + silent,
        "asked only once it was heard again"
    );
    assert!(
        back - reboot_at < silent + 3.0,
        "regained {:.2} s after the reboot",
        back - reboot_at
    );
    assert_eq!(refused, 0, "setpoints sent into CRUISE");
    assert!(
        seen.always_in(4, Mode::Guided, back + 0.5),
        "kept in GUIDED once regained"
    );
    assert!(
        !left_out(&record, 3).is_empty(),
        "uncontrolled while out of GUIDED"
    );
    assert!(
        reform.is_some_and(|n| n <= 4),
        "the formation re-formed: {reform:?}"
    );
    assert!(record.outcome.in_formation(), "{}", record.verdict);
    assert!(
        closest >= m.controller.d_safe_m,
        "closest true pair {closest:.2} m"
    );
    fleet.shutdown().await;
}

#[tokio::test(start_paused = true)]
async fn a_mode_change_by_another_station_is_obeyed_and_the_verdict_says_so() {
    let change_at = 8.0;
    let fleet = start_fleet(|c| {
        vehicle(c, 5).faults.mode_change = Some(ModeChange {
            at_s: change_at,
            mode: FaultMode::Cruise,
        })
    })
    .await;
    let m = mission(&fleet, 14);
    let (record, seen) = fly(&fleet, m.clone()).await;
    let end = seen.samples.last().map_or(0.0, |s| s.0);
    // The companion learns the mode from the next HEARTBEAT (1 Hz).
    let heard = change_at + 1.1;
    let (at, last) = (seen.stats_at(5, heard), seen.stats_at(5, end));
    let at_change = seen.stats_at(5, change_at);
    let setpoints_after = last.setpoints_received - at.setpoints_received;
    let commands_after = last.commands - at_change.commands;
    let closest = seen.closest_pair(&[1, 2, 3, 4], 0.0, end);
    eprintln!(
        "5 set to CRUISE by another station at {change_at} s: setpoints received after it was heard {setpoints_after}, \
         refused before that {}, commands (any: mode, interval) after the change {commands_after}; \
         left out in horizons {:?}; closest true distance of the others to any vehicle {closest:.2} m; verdict: {} (exit {})",
        last.setpoints_rejected_not_guided - at_change.setpoints_rejected_not_guided,
        left_out(&record, 4),
        record.verdict,
        record.outcome.exit_code()
    );
    assert_eq!(last.external_mode_changes, 1);
    assert!(
        seen.always_in(5, Mode::Cruise, change_at + 0.01),
        "never put back in GUIDED"
    );
    assert_eq!(setpoints_after, 0, "setpoints after the change was heard");
    assert_eq!(
        commands_after, 0,
        "a command (GUIDED request) after the change"
    );
    assert!(
        matches!(record.outcome, Verdict::Incomplete { missing: 1, .. }),
        "{:?}",
        record.outcome
    );
    assert_eq!(record.outcome.exit_code(), 3);
    assert!(
        record.verdict.contains("left out at the end: sys 5"),
        "{}",
        record.verdict
    );
    assert!(closest >= m.controller.d_safe_m, "closest {closest:.2} m");
    fleet.shutdown().await;
}

#[tokio::test(start_paused = true)]
async fn telemetry_resuming_after_a_fallback_to_cruise_regains_guided() {
    let (lost_at, resume_at) = (4.0, 8.0);
    let fleet = start_fleet(|c| {
        let f = &mut vehicle(c, 2).faults;
        f.lost_at_s = Some(lost_at);
        f.resume_at_s = Some(resume_at);
    })
    .await;
    let m = mission(&fleet, 20);
    let (record, seen) = fly(&fleet, m.clone()).await;
    let end = seen.samples.last().map_or(0.0, |s| s.0);
    let fell = seen.first_in(2, Mode::Cruise, lost_at);
    let back = seen.first_in(2, Mode::Guided, resume_at);
    let (before, last) = (seen.stats_at(2, lost_at), seen.stats_at(2, end));
    let refused = last.setpoints_rejected_not_guided - before.setpoints_rejected_not_guided;
    let reform = horizons_to_reform(&record, back.unwrap_or(end), m.tolerance.tolerance_m);
    let excluded = left_out(&record, 1);
    // The horizons while it was out of GUIDED are never "in tolerance".
    let out_of_guided_within = record
        .horizons
        .iter()
        .filter(|h| excluded.contains(&h.k) && h.within_tolerance)
        .count();
    let closest = seen.closest_pair(&[1, 2, 3, 4, 5], 0.0, end);
    eprintln!(
        "2 lost {lost_at}..{resume_at} s: CRUISE at {fell:?}, GUIDED again at {back:?} ({:.2} s after telemetry resumed); \
         setpoints refused in CRUISE {refused}; left out in horizons {excluded:?} ({out_of_guided_within} judged in tolerance); \
         re-formed {reform:?} horizons after; closest true pair {closest:.2} m; verdict: {}",
        back.map_or(f64::NAN, |b| b - resume_at),
        record.verdict
    );
    assert!(
        fell.is_some_and(|t| t < resume_at),
        "it fell back while lost"
    );
    let back = back.expect("GUIDED regained");
    assert!(back - resume_at < 3.0, "{:.2} s", back - resume_at);
    assert_eq!(refused, 0, "setpoints sent into CRUISE");
    assert_eq!(out_of_guided_within, 0);
    assert!(
        reform.is_some() && record.outcome.in_formation(),
        "{}",
        record.verdict
    );
    assert!(
        closest >= m.controller.d_safe_m,
        "closest true pair {closest:.2} m"
    );
    fleet.shutdown().await;
}

/// Vehicle 2 is lost at 0.5 s, before the companion's GUIDED request reaches it (the start-up
/// waits out that request's retries), and goes on straight in CRUISE; vehicle 1's slot is put
/// 3 m behind where 2 then flies. Kept as an obstacle for the whole flight, 2 is passed at
/// Dsafe; dropped at once (`obstacle_prediction_s = 0`), 1 flies into its slot, through it.
/// Returns the closest true distance from 1 to 2 over the flight.
async fn slot_behind_a_lost_vehicle(prediction_s: f64) -> f64 {
    let fleet = start_fleet(|c| vehicle(c, 2).faults.lost_at_s = Some(0.5)).await;
    let mut m = mission(&fleet, 16);
    m.mission.obstacle_prediction_s = prediction_s;
    m.vehicles[0].slot = Some([0.0, 0.0, -3.0, 10.0]);
    let (_, seen) = fly(&fleet, m).await;
    let end = seen.samples.last().map_or(0.0, |s| s.0);
    let mut closest = f64::INFINITY;
    let mut when = 0.0;
    for (t, s) in &seen.samples {
        if let (Some(a), Some(b), true) = (s.get(&1), s.get(&2), *t < end) {
            let d = (a.0 - b.0).hypot(a.1 - b.1);
            if d < closest {
                closest = d;
                when = *t;
            }
        }
    }
    eprintln!("obstacle_prediction_s = {prediction_s}: 1 closest to 2 at {when:.2} s");
    fleet.shutdown().await;
    closest
}

#[tokio::test(start_paused = true)]
async fn a_lost_vehicle_is_kept_clear_of_on_its_predicted_track() {
    let kept = slot_behind_a_lost_vehicle(60.0).await;
    let dropped = slot_behind_a_lost_vehicle(0.0).await;
    eprintln!(
        "closest true distance from 1 to the lost 2: kept as an obstacle {kept:.3} m, dropped at once {dropped:.3} m (Dsafe 5 m)"
    );
    assert!(kept >= 5.0, "kept as an obstacle: {kept:.2} m");
    assert!(
        dropped < 5.0,
        "the scenario needs the obstacle: {dropped:.2} m"
    );
}
