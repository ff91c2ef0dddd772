//! Vehicles nobody commands, kept in the plan as obstacles: one that is out of guided mode (or
//! someone else's), and one whose telemetry is stale for as long as its prediction is
//! meaningful (`obstacle_prediction_s`). Each is predicted from its last report at its reported
//! speed (the thrust that holds it) and roll, like an autonomous leader, and has no freedom in
//! the solve: the others keep Dsafe from where it probably is. Pure, no I/O.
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
    /// What it is predicted to fly over the whole horizon.
    pub control: Control,
}

/// The obstacles at `apply_at_s` among the vehicles not flown (`flown` fleet indices):
/// every one with telemetry no older than `prediction_s` at `apply_at_s`.
pub fn obstacles(
    aircraft: &AircraftParams,
    views: &[VehicleView],
    flown: &[usize],
    apply_at_s: f64,
    prediction_s: f64,
) -> Vec<Obstacle> {
    views
        .iter()
        .enumerate()
        .filter(|(i, _)| !flown.contains(i))
        .filter_map(|(id, v)| {
            let t = v.telemetry?;
            let age = apply_at_s - t.time_s;
            if age.is_nan() || age > prediction_s {
                return None;
            }
            let roll = t.roll_rad.unwrap_or(0.0);
            let control = aircraft.clamp(Control::new(aircraft.drag_at(t.state.v_mps), roll));
            let start = t.state.with_roll(roll);
            let state = Arc::new(aircraft, &start, &control).at(age.max(0.0));
            Some(Obstacle { id, state, control })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::Telemetry;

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
        let o = obstacles(&p, &views, &[0], 10.0, 5.0);
        assert_eq!(o.iter().map(|o| o.id).collect::<Vec<_>>(), vec![1, 3]);
        // Straight on at 2 m/s for its 2 s of age, whatever it was last commanded.
        assert!((o[0].state.x_m - 4.0).abs() < 1e-9 && o[0].state.y_m.abs() < 1e-9);
        assert!((o[0].state.v_mps - 2.0).abs() < 1e-9);
        assert_eq!(o[0].control, Control::new(p.drag_at(2.0), 0.0));
        // The uncontrolled one turns at its reported roll.
        assert_eq!(o[1].control.roll_rad, 0.3);
        assert!(o[1].state.psi_rad > 0.0);
    }
}
