//! The `wingman run` mission config: the controller sections shared with `plan` ([aircraft],
//! [controller], [solver], [tolerance]), the link layer's [link], the formation (leader,
//! successors, slots) and what to do at start, on reaching the formation and on exit.

use serde::{Deserialize, Serialize};

use crate::config::{
    parse_toml, read_config, ConfigError, ControllerConfig, Invalid, LeaderSection, RhcSection,
    SolverSection, ToleranceSection,
};
use crate::formation::{self, Assignment, Shape};
use crate::link::{LinkConfig, ModeSpec, Profile, Reacquire, VehicleLink};
use crate::model::AircraftParams;
use crate::vehicle::SysId;

/// One vehicle of the mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionVehicle {
    /// MAVLink system id.
    pub sys_id: SysId,
    /// Component id of its autopilot.
    #[serde(default = "one")]
    pub component_id: u8,
    /// `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `tcpin:HOST:PORT` or
    /// `serial:PATH:BAUD`; vehicles with the same string share one link.
    pub connection: String,
    /// Autopilot profile: `generic`, `px4` or `ardupilot-plane`.
    #[serde(default)]
    pub profile: Profile,
    /// Target slot relative to the leader: `[dv, dpsi, north, east]` with
    /// `controller.slot_frame = "earth"` (m/s, rad, m, m), `[dv, dpsi, forward, right]` with
    /// `"leader"`. Required unless `formation.shape` places the vehicles; then not allowed.
    #[serde(default)]
    pub slot: Option<[f64; 4]>,
}

fn one() -> u8 {
    1
}

/// `[formation]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationSection {
    /// System id of the leader.
    pub leader: SysId,
    /// Who takes over, in order, if the leader is lost.
    #[serde(default)]
    pub successors: Vec<SysId>,
    /// A named shape (`v`, `line_abreast`, `column`, `echelon_left`, `echelon_right`,
    /// `diamond`) that places the leader and then the other vehicles in config order; default
    /// `custom`: each vehicle's `slot`.
    #[serde(default = "custom")]
    pub shape: Shape,
    /// Distance between neighbours along the shape's arms, m (default 30).
    #[serde(default = "thirty")]
    pub spacing_m: f64,
    /// Angle of the arms from the leader's backward axis, degrees (default 45; `v` and the
    /// echelons).
    #[serde(default = "forty_five")]
    pub angle_deg: f64,
    /// `"fixed"` (default: slots in config order) or `"optimal"`: at the first horizon with
    /// every vehicle live, and after each formation change, the wingmen take the slots that
    /// are nearest all together (an exact assignment), and no two wingmen's straight paths
    /// to their slots cross.
    #[serde(default)]
    pub assignment: Assignment,
    /// A file watched in flight for a new formation (see [`crate::reform`]); default none.
    #[serde(default)]
    pub change_file: Option<std::path::PathBuf>,
    /// How long a formation change takes, s: each wingman's slot moves in a straight line at
    /// a steady rate from the one it flew to its new one, and the planner flies to that
    /// moving slot (see [`crate::transition`]); the tolerance is judged against the new
    /// slots. Default 0: the new slots at once.
    #[serde(default)]
    pub change_duration_s: f64,
}

fn custom() -> Shape {
    Shape::Custom
}
fn thirty() -> f64 {
    30.0
}
fn forty_five() -> f64 {
    45.0
}

/// What to do when the formation is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OnReached {
    /// Keep flying the same loop, holding the formation, until stopped.
    #[default]
    Hold,
    /// Stop streaming (and set `handback_mode` if given), then exit.
    HandBack,
}

/// `[mission]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionSection {
    /// Mission time runs this many times faster than the wall clock (for simulators run
    /// faster than real time; 1 for real vehicles).
    pub time_scale: f64,
    /// The solve must end this fraction of a horizon after it starts; the best solution so far
    /// is used when it does not.
    pub solve_deadline_fraction: f64,
    /// Put each vehicle in its guided/offboard mode after the setpoint stream has started.
    pub set_guided: bool,
    /// Stream wings-level trim this long before asking for guided mode, mission s.
    pub pre_stream_s: f64,
    /// Wait at most this long for every vehicle's first telemetry, mission s; then fly those
    /// that reported.
    pub startup_timeout_s: f64,
    /// What to do once the formation is reached.
    pub on_reached: OnReached,
    /// Mode to set when handing the vehicles back (reached, Ctrl-C, or horizons exhausted).
    pub handback_mode: Option<ModeSpec>,
    /// `[mission.reacquire]`: ask a vehicle for guided mode again when it fell out of it
    /// because our stream stopped (link loss, autopilot reboot); never when a pilot or another
    /// ground station changed its mode, nor with `set_guided = false`. Default: on, 1 s backoff
    /// doubling to 8 s, 8 requests.
    pub reacquire: Reacquire,
    /// A stale vehicle stays in the plan as an obstacle on its predicted track (its last
    /// reported speed and roll) for this long after its last report, mission s (default 10);
    /// then it drops out. A vehicle out of our control with fresh telemetry always is one.
    pub obstacle_prediction_s: f64,
    /// The bank a lost vehicle's autopilot turns at once our setpoints stop, rad: an obstacle
    /// track each way when its profile's fallback turns (ArduPlane's turn back to its GUIDED
    /// loiter, measured at about 55 degrees on ArduPlane SITL, whose ROLL_LIMIT_DEG is 65).
    /// The autopilot's, so it may exceed `aircraft.roll_max_rad`. Default: `roll_max_rad`.
    pub fallback_roll_rad: Option<f64>,
}

