//! The driver fed views by hand: no plant, no clock.

use super::*;
use crate::config::ControllerConfig;
use crate::vehicle::Telemetry;

fn setup(max_horizons: usize, stop_when_reached: bool) -> DriverSetup {
    let mut cc = ControllerConfig::default();
    cc.solver.population = 20;
    cc.solver.generations = 5;
    DriverSetup::paper(
        cc.planner_params().expect("defaults are valid"),
        vec![[0.0; 4], [0.0, 0.0, 0.0, -10.0]],
        vec![0, 1],
        cc.tolerance.tolerances(),
        max_horizons,
        stop_when_reached,
    )
}

/// Both flying North at 2 m/s, the wingman `dy` East of its slot.
fn views(t: f64, dy: f64, wingman_stale: bool) -> Vec<VehicleView> {
    let v = |sys_id: u8, y: f64, stale: bool| VehicleView {
        telemetry: Some(Telemetry {
            sys_id,
            time_s: t,
            state: State::new(2.0, 0.0, 2.0 * t, y),
            roll_rad: None,
        }),
        stale,
        flying: Control::new(2000.0, 0.0),
        latency_s: 0.0,
    };
    vec![v(1, 0.0, false), v(2, -10.0 + dy, wingman_stale)]
}

fn stop() -> impl FnMut() -> bool {
    || false
}

#[test]
fn each_horizon_is_closed_and_judged_at_the_next_boundary() {
    let mut d = Driver::new(setup(5, true), 2);
    let out = d
        .step(0.0, &views(0.0, 0.0, false), &mut stop())
        .expect("solves");
    assert!(out.closed.is_none());
    let Step::Fly(c) = out.step else {
        panic!("expected commands, got {:?}", out.step)
    };
    assert_eq!((c.k, c.controls.len(), c.leader), (0, 1, 0));
    assert!(c.controls[0].iter().all(Option::is_some));
    // The fleet ended horizon 0 in formation: it is closed as reached, and the run stops.
    let out = d
        .step(1.0, &views(1.0, 0.0, false), &mut stop())
        .expect("closes");
    let r = out.closed.expect("horizon 0 closed");
    assert_eq!(r.k, 0);
    assert!(r.within_tolerance && r.max_slot_error_m < 1e-9, "{r:?}");
    assert_eq!(r.verdict, Verdict::Reached { at: 0 });
    assert_eq!(out.step, Step::Done);
    assert_eq!(d.horizons_to_reach(), Some(1));
}

#[test]
fn out_of_tolerance_runs_to_the_last_horizon_and_is_never_reached() {
    let mut d = Driver::new(setup(2, true), 2);
    let mut closed = Vec::new();
    for t in 0..4 {
        let out = d
            .step(t as f64, &views(t as f64, 5.0, false), &mut stop())
            .expect("step");
        closed.extend(out.closed);
        if out.step == Step::Done {
            break;
        }
    }
    assert_eq!(closed.len(), 2);
    assert!(closed.iter().all(|r| !r.within_tolerance));
    assert!((closed[1].max_slot_error_m - 5.0).abs() < 1e-9);
    assert_eq!(d.verdict(), Verdict::NeverReached { horizons: 2 });
    assert!(d
        .verdict_line()
        .starts_with("formation never reached in 2 horizons"));
}

#[test]
fn a_stale_vehicle_is_left_out_and_never_commanded() {
    let mut d = Driver::new(setup(3, false), 2);
    let out = d
        .step(0.0, &views(0.0, 0.0, true), &mut stop())
        .expect("solves");
    let Step::Fly(c) = out.step else {
        panic!("expected commands")
    };
    assert_eq!(c.excluded, vec![1]);
    assert!(c
        .controls
        .iter()
        .all(|step| step[1].is_none() && step[0].is_some()));
    // Left out at the end too: the horizon is not in formation, whatever the errors.
    let out = d
        .step(1.0, &views(1.0, 0.0, true), &mut stop())
        .expect("closes");
    let r = out.closed.expect("closed");
    assert!(!r.within_tolerance && r.excluded == vec![1]);
    // Nobody live: nothing to fly, and the open horizon is closed as out of tolerance.
    let none: Vec<VehicleView> = views(2.0, 0.0, true)
        .into_iter()
        .map(|v| VehicleView { stale: true, ..v })
        .collect();
    let out = d.step(2.0, &none, &mut stop()).expect("idle");
    assert_eq!(out.step, Step::Idle { k: 2 });
    assert!(out.closed.is_some_and(|r| !r.within_tolerance));
}

#[test]
fn an_autonomous_leader_is_never_commanded_and_new_slots_are_flown() {
    let mut s = setup(5, false);
    s.leader.mode = crate::config::LeaderMode::Autonomous;
    let mut d = Driver::new(s, 2);
    assert_eq!(d.autonomous_leader(), Some(0));
    let out = d
        .step(0.0, &views(0.0, 0.0, false), &mut stop())
        .expect("solves");
    let Step::Fly(c) = out.step else {
        panic!("expected commands, got {:?}", out.step)
    };
    assert!(c.controls[0][0].is_none(), "the leader is left alone");
    assert!(c.controls[0][1].is_some(), "the wingman is commanded");
    // New slots (the wingman 10 m East of the leader instead of West): from the next
    // boundary on the fleet is judged against them and the wingman is flown to them.
    d.set_slots(vec![[0.0; 4], [0.0, 0.0, 0.0, 10.0]]);
    let out = d
        .step(1.0, &views(1.0, 0.0, false), &mut stop())
        .expect("steps");
    let r = out.closed.expect("horizon 0 closed");
    assert!(
        (r.max_slot_error_m - 20.0).abs() < 1e-9,
        "judged against the new slots: {r:?}"
    );
    let Step::Fly(c) = out.step else {
        panic!("expected commands, got {:?}", out.step)
    };
    let roll = c.controls[0][1].expect("the wingman is commanded").roll_rad;
    assert!(
        roll > 0.0,
        "the wingman turns right, towards its new slot: {roll}"
    );
}
