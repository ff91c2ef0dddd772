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
        controlled: true,
        latency_s: 0.0,
        setpoint_hold_s: 1.0,
        fallback_rolls_frac: &[0.0],
        overdue_s: 0.0,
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
    d.set_slots(vec![[0.0; 4], [0.0, 0.0, 0.0, 10.0]], 0.0);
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

#[test]
fn a_change_with_a_duration_plans_for_slots_on_the_way_and_judges_the_new_ones() {
    let mut d = Driver::new(setup(20, false), 2);
    // Before any horizon there is nothing to move from: the slots are taken at once.
    d.set_slots(vec![[0.0; 4], [0.0, 0.0, 0.0, -10.0]], 4.0);
    d.step(0.0, &views(0.0, 0.0, false), &mut stop())
        .expect("solves");
    assert_eq!(d.planned_slots(), &[[0.0; 4], [0.0, 0.0, 0.0, -10.0]]);
    // The wingman's slot moves 20 m East over 4 s; each horizon (p = 1) is planned for the
    // slot at its end, and judged against the new slot.
    d.set_slots(vec![[0.0; 4], [0.0, 0.0, 0.0, 10.0]], 4.0);
    for (t, east) in [
        (1.0, -5.0),
        (2.0, 0.0),
        (3.0, 5.0),
        (4.0, 10.0),
        (5.0, 10.0),
    ] {
        let out = d
            .step(t, &views(t, 0.0, false), &mut stop())
            .expect("steps");
        assert_eq!(d.planned_slots()[1], [0.0, 0.0, 0.0, east], "at {t} s");
        let r = out.closed.expect("the last horizon closed");
        if t == 1.0 {
            assert!((r.max_slot_error_m - 20.0).abs() < 1e-9, "{r:?}");
        }
    }
    // A change asked for a quarter of the way through another starts from where that one
    // had got to (5 m East).
    d.set_slots(vec![[0.0; 4], [0.0, 0.0, 0.0, -10.0]], 4.0);
    d.step(6.0, &views(6.0, 0.0, false), &mut stop())
        .expect("steps");
    assert_eq!(d.planned_slots()[1], [0.0, 0.0, 0.0, 5.0]);
    d.set_slots(vec![[0.0; 4], [0.0, 0.0, -20.0, 10.0]], 4.0);
    d.step(7.0, &views(7.0, 0.0, false), &mut stop())
        .expect("steps");
    assert_eq!(d.planned_slots()[1], [0.0, 0.0, -5.0, 6.25]);
}

/// Leader at the origin and a wingman 5.5 m West of its slot (10 m West of the leader), both
/// North at 2 m/s; a third vehicle sits in the wingman's slot, `third` says how it is seen.
fn crowded(third: Option<VehicleView>) -> (Driver, Vec<VehicleView>) {
    let mut cc = ControllerConfig::default();
    cc.solver.population = 40;
    cc.solver.generations = 30;
    let setup = DriverSetup::paper(
        cc.planner_params().expect("defaults are valid"),
        vec![[0.0; 4], [0.0, 0.0, 0.0, -10.0], [0.0, 0.0, -20.0, 0.0]],
        vec![0, 1, 2],
        cc.tolerance.tolerances(),
        5,
        false,
    );
    let v = |sys_id: u8, y: f64| VehicleView {
        telemetry: Some(Telemetry {
            sys_id,
            time_s: 0.0,
            state: State::new(2.0, 0.0, 0.0, y),
            roll_rad: Some(0.0),
        }),
        stale: false,
        flying: Control::new(2000.0, 0.0),
        controlled: true,
        latency_s: 0.0,
        setpoint_hold_s: 1.0,
        fallback_rolls_frac: &[0.0],
        overdue_s: 0.0,
    };
    let none = VehicleView {
        telemetry: None,
        stale: true,
        ..v(3, 0.0)
    };
    let mut views = vec![v(1, 0.0), v(2, -15.5)];
    views.push(third.unwrap_or(none));
    (Driver::new(setup, 3), views)
}

/// The closest the wingman's commanded arc comes to a vehicle flying straight on from the slot.
fn closest_to_the_slot(d: &mut Driver, views: &[VehicleView]) -> f64 {
    let out = d.step(0.0, views, &mut stop()).expect("solves");
    let Step::Fly(c) = out.step else {
        panic!("expected commands, got {:?}", out.step)
    };
    assert!(c.excluded.contains(&2) && c.controls.iter().all(|s| s[2].is_none()));
    let p = *d.aircraft();
    let u = c.controls[0][1].expect("the wingman is commanded");
    let arcs = [
        Arc::new(&p, &State::new(2.0, 0.0, 0.0, -15.5), &u),
        Arc::new(
            &p,
            &State::new(2.0, 0.0, 0.0, -10.0),
            &Control::new(p.drag_at(2.0), 0.0),
        ),
    ];
    crate::closest::PairRange::over_arcs(&arcs, c.step_s).min_m
}

