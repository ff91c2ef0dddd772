//! From the fleet's latest telemetry to one horizon's problem, without I/O: which vehicles fly
//! this horizon (fresh ones under our control only; the others may be obstacles, see
//! [`crate::obstacle`]), who leads (the configured leader, else its first live
//! successor, else the first live vehicle), the slots re-expressed relative to that leader, and
//! each state predicted forward to the moment the new controls take effect (latency
//! compensation), with the controls the vehicle is flying now.

use crate::model::{AircraftParams, Arc, Control, State};
use crate::rhc::rebase_slots;
use crate::vehicle::Telemetry;

/// Extrapolate telemetry at most this far, s: older data means the vehicle is stale anyway.
pub const MAX_PREDICTION_S: f64 = 5.0;

/// What the controller knows of one vehicle (by fleet index).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleView {
    /// Latest accepted telemetry.
    pub telemetry: Option<Telemetry>,
    /// The link reports it stale (no telemetry within the timeout).
    pub stale: bool,
    /// The control it is flying (last commanded, or trim).
    pub flying: Control,
    /// It flies as we command (in guided mode, ours); else it is left out of the formation
    /// and kept in the plan as an obstacle ([`crate::obstacle`]).
    pub controlled: bool,
    /// How long after it is sent a new control takes effect (the link's delay), s.
    pub latency_s: f64,
    /// How long its autopilot keeps flying the last setpoint once our stream stops, s
    /// ([`crate::link::Profile::setpoint_hold_s`]).
    pub setpoint_hold_s: f64,
    /// The rolls its autopilot's fallback may then fly, fractions of the fallback's bank
    /// ([`crate::link::Profile::fallback_rolls_frac`], [`crate::obstacle::Prediction`]).
    pub fallback_rolls_frac: &'static [f64],
    /// How much longer than its usual interval it has now been silent, s (0 when not): a
    /// vehicle still flown may have stopped hearing us ([`crate::obstacle`]).
    pub overdue_s: f64,
}

/// One horizon's problem.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Fleet indices of the vehicles flown this horizon.
    pub ids: Vec<usize>,
    /// Their states predicted to the apply time.
    pub states: Vec<State>,
    /// Their slots relative to the leader.
    pub slots: Vec<[f64; 4]>,
    /// Position of the leader in `ids`.
    pub leader_pos: usize,
    /// Fleet indices left out (stale, never heard, or not under our control).
    pub excluded: Vec<usize>,
}

impl Snapshot {
    /// Fleet index of the acting leader.
    pub fn leader_id(&self) -> usize {
        self.ids[self.leader_pos]
    }
}

/// Build the horizon's problem at mission time `apply_at_s`; `None` if no vehicle is live.
/// `leader_order` is the configured leader followed by its successors (fleet indices).
pub fn prepare(
    aircraft: &AircraftParams,
    views: &[VehicleView],
    slots: &[[f64; 4]],
    leader_order: &[usize],
    apply_at_s: f64,
) -> Option<Snapshot> {
    let live = |i: usize| {
        views
            .get(i)
            .is_some_and(|v| !v.stale && v.controlled && v.telemetry.is_some())
    };
    let ids: Vec<usize> = (0..views.len()).filter(|&i| live(i)).collect();
    let excluded: Vec<usize> = (0..views.len()).filter(|&i| !live(i)).collect();
    let first = *ids.first()?;
    let leader = leader_order
        .iter()
        .copied()
        .find(|&i| live(i))
        .unwrap_or(first);
    let leader_pos = ids.iter().position(|&i| i == leader)?;
    let states = ids
        .iter()
        .map(|&i| {
            let v = &views[i];
            // The lagged model starts from the reported roll (else the roll being flown).
            let t = v
                .telemetry
                .as_ref()
                .map(|t| {
                    let roll = t.roll_rad.unwrap_or(v.flying.roll_rad);
                    (t.state.with_roll(roll), t.time_s)
                })
                .unwrap_or_default();
            let dt = (apply_at_s - t.1).clamp(0.0, MAX_PREDICTION_S);
            Arc::new(aircraft, &t.0, &v.flying).at(dt)
        })
        .collect();
    let own: Vec<[f64; 4]> = ids.iter().map(|&i| slots[i]).collect();
    Some(Snapshot {
        ids,
        states,
        slots: rebase_slots(&own, leader_pos),
        leader_pos,
        excluded,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(sys: u8, x: f64, y: f64, time_s: f64, stale: bool) -> VehicleView {
        VehicleView {
            telemetry: Some(Telemetry {
                sys_id: sys,
                time_s,
                state: State::new(2.0, 0.0, x, y),
                roll_rad: None,
            }),
            stale,
            flying: Control::new(2000.0, 0.0),
            controlled: true,
            latency_s: 0.0,
            setpoint_hold_s: 1.0,
            fallback_rolls_frac: &[0.0],
            overdue_s: 0.0,
        }
    }

    const SLOTS: [[f64; 4]; 3] = [
        [0.0, 0.0, -10.0, 10.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -10.0, -10.0],
    ];

    #[test]
    fn predicts_to_the_apply_time() {
        let p = AircraftParams::default();
        let views = [
            view(1, 0.0, 10.0, 1.0, false),
            view(2, 0.0, 0.0, 1.2, false),
            view(3, 0.0, -10.0, 0.9, false),
        ];
        let s = prepare(&p, &views, &SLOTS, &[1], 1.5).expect("live fleet");
        assert_eq!(s.ids, vec![0, 1, 2]);
        assert_eq!(s.leader_pos, 1);
        // Flying North at 2 m/s at trim: x advances 2 m/s times the telemetry's age.
        for (st, age) in s.states.iter().zip([0.5, 0.3, 0.6]) {
            assert!((st.x_m - 2.0 * age).abs() < 1e-9, "{st:?} age {age}");
        }
        assert_eq!(s.slots, SLOTS.to_vec());
    }

    #[test]
    fn stale_vehicles_are_left_out_and_the_successor_leads() {
        let p = AircraftParams::default();
        let views = [
            view(1, 0.0, 10.0, 1.0, false),
            view(2, 0.0, 0.0, 1.0, true),
            view(3, 0.0, -10.0, 1.0, false),
        ];
        let s = prepare(&p, &views, &SLOTS, &[1, 2, 0], 1.0).expect("two live");
        assert_eq!(s.ids, vec![0, 2]);
        assert_eq!(s.excluded, vec![1]);
        assert_eq!(s.leader_id(), 2);
        // Slots relative to the new leader: the formation keeps its shape.
        assert_eq!(s.slots, vec![[0.0, 0.0, 0.0, 20.0], [0.0; 4]]);
        let none = [VehicleView {
            telemetry: None,
            stale: true,
            flying: Control::default(),
            controlled: true,
            latency_s: 0.0,
            setpoint_hold_s: 1.0,
            fallback_rolls_frac: &[0.0],
            overdue_s: 0.0,
        }];
        assert!(prepare(&p, &none, &SLOTS[..1], &[0], 0.0).is_none());
    }
}
