//! Vehicles nobody commands, kept in the plan as obstacles: one that is out of guided mode (or
//! someone else's), and one whose telemetry is stale for as long as its prediction is
//! meaningful (`obstacle_prediction_s`). Each is predicted from its last report at its reported
//! speed (the thrust that holds it) and roll, like an autonomous leader, and has no freedom in
//! the solve: the others keep Dsafe from where it probably is. One whose link is lost may
//! instead be flying its autopilot's fallback (our last command, then wings level, or for
//! ArduPlane a hard turn back to its GUIDED loiter), so it is an obstacle on that track too;
//! and a vehicle still flown whose telemetry is overdue may have lost its link without us
//! knowing yet, so the others keep clear of those two tracks of it (its shadows) while it is
//! planned as usual. Pure, no I/O.
//!
//! It is not the choice of who flies ([`crate::horizon::prepare`]) nor the solve: the driver
//! hands these to [`crate::rhc::Planner::set_obstacles`].

use crate::horizon::VehicleView;
use crate::model::{AircraftParams, Arc, Control, State};

/// One obstacle for one horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Fleet index.
    pub id: usize,
    /// Predicted to the apply time.
    pub state: State,
    /// What it is predicted to fly from the apply time on.
    pub control: Control,
    /// From step `.0` of the plan on it flies `.1` instead: its autopilot's fallback, due
    /// within the prediction but not within the first step.
    pub then: Option<(usize, Control)>,
    /// A vehicle still flown, on the track it flies if it has stopped hearing us: the others
    /// keep clear of it, the vehicle itself is planned as usual.
    pub shadow: bool,
}

impl Obstacle {
    /// What it is predicted to fly during step `step` of the plan.
    pub fn control_at(&self, step: usize) -> Control {
        match self.then {
            Some((from, later)) if step >= from => later,
            _ => self.control,
        }
    }
}

/// A flown vehicle this much later than its usual telemetry interval may have lost its link
/// (it is stale only after the link's telemetry timeout): it gets shadows, s.
pub const SHADOW_AFTER_S: f64 = 0.25;

/// How the obstacles of one horizon are predicted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// When the plan's first step takes effect, s.
    pub apply_at_s: f64,
    /// The plan's step, s.
    pub step_s: f64,
    /// The plan's number of steps.
    pub steps: usize,
    /// A vehicle is an obstacle for this long after its last report, s.
    pub keep_s: f64,
    /// The bank of an autopilot's fallback turn, rad: [`VehicleView::fallback_rolls_frac`]
    /// are fractions of it. It is the autopilot's, not ours: it may exceed the aircraft's
    /// `roll_max_rad` (ArduPlane turns back to its loiter at up to its ROLL_LIMIT_DEG).
    pub fallback_roll_rad: f64,
}