impl Default for MissionSection {
    fn default() -> Self {
        Self {
            time_scale: 1.0,
            solve_deadline_fraction: 0.5,
            set_guided: false,
            pre_stream_s: 0.5,
            startup_timeout_s: 10.0,
            on_reached: OnReached::Hold,
            handback_mode: None,
            reacquire: Reacquire::default(),
            obstacle_prediction_s: crate::driver::OBSTACLE_PREDICTION_S,
            fallback_roll_rad: None,
        }
    }
}

/// The whole mission config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    #[serde(default)]
    pub aircraft: AircraftParams,
    #[serde(default)]
    pub controller: RhcSection,
    #[serde(default)]
    pub solver: SolverSection,
    #[serde(default)]
    pub tolerance: ToleranceSection,
    #[serde(default)]
    pub leader: LeaderSection,
    #[serde(default)]
    pub mission: MissionSection,
    #[serde(default)]
    pub link: LinkConfig,
    pub formation: FormationSection,
    #[serde(rename = "vehicle")]
    pub vehicles: Vec<MissionVehicle>,
}

impl MissionConfig {
    pub fn controller_config(&self) -> ControllerConfig {
        ControllerConfig {
            aircraft: self.aircraft,
            controller: self.controller.clone(),
            solver: self.solver.clone(),
            tolerance: self.tolerance.clone(),
            leader: self.leader.clone(),
        }
    }

    /// The link layer's view of each vehicle (limits from `[aircraft]`).
    /// The `[link]` section with what it derives from the aircraft: `max_accel_mps2` (unless
    /// set), the most the aircraft can accelerate along its track (full thrust, or its drag at
    /// no thrust) and across it (at its roll limit), with a margin of half.
    pub fn link_config(&self) -> LinkConfig {
        let mut l = self.link.clone();
        if l.max_accel_mps2.is_none() {
            let a = &self.aircraft;
            let along = a.g_mps2 * a.thrust_max_n.max(a.drag_n) / a.weight_n;
            let bank = match a.turn_law {
                crate::model::TurnLaw::Sin => a.roll_max_rad.sin(),
                crate::model::TurnLaw::Tan => a.roll_max_rad.tan(),
            };
            let across = a.g_mps2 * a.turn_gain.max(1.0) * bank;
            let total = 1.5 * (along + across);
            l.max_accel_mps2 = total.is_finite().then_some(total.max(1.0));
        }
        l
    }

    pub fn vehicle_links(&self) -> Vec<VehicleLink> {
        self.vehicles
            .iter()
            .map(|v| VehicleLink {
                sys_id: v.sys_id,
                component_id: v.component_id,
                connection: v.connection.clone(),
                profile: v.profile,
                thrust_max_n: self.aircraft.thrust_max_n,
                roll_max_rad: self.aircraft.roll_max_rad,
            })
            .collect()
    }

    /// Each vehicle's slot (by fleet index), from `formation.shape` or the vehicles' own.
    pub fn slots(&self) -> Result<Vec<[f64; 4]>, Invalid> {
        let f = &self.formation;
        if f.shape == Shape::Custom {
            return Ok(self
                .vehicles
                .iter()
                .map(|v| v.slot.unwrap_or_default())
                .collect());
        }
        let placed = formation::slots(f.shape, self.vehicles.len(), f.spacing_m, f.angle_deg)
            .map_err(|e| Invalid::new("formation.shape", f.shape, &e))?;
        // The leader takes position 0, the others the next ones in config order.
        let leader = self.index_of(f.leader).unwrap_or(0);
        let mut next = 1;
        Ok((0..self.vehicles.len())
            .map(|i| {
                if i == leader {
                    placed[0]
                } else {
                    next += 1;
                    placed[next - 1]
                }
            })
            .collect())
    }