#[test]
fn an_uncontrolled_vehicle_is_an_obstacle_the_others_keep_dsafe_from() {
    let d_safe = ControllerConfig::default().controller.d_safe_m;
    // Nothing known of the third: the wingman heads for its slot, into the vehicle there.
    let (mut d, views) = crowded(None);
    let blind = closest_to_the_slot(&mut d, &views);
    assert!(d.obstacles().is_empty());
    // The same vehicle seen but out of our control: an obstacle on its predicted track.
    let mut third = views[1];
    third.telemetry = third.telemetry.map(|t| Telemetry {
        sys_id: 3,
        state: State::new(2.0, 0.0, 0.0, -10.0),
        ..t
    });
    third.controlled = false;
    let (mut d, views) = crowded(Some(third));
    let seen = closest_to_the_slot(&mut d, &views);
    assert_eq!(d.obstacles(), &[2]);
    // Stale for longer than the obstacle horizon: it drops out.
    let (mut d, mut views) = crowded(Some(VehicleView {
        stale: true,
        ..third
    }));
    d.set_obstacle_prediction_s(0.5);
    views[2].telemetry = views[2].telemetry.map(|t| Telemetry { time_s: -1.0, ..t });
    closest_to_the_slot(&mut d, &views);
    assert!(d.obstacles().is_empty());
    eprintln!("closest to the vehicle in the slot: blind {blind:.2} m, as an obstacle {seen:.2} m");
    assert!(
        blind < d_safe && seen >= d_safe - 0.01,
        "blind {blind:.2} m, seen {seen:.2} m"
    );
}

/// A leader turning onto its first leg (heading 120 deg, commanded North) with one wingman 120 m
/// East of it and one 120 m West: the optimal deal is made in the frame the slots will be flown
/// in, the commanded course's, so the East wingman takes the right-hand slot. In the frame of
/// the heading flown at the deal it sits ahead on the left, and would have been sent across
/// the leader's track (as two ArduPlane SITL planes were, and met while crossing).
#[test]
fn the_optimal_deal_is_made_in_the_commanded_course_frame() {
    let mut cc = ControllerConfig::default();
    cc.solver.population = 20;
    cc.solver.generations = 5;
    cc.controller.slot_frame = SlotFrame::Leader;
    let mut s = DriverSetup::paper(
        cc.planner_params().expect("defaults are valid"),
        // Leader, then right and left slots of a V (forward, right).
        vec![[0.0; 4], [0.0, 0.0, -20.0, 20.0], [0.0, 0.0, -20.0, -20.0]],
        vec![0, 1, 2],
        cc.tolerance.tolerances(),
        3,
        false,
    );
    s.frame = SlotFrame::Leader;
    s.assignment = Assignment::Optimal;
    s.leader.mode = crate::config::LeaderMode::Commanded;
    s.leader.airspeed_mps = 2.0;
    s.leader.legs = vec![crate::config::Leg {
        course_deg: 0.0,
        duration_s: 100.0,
    }];
    let mut d = Driver::new(s, 3);
    let heading = 120f64.to_radians();
    let mut views = views(0.0, 0.0, false);
    views.push(views[1]);
    for (v, (id, y)) in views.iter_mut().zip([(1, 0.0), (2, 120.0), (3, -120.0)]) {
        v.telemetry = v.telemetry.map(|t| Telemetry {
            sys_id: id,
            state: State::new(2.0, heading, 0.0, y),
            ..t
        });
    }
    d.step(0.0, &views, &mut stop()).expect("solves");
    let right = |i: usize| d.setup.slots[i][3];
    assert!(
        right(1) > 0.0 && right(2) < 0.0,
        "East wingman right, West wingman left: {:?}",
        d.setup.slots
    );
}

#[test]
fn pairs_are_kept_farther_apart_growing_predicted_longer_and_rolled_out_while_far_from_the_slots_and_after_new_slots(
) {
    let mut cc = ControllerConfig::default();
    cc.solver.population = 20;
    cc.solver.generations = 5;
    cc.controller.d_safe_margin_m = 1.0;
    cc.controller.d_safe_forming_margin_m = Some(3.0);
    cc.controller.rollout_steps = 3;
    cc.controller.d_safe_forming_growth_mps = 2.0;
    cc.controller.forming_prediction_steps = Some(2);
    let setup = DriverSetup::paper(
        cc.planner_params().expect("valid"),
        vec![[0.0; 4], [0.0, 0.0, 0.0, -10.0]],
        vec![0, 1],
        cc.tolerance.tolerances(),
        10,
        false,
    );
    let formed = cc.controller.d_safe_m + 1.0;
    // At the end of the prediction, 2 s long while forming, grown by 2 m/s from the margin
    // while forming only.
    let forming = cc.controller.d_safe_m + 3.0 + 2.0 * 2.0;
    let mut d = Driver::new(setup, 2);
    let (mut kept, mut rolled, mut steps) = (Vec::new(), Vec::new(), Vec::new());
    // 20 m East of the slot at the first two boundaries, then in it; then new slots 20 m
    // farther West. A horizon is closed (and judged) at the next boundary; forming is more
    // than twice the position tolerance from a slot.
    for (t, dy) in [(0.0, 20.0), (1.0, 20.0), (2.0, 0.0), (3.0, 0.0), (4.0, 0.0)] {
        if t == 4.0 {
            d.set_slots(vec![[0.0; 4], [0.0, 0.0, 0.0, -30.0]], 0.0);
        }
        let out = d
            .step(t, &views(t, dy, false), &mut stop())
            .expect("solves");
        assert!(matches!(out.step, Step::Fly(_)), "{:?}", out.step);
        kept.push(
            d.open
                .as_ref()
                .expect("a horizon is open")
                .record
                .keep_apart_m,
        );
        rolled.push(d.planner.rolls_out());
        steps.push(d.planner.prediction_steps());
    }
    // Horizon 1 is solved after horizon 0 ended out of tolerance, horizon 2 after horizon 1
    // ended in the slot, horizon 4 after the change. The rollout is on while forming only.
    assert_eq!(kept, [forming, forming, formed, formed, forming]);
    assert_eq!(rolled, [true, true, false, false, true]);
    assert_eq!(steps, [2, 2, 1, 1, 2]);
}