/// The obstacles of `at`: every vehicle not flown (`flown` fleet indices) with telemetry no
/// older than `at.keep_s` at `at.apply_at_s`, and shadows of the flown ones overdue by more
/// than [`SHADOW_AFTER_S`].
///
/// One whose link may be lost (stale, or overdue) may be flying either of two tracks (the
/// second once its autopilot may fall back within the plan's prediction), and is an obstacle
/// on both: its reported roll held at the thrust that holds its speed (about what its last
/// setpoint does, if it still has one), and the fallback of an autopilot whose stream of
/// setpoints stopped at its last report: the command then in effect (`commanded_at(id, t)`,
/// when we commanded it) held for [`VehicleView::setpoint_hold_s`], then the fallback's roll
/// at the speed reached ([`VehicleView::fallback_rolls_frac`] of `at.fallback_roll_rad`:
/// wings level, or ArduPlane's turn back to its GUIDED loiter, either way: one track each),
/// from the step in which it begins. A bank held long is a tight circle near where it was
/// lost; the fallback flies straight on, away from it. One out of our control with fresh
/// telemetry is predicted on the first track only.
pub fn obstacles(
    aircraft: &AircraftParams,
    views: &[VehicleView],
    flown: &[usize],
    at: &Prediction,
    commanded_at: &dyn Fn(usize, f64) -> Option<Control>,
) -> Vec<Obstacle> {
    // An obstacle's roll is its autopilot's: bounded by the larger of the two limits.
    let roll_bound = aircraft.roll_max_rad.max(at.fallback_roll_rad);
    let control = |thrust: f64, roll: f64| {
        Control::new(
            thrust.clamp(aircraft.thrust_min_n, aircraft.thrust_max_n),
            roll.clamp(-roll_bound, roll_bound),
        )
    };
    let mut out = Vec::new();
    for (id, v) in views.iter().enumerate() {
        let shadow = flown.contains(&id);
        if shadow && v.overdue_s <= SHADOW_AFTER_S {
            continue;
        }
        let Some(t) = v.telemetry else { continue };
        let age = at.apply_at_s - t.time_s;
        if age.is_nan() || age > at.keep_s {
            continue;
        }
        let age = age.max(0.0);
        let roll = t.roll_rad.unwrap_or(0.0);
        let hold = control(aircraft.drag_at(t.state.v_mps), roll);
        let start = t.state.with_roll(roll);
        let mut push = |state, control, then| {
            out.push(Obstacle {
                id,
                state,
                control,
                then,
                shadow,
            })
        };
        push(Arc::new(aircraft, &start, &hold).at(age), hold, None);
        if !(v.stale || shadow) {
            continue;
        }
        // The fallback begins `until` s after the apply time (at once if it has begun), in
        // step `from` (the one it begins in, or at the end of); a track of its own if that is
        // within the prediction.
        let hold_s = v.setpoint_hold_s.max(0.0);
        let until = hold_s - age;
        let from = if until <= 0.0 {
            0
        } else {
            (until / at.step_s).ceil() as usize - 1
        };
        if from >= at.steps {
            continue;
        }
        let last = aircraft.clamp(commanded_at(id, t.time_s).unwrap_or(hold));
        let lasting = Arc::new(aircraft, &start, &last);
        // Where the fallback begins: by the apply time if it is flown from then on.
        let held_s = if from == 0 { age.min(hold_s) } else { hold_s };
        let at_fallback = lasting.at(held_s);
        for frac in v.fallback_rolls_frac {
            let fallback = control(
                aircraft.drag_at(at_fallback.v_mps),
                frac * at.fallback_roll_rad,
            );
            // The fallback flown all along at its speed is the first track again.
            if last == hold && fallback == hold {
                continue;
            }
            if from == 0 {
                let state = Arc::new(aircraft, &at_fallback, &fallback).at(age - held_s);
                push(state, fallback, None);
            } else {
                push(lasting.at(age), last, Some((from, fallback)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::Telemetry;

    /// One-step plans of 1 s, obstacles kept 5 s, fallback turns at `p`'s roll limit.
    fn at(p: &AircraftParams, apply_at_s: f64) -> Prediction {
        Prediction {
            apply_at_s,
            step_s: 1.0,
            steps: 1,
            keep_s: 5.0,
            fallback_roll_rad: p.roll_max_rad,
        }
    }

    fn view(time_s: f64, roll: Option<f64>, stale: bool, controlled: bool) -> VehicleView {
        VehicleView {
            telemetry: Some(Telemetry {
                sys_id: 1,
                time_s,
                state: State::new(2.0, 0.0, 0.0, 0.0),
                roll_rad: roll,
            }),
            stale,
            flying: Control::new(6000.0, -0.5),
            controlled,
            latency_s: 0.0,
            setpoint_hold_s: 1.0,
            fallback_rolls_frac: &[0.0],
            overdue_s: 0.0,
        }
    }

    #[test]
    fn predicted_at_its_own_speed_and_roll_until_the_horizon() {
        let p = AircraftParams::default();
        let views = [
            view(10.0, None, false, true),
            view(8.0, None, true, true),
            view(1.0, None, true, true),
            view(9.5, Some(0.3), false, false),
        ];
        let o = obstacles(&p, &views, &[0], &at(&p, 10.0), &|_, _| None);
        assert_eq!(o.iter().map(|o| o.id).collect::<Vec<_>>(), vec![1, 3]);
        // Straight on at 2 m/s for its 2 s of age, whatever it was last commanded.
        assert!((o[0].state.x_m - 4.0).abs() < 1e-9 && o[0].state.y_m.abs() < 1e-9);
        assert!((o[0].state.v_mps - 2.0).abs() < 1e-9);
        assert_eq!(o[0].control, Control::new(p.drag_at(2.0), 0.0));
        // The uncontrolled one turns at its reported roll.
        assert_eq!(o[1].control.roll_rad, 0.3);
        assert!(o[1].state.psi_rad > 0.0);
    }

    #[test]
    fn a_lost_vehicle_is_on_its_held_bank_and_on_its_autopilots_fallback() {
        let p = AircraftParams::default();
        // Reported at 8 s banked 0.5 rad, under a command of full thrust and that bank since
        // 7.5 s; stale at 10 s, its autopilot holds a setpoint for 1 s.
        let views = [
            view(10.0, None, false, true),
            view(8.0, Some(0.5), true, true),
        ];
        let sent = Control::new(6000.0, 0.5);
        let commanded = |i: usize, t: f64| (i == 1 && t >= 7.5).then_some(sent);
        let o = obstacles(&p, &views, &[0], &at(&p, 10.0), &commanded);
        assert_eq!(o.len(), 2);
        let start = State::new(2.0, 0.0, 0.0, 0.0).with_roll(0.5);
        // Its reported bank held at the thrust that holds its speed.
        let hold = Control::new(p.drag_at(2.0), 0.5);
        assert_eq!(o[0].control, hold);
        assert_eq!(o[0].state, Arc::new(&p, &start, &hold).at(2.0));
        // The command in effect at its report, for 1 s; then wings level at the speed reached.
        let at_fallback = Arc::new(&p, &start, &sent).at(1.0);
        assert!(at_fallback.v_mps > 4.0, "it sped up under full thrust");
        let level = Control::new(p.drag_at(at_fallback.v_mps), 0.0);
        assert_eq!(o[1].control, level);
        assert_eq!(o[1].state, Arc::new(&p, &at_fallback, &level).at(1.0));
        assert!(!o[0].shadow && !o[1].shadow);
    }

    /// A flown vehicle, and an ArduPlane reported at 8 s banked 0.5 rad, then lost.
    fn lost_arduplane() -> [VehicleView; 2] {
        let mut lost = view(8.0, Some(0.5), true, true);
        lost.fallback_rolls_frac = crate::link::Profile::ArdupilotPlane.fallback_rolls_frac();
        lost.setpoint_hold_s = 3.0;
        [view(10.0, None, false, true), lost]
    }

    #[test]
    fn a_lost_arduplane_may_turn_either_way_back_to_its_guided_loiter() {
        let p = AircraftParams::default();
        let views = lost_arduplane();
        let none = |_: usize, _: f64| None;
        let rolls = |apply_at_s: f64| -> Vec<f64> {
            let o = obstacles(&p, &views, &[0], &at(&p, apply_at_s), &none);
            o.iter().map(|o| o.control.roll_rad).collect()
        };
        // Reported at 8 s: its autopilot falls back at 11 s at the earliest.
        assert_eq!(rolls(9.5), [0.5], "no fallback within the step from 9.5 s");
        assert_eq!(rolls(10.0), [0.5, -p.roll_max_rad, p.roll_max_rad]);
    }

    #[test]
    fn a_fallback_due_later_in_the_prediction_is_flown_from_its_step_at_the_autopilots_bank() {
        let p = AircraftParams::default();
        let views = lost_arduplane();
        let none = |_: usize, _: f64| None;
        // Three steps of 1 s from 9.5 s; its autopilot banks 1.2 rad, beyond our 1.047.
        let bank = 1.2;
        let three = Prediction {
            steps: 3,
            fallback_roll_rad: bank,
            ..at(&p, 9.5)
        };
        let o = obstacles(&p, &views, &[0], &three, &none);
        assert_eq!(o.len(), 3);
        // The fallback begins at 11 s, 1.5 s in: in step 1. Until then it flies its last
        // report (no command of ours is known), and it is where that track is.
        for (track, roll) in o[1..].iter().zip([-bank, bank]) {
            assert_eq!(track.control, o[0].control);
            assert_eq!(track.state, o[0].state);
            assert_eq!(
                track.then.map(|(from, u)| (from, u.roll_rad)),
                Some((1, roll))
            );
            assert_eq!(track.control_at(0), o[0].control);
            assert_eq!(track.control_at(2).roll_rad, roll);
        }
        // One step only: not yet a track of its own.
        assert_eq!(obstacles(&p, &views, &[0], &at(&p, 9.5), &none).len(), 1);
        // Due at 11 s, after a prediction of two steps from 8 s: none either.
        let early = Prediction {
            steps: 2,
            ..at(&p, 8.0)
        };
        assert_eq!(obstacles(&p, &views, &[0], &early, &none).len(), 1);
    }

    #[test]
    fn a_flown_vehicle_gets_shadows_only_when_overdue() {
        let p = AircraftParams::default();
        let mut views = [
            view(9.8, Some(0.5), false, true),
            view(9.8, None, false, true),
        ];
        let none = |_: usize, _: f64| None;
        assert!(obstacles(&p, &views, &[0, 1], &at(&p, 10.0), &none).is_empty());
        views[0].overdue_s = SHADOW_AFTER_S + 0.1;
        let o = obstacles(&p, &views, &[0, 1], &at(&p, 10.0), &none);
        assert_eq!(
            o.iter().map(|o| (o.id, o.shadow)).collect::<Vec<_>>(),
            [(0, true); 2]
        );
    }
}