    /// Fleet index of a system id.
    pub fn index_of(&self, sys_id: SysId) -> Option<usize> {
        self.vehicles.iter().position(|v| v.sys_id == sys_id)
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        self.controller_config().validate()?;
        self.controller.validate_neighbours(self.vehicles.len())?;
        if self.vehicles.is_empty() {
            return Err(Invalid::new(
                "vehicle",
                0,
                "at least one [[vehicle]] is needed",
            ));
        }
        for (i, v) in self.vehicles.iter().enumerate() {
            if self.vehicles[..i].iter().any(|w| w.sys_id == v.sys_id) {
                return Err(Invalid::new(
                    &format!("vehicle[{i}].sys_id"),
                    v.sys_id,
                    "appears twice",
                ));
            }
            match (self.formation.shape, v.slot) {
                (Shape::Custom, None) => {
                    return Err(Invalid::new(
                        &format!("vehicle[{i}].slot"),
                        "missing",
                        "each vehicle needs a slot unless formation.shape places it",
                    ))
                }
                (Shape::Custom, Some(slot))
                    if slot.iter().any(|x| !(x.is_finite() && x.abs() <= 1e7)) =>
                {
                    return Err(Invalid::new(
                        &format!("vehicle[{i}].slot"),
                        slot,
                        "must be finite, each |value| <= 1e7",
                    ))
                }
                (shape, Some(slot)) if shape != Shape::Custom => {
                    return Err(Invalid::new(
                        &format!("vehicle[{i}].slot"),
                        slot,
                        "formation.shape places the vehicles: leave out their slots",
                    ))
                }
                _ => {}
            }
        }
        let f = &self.formation;
        if self.index_of(f.leader).is_none() {
            return Err(Invalid::new(
                "formation.leader",
                f.leader,
                "is not the sys_id of any [[vehicle]]",
            ));
        }
        for s in &f.successors {
            if self.index_of(*s).is_none() {
                return Err(Invalid::new(
                    "formation.successors",
                    s,
                    "is not the sys_id of any [[vehicle]]",
                ));
            }
        }
        crate::config::within("formation.spacing_m", f.spacing_m, 1e-3, 1e6)?;
        crate::config::within(
            "formation.change_duration_s",
            f.change_duration_s,
            0.0,
            3600.0,
        )?;
        if !(f.angle_deg.is_finite() && f.angle_deg >= 0.0 && f.angle_deg <= 90.0) {
            return Err(Invalid::new(
                "formation.angle_deg",
                f.angle_deg,
                "must be in [0, 90]",
            ));
        }
        let slots = self.slots()?;
        formation::check_distances(&slots, self.controller.d_safe_m, self.controller.d_com_m)
            .map_err(|e| {
                let key = if f.shape == Shape::Custom {
                    "vehicle.slot"
                } else {
                    "formation.spacing_m / formation.angle_deg"
                };
                Invalid::new(key, f.spacing_m, &e)
            })?;
        let m = &self.mission;
        crate::config::within("mission.time_scale", m.time_scale, 1e-3, 10_000.0)?;
        if !(m.solve_deadline_fraction > 0.0 && m.solve_deadline_fraction < 1.0) {
            return Err(Invalid::new(
                "mission.solve_deadline_fraction",
                m.solve_deadline_fraction,
                "must be in (0, 1)",
            ));
        }
        crate::config::within("mission.pre_stream_s", m.pre_stream_s, 0.0, 3600.0)?;
        crate::config::within(
            "mission.startup_timeout_s",
            m.startup_timeout_s,
            0.01,
            86_400.0,
        )?;
        crate::config::within(
            "mission.obstacle_prediction_s",
            m.obstacle_prediction_s,
            0.0,
            600.0,
        )?;
        if let Some(r) = m.fallback_roll_rad {
            crate::config::within("mission.fallback_roll_rad", r, 0.0, 1.4)?;
        }
        if let Err((key, value, why)) = m.reacquire.validate() {
            return Err(Invalid::new(key, value, why));
        }
        self.link
            .validate(&self.vehicle_links())
            .map_err(|e| Invalid::new("link", "", &e.to_string()))?;
        Ok(())
    }

    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        parse_toml(text, path, Self::validate)
    }

    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        let (text, p) = read_config(path)?;
        Self::from_toml(&text, &p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reacquire_and_obstacle_settings_are_typed_and_range_checked() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/configs/mission_paper_exp1.toml"
        );
        let text = std::fs::read_to_string(path).expect("shipped mission");
        let m = MissionConfig::from_toml(&text, "m.toml").expect("valid");
        assert_eq!(m.mission.reacquire, Reacquire::default());
        assert_eq!(m.mission.obstacle_prediction_s, 10.0);
        for (from, to, needle) in [
            (
                "backoff_s = 1.0",
                "backoff_s = -1.0",
                "mission.reacquire.backoff_s",
            ),
            (
                "backoff_max_s = 8.0",
                "backoff_max_s = 0.5",
                "mission.reacquire.backoff_max_s",
            ),
            (
                "attempts = 8",
                "attempts = 100000",
                "mission.reacquire.attempts",
            ),
            ("enabled = true", "enable = true", "enable"),
            (
                "obstacle_prediction_s = 10.0",
                "obstacle_prediction_s = inf",
                "mission.obstacle_prediction_s",
            ),
        ] {
            let bad = text.replacen(from, to, 1);
            let e = MissionConfig::from_toml(&bad, "m.toml")
                .expect_err(needle)
                .to_string();
            assert!(e.contains(needle), "{to}: {e}");
        }
        let off = text.replacen("enabled = true", "enabled = false", 1);
        let m = MissionConfig::from_toml(&off, "m.toml").expect("valid");
        assert!(!m.mission.reacquire.enabled);
    }
}
