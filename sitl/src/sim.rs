//! One simulated vehicle without any I/O: plant, autopilot modes, setpoints, telemetry schedule.
//!
//! The vehicle task feeds it time ([`VehicleSim::advance_to`]) and decoded messages
//! ([`VehicleSim::handle`]) and sends whatever messages it returns. The plant is stepped at the
//! fixed `physics_dt_s`; the vehicle's own time is always a whole number of steps, and telemetry
//! is stamped with that time.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use mavlink::dialects::common::MavMessage;
use mavlink::MavHeader;

use crate::ardupilot::{self, ArduPlane};
use crate::config::{FleetConfig, Personality, PlantConfig, VehicleConfig};
use crate::geo::TangentPlane;
use crate::observe::{Mode, TrueState, VehicleStats};
use crate::plant::Plant;
use crate::setpoint;
use crate::telemetry::{self, Snapshot, Stream, Streams};

/// A vehicle's simulation state.
#[derive(Debug)]
pub struct VehicleSim {
    pub(crate) sys_id: u8,
    pub(crate) personality: Personality,
    /// The generic personality's plant (unused by `ardupilot-plane`, which flies `ardu.plant`).
    pub(crate) plant: Plant,
    /// The `ardupilot-plane` autopilot and plant; None for the generic personality.
    ardu: Option<Box<ArduPlane>>,
    pub(crate) streams: Streams,
    pub(crate) mode: Mode,
    pub(crate) armed: bool,
    pub(crate) require_arming: bool,
    setpoint_timeout_s: f64,
    setpoint_max_late_s: f64,
    /// `time_boot_ms` of the last setpoint applied (generic), if it was stamped.
    last_setpoint_stamp_ms: Option<u32>,
    /// Last valid guided setpoint: roll rad, thrust fraction 0..1.
    roll_sp_rad: f64,
    thrust_sp_frac: f64,
    last_setpoint_s: f64,
    steps: u64,
    dt_s: f64,
    altitude_m: f64,
    origin_alt_m: f64,
    plane: TangentPlane,
    position_noise: Option<Normal<f64>>,
    heading_noise: Option<Normal<f64>>,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) stats: VehicleStats,
    /// Simulated time of the last reboot: `time_boot_ms` counts from it.
    boot_at_s: f64,
    /// The mode it starts in (and comes up in after a reboot).
    boot_mode: Mode,
    /// The configured stream rates (restored by a reboot).
    rates: crate::config::RatesConfig,
    /// Per-kind budget of warning lines ([`crate::warn`]).
    pub(crate) warns: wingman_common::WarnLimiter<&'static str>,
}

fn normal(std: f64) -> Option<Normal<f64>> {
    if std > 0.0 {
        Normal::new(0.0, std).ok()
    } else {
        None
    }
}

impl VehicleSim {
    pub fn new(fleet: &FleetConfig, v: &VehicleConfig) -> Self {
        let plant = Plant::new(fleet.aircraft_of(v), fleet.plant_options(), v.state);
        let PlantConfig {
            position_noise_std_m,
            heading_noise_std_rad,
            ..
        } = fleet.plant;
        let personality = fleet.personality;
        let ap_cfg = fleet.ardupilot_plane();
        let ardu = (personality == Personality::ArdupilotPlane).then(|| {
            let wind = (fleet.plant.wind_north_mps, fleet.plant.wind_east_mps);
            Box::new(ArduPlane::new(&ap_cfg, wind, v.state))
        });
        // Validated on load; LOITER if somehow not a flown mode.
        let initial_mode = match personality {
            Personality::Generic => Mode::Cruise,
            Personality::ArdupilotPlane => {
                ardupilot::mode_by_name(&ap_cfg.initial_mode).unwrap_or(Mode::Loiter)
            }
        };
        let mut sim = Self {
            sys_id: v.sys_id,
            personality,
            ardu,
            thrust_sp_frac: plant.trim_thrust_n() / plant.aircraft().thrust_max_n,
            plant,
            streams: Streams::new(&fleet.rates_hz),
            mode: initial_mode,
            armed: !fleet.require_arming,
            require_arming: fleet.require_arming,
            setpoint_timeout_s: fleet.setpoint_timeout_s,
            setpoint_max_late_s: fleet.setpoint_max_late_s,
            last_setpoint_stamp_ms: None,
            roll_sp_rad: 0.0,
            last_setpoint_s: 0.0,
            steps: 0,
            dt_s: fleet.physics_dt_s,
            altitude_m: v.altitude_m,
            origin_alt_m: fleet.origin.alt_m,
            plane: TangentPlane::new(fleet.origin.lat_deg, fleet.origin.lon_deg),
            position_noise: normal(position_noise_std_m),
            heading_noise: normal(heading_noise_std_rad),
            rng: ChaCha8Rng::seed_from_u64(fleet.seed ^ (u64::from(v.sys_id) << 32)),
            stats: VehicleStats::default(),
            boot_at_s: 0.0,
            boot_mode: initial_mode,
            rates: fleet.rates_hz,
            warns: wingman_common::WarnLimiter::default(),
        };
        sim.apply_mode_command();
        if let Some(a) = sim.ardu.as_mut() {
            a.enter(initial_mode);
        }
        sim
    }

    /// The vehicle's own simulated time (a whole number of physics steps).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// Time since the autopilot (last) booted, s: what its `time_boot_ms` counts.
    pub fn boot_time_s(&self) -> f64 {
        self.time_s() - self.boot_at_s
    }

    /// Steps the plant until the next step would pass `t`.
    pub fn advance_to(&mut self, t: f64) {
        if self.ardu.is_some() {
            return self.advance_ardupilot_to(t);
        }
        while (self.steps + 1) as f64 * self.dt_s <= t + 1e-9 {
            if self.mode == Mode::Guided
                && self.time_s() - self.last_setpoint_s >= self.setpoint_timeout_s - 1e-9
            {
                tracing::info!(
                    sys_id = self.sys_id,
                    t = self.time_s(),
                    "setpoint timeout: GUIDED -> CRUISE"
                );
                self.stats.setpoint_timeouts += 1;
                self.set_mode(Mode::Cruise);
            }
            self.plant.step(self.dt_s);
            self.steps += 1;
        }
    }

    /// `advance_to` of the `ardupilot-plane` personality: per-axis GUIDED fallbacks, mode kept.
    fn advance_ardupilot_to(&mut self, t: f64) {
        let Some(a) = self.ardu.as_mut() else {
            return;
        };
        while (self.steps + 1) as f64 * self.dt_s <= t + 1e-9 {
            let now = self.steps as f64 * self.dt_s;
            let fell = a.step(self.mode, now, self.dt_s);
            if fell.roll {
                tracing::info!(
                    sys_id = self.sys_id,
                    t = now,
                    "roll target timeout: GUIDED loiter"
                );
                self.stats.roll_fallbacks += 1;
                self.stats.setpoint_timeouts += 1;
            }
            if fell.throttle {
                tracing::info!(
                    sys_id = self.sys_id,
                    t = now,
                    "throttle target timeout: TECS"
                );
                self.stats.throttle_fallbacks += 1;
                self.stats.setpoint_timeouts += 1;
            }
            self.steps += 1;
        }
    }

    /// The next simulated time something happens on its own (telemetry, setpoint timeout).
    pub fn next_event_s(&self) -> Option<f64> {
        if let Some(a) = &self.ardu {
            return [
                self.streams.next_due_s(),
                a.next_fallback_s(self.mode, self.dt_s),
            ]
            .into_iter()
            .flatten()
            .reduce(f64::min);
        }
        let timeout = (self.mode == Mode::Guided)
            .then_some(self.last_setpoint_s + self.setpoint_timeout_s + self.dt_s);
        [self.streams.next_due_s(), timeout]
            .into_iter()
            .flatten()
            .reduce(f64::min)
    }

    /// Appends the telemetry due now.
    pub fn telemetry_due(&mut self, out: &mut Vec<MavMessage>) {
        let mut due = Vec::new();
        self.streams.take_due(self.time_s(), &mut due);
        if due.is_empty() {
            return;
        }
        let snap = self.snapshot();
        out.extend(due.into_iter().map(|s| telemetry::build(s, &snap)));
    }

    /// One message now, for MAV_CMD_REQUEST_MESSAGE.
    pub(crate) fn message_now(&mut self, s: Stream) -> MavMessage {
        let snap = self.snapshot();
        telemetry::build(s, &snap)
    }

    fn snapshot(&mut self) -> Snapshot {
        let st = self.plant.state;
        let (mut x, mut y, mut heading, airspeed, roll, roll_rate, yaw_rate, throttle, (vn, ve)) =
            match &self.ardu {
                None => {
                    let d = self.plant.derivative_now();
                    (
                        st.x_m,
                        st.y_m,
                        st.psi_rad,
                        st.v_mps,
                        st.roll_rad,
                        d.roll,
                        d.psi,
                        st.thrust_n / self.plant.aircraft().thrust_max_n,
                        self.plant.ground_velocity(),
                    )
                }
                Some(a) => {
                    let s = a.plant.state;
                    let d = a.plant.derivative_now();
                    (
                        s.x_m,
                        s.y_m,
                        s.psi_rad,
                        s.v_mps * a.hud_airspeed_ratio,
                        s.roll_rad,
                        d.roll,
                        d.psi,
                        a.plant.throttle_frac(),
                        a.plant.ground_velocity(),
                    )
                }
            };
        if let Some(n) = self.position_noise {
            x += n.sample(&mut self.rng);
            y += n.sample(&mut self.rng);
        }
        if let Some(n) = self.heading_noise {
            heading += n.sample(&mut self.rng);
        }
        let (lat_deg, lon_deg) = self.plane.to_geodetic(x, y);
        Snapshot {
            time_s: self.boot_time_s(),
            lat_deg,
            lon_deg,
            x_m: x,
            y_m: y,
            altitude_m: self.altitude_m,
            origin_alt_m: self.origin_alt_m,
            vn_mps: vn,
            ve_mps: ve,
            airspeed_mps: airspeed,
            heading_rad: heading,
            roll_rad: roll,
            roll_rate_rps: roll_rate,
            yaw_rate_rps: yaw_rate,
            throttle_frac: throttle,
            mode: self.mode,
            armed: self.armed,
            personality: self.personality,
        }
    }

    /// Ground truth now.
    pub fn true_state(&self) -> TrueState {
        if let Some(a) = &self.ardu {
            let s = a.plant.state;
            return TrueState {
                v_mps: s.v_mps,
                psi_rad: s.psi_rad,
                x_m: s.x_m,
                y_m: s.y_m,
                roll_rad: s.roll_rad,
                thrust_n: a.plant.thrust_n(),
                mode: self.mode,
                sim_time_s: self.time_s(),
            };
        }
        let s = self.plant.state;
        TrueState {
            v_mps: s.v_mps,
            psi_rad: s.psi_rad,
            x_m: s.x_m,
            y_m: s.y_m,
            roll_rad: s.roll_rad,
            thrust_n: s.thrust_n,
            mode: self.mode,
            sim_time_s: self.time_s(),
        }
    }

    pub fn stats(&self) -> VehicleStats {
        self.stats
    }

    /// The autopilot restarts now (fault injection): `time_boot_ms` counts from 0 again, the
    /// stream rates are the configured ones, it is in its start mode (disarmed if arming is
    /// required) and has no setpoint; the aircraft flies on where it was.
    pub fn reboot(&mut self) {
        tracing::info!(sys_id = self.sys_id, t = self.time_s(), "autopilot reboot");
        self.boot_at_s = self.time_s();
        self.last_setpoint_stamp_ms = None;
        self.streams = Streams::new(&self.rates);
        self.armed = !self.require_arming;
        self.stats.reboots += 1;
        self.set_mode(self.boot_mode);
    }

    /// Another ground station sets `mode` (fault injection).
    pub fn mode_from_other_station(&mut self, mode: Mode) {
        tracing::info!(
            sys_id = self.sys_id,
            t = self.time_s(),
            ?mode,
            "mode set by another ground station"
        );
        self.stats.external_mode_changes += 1;
        self.set_mode(mode);
    }

    /// Whether a message with this target system is for us.
    pub(crate) fn addressed(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.sys_id
    }

    /// Changes mode; entering GUIDED starts from the current command and restarts the timeout.
    pub(crate) fn set_mode(&mut self, mode: Mode) {
        if let Some(a) = self.ardu.as_mut() {
            // ArduPlane: switching to the mode it is in changes nothing.
            if mode != self.mode {
                self.mode = mode;
                a.enter(mode);
            }
            return;
        }
        if mode == Mode::Guided && self.mode != Mode::Guided {
            self.last_setpoint_s = self.time_s();
            self.roll_sp_rad = self.plant.roll_cmd_rad();
            self.thrust_sp_frac = self.plant.thrust_cmd_n() / self.plant.aircraft().thrust_max_n;
        }
        self.mode = mode;
        self.apply_mode_command();
    }

    fn apply_mode_command(&mut self) {
        match self.mode {
            // The generic personality flies only CRUISE and GUIDED.
            Mode::Cruise | Mode::Loiter | Mode::Rtl | Mode::Fbwa => {
                let trim = self.plant.trim_thrust_n();
                self.plant.command(0.0, trim);
            }
            Mode::Guided => {
                let t = self.thrust_sp_frac * self.plant.aircraft().thrust_max_n;
                self.plant.command(self.roll_sp_rad, t);
            }
        }
    }

    /// Handles one decoded message at the vehicle's current time; replies go to `out`.
    /// SET_MODE is deprecated in common.xml but still sent by some ground stations.
    #[allow(deprecated)]
    pub fn handle(&mut self, _header: &MavHeader, msg: &MavMessage, out: &mut Vec<MavMessage>) {
        match msg {
            MavMessage::SET_ATTITUDE_TARGET(d) if self.addressed(d.target_system) => {
                self.on_setpoint(d)
            }
            MavMessage::COMMAND_LONG(d)
                if self.addressed(d.target_system) && addressed_comp(d.target_component) =>
            {
                self.stats.commands += 1;
                let p = [
                    d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7,
                ];
                let result = self.command(d.command, p, out);
                out.push(crate::commands::ack(d.command, result));
            }
            MavMessage::COMMAND_INT(d)
                if self.addressed(d.target_system) && addressed_comp(d.target_component) =>
            {
                self.stats.commands += 1;
                out.push(crate::commands::ack(
                    d.command,
                    mavlink::dialects::common::MavResult::MAV_RESULT_UNSUPPORTED,
                ));
            }
            MavMessage::TIMESYNC(d) => out.extend(crate::timesync::answer(d, self.boot_time_s())),
            MavMessage::SET_MODE(d) if d.target_system == self.sys_id => {
                self.stats.commands += 1;
                let result =
                    self.set_mode_request(f32::from(d.base_mode.bits()), d.custom_mode as f32);
                out.push(crate::commands::ack(
                    mavlink::dialects::common::MavCmd::MAV_CMD_DO_SET_MODE,
                    result,
                ));
            }
            _ => {}
        }
    }

    /// Whether a SET_ATTITUDE_TARGET is for this vehicle (counted even while lost).
    pub fn is_setpoint_for_me(&self, msg: &MavMessage) -> bool {
        matches!(msg, MavMessage::SET_ATTITUDE_TARGET(d) if self.addressed(d.target_system))
    }

    fn on_setpoint(&mut self, d: &mavlink::dialects::common::SET_ATTITUDE_TARGET_DATA) {
        if self.mode != Mode::Guided || !self.armed {
            self.stats.setpoints_rejected += 1;
            self.stats.setpoints_rejected_not_guided += 1;
            tracing::debug!(sys_id = self.sys_id, "setpoint ignored: not in GUIDED");
            return;
        }
        if let Some(a) = self.ardu.as_mut() {
            match ardupilot::decode(d) {
                Ok(t) => {
                    self.stats.setpoints_accepted += 1;
                    let now = self.steps as f64 * self.dt_s;
                    a.on_target(t, now, self.mode);
                    self.last_setpoint_s = now;
                }
                Err(e) => {
                    self.stats.setpoints_rejected += 1;
                    if let Some(suppressed) = self.warn_budget("setpoint") {
                        tracing::warn!(sys_id = self.sys_id, error = %e, suppressed, "SET_ATTITUDE_TARGET rejected, keeping last targets");
                    }
                }
            }
            return;
        }
        let late = setpoint::lateness(
            d.time_boot_ms,
            self.boot_time_s(),
            self.last_setpoint_stamp_ms,
            self.setpoint_max_late_s,
        );
        if let Some(why) = late {
            self.stats.setpoints_rejected += 1;
            self.stats.setpoints_late += 1;
            tracing::debug!(
                sys_id = self.sys_id,
                time_boot_ms = d.time_boot_ms,
                "setpoint dropped: {why}"
            );
            return;
        }
        match setpoint::decode(d, self.roll_sp_rad, self.thrust_sp_frac) {
            Ok((roll, thrust)) => {
                self.stats.setpoints_accepted += 1;
                if setpoint::plausible_stamp(
                    d.time_boot_ms,
                    self.boot_time_s(),
                    self.setpoint_max_late_s,
                ) {
                    self.last_setpoint_stamp_ms = Some(d.time_boot_ms);
                }
                self.roll_sp_rad = roll;
                self.thrust_sp_frac = thrust;
                self.last_setpoint_s = self.time_s();
                self.apply_mode_command();
            }
            Err(e) => {
                self.stats.setpoints_rejected += 1;
                if let Some(suppressed) = self.warn_budget("setpoint") {
                    tracing::warn!(sys_id = self.sys_id, error = %e, suppressed, "SET_ATTITUDE_TARGET rejected, keeping last setpoint");
                }
            }
        }
    }
}

fn addressed_comp(target_component: u8) -> bool {
    target_component == 0 || target_component == 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::telemetry::Stream;
    use mavlink::dialects::common::{MavCmd, MavResult, COMMAND_LONG_DATA};

    fn fleet(extra: &str) -> FleetConfig {
        let s = format!(
            "{extra}\n[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n\
             [[vehicle]]\nsys_id = 4\nstate = [20.0, 0.0, 0.0, 0.0]\n"
        );
        FleetConfig::from_toml_str(&s).unwrap_or_else(|e| panic!("{e}"))
    }

    fn header() -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        }
    }

    fn cmd(sim: &mut VehicleSim, command: MavCmd, p1: f32, p2: f32) -> MavResult {
        let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command,
            target_system: 4,
            target_component: 1,
            ..COMMAND_LONG_DATA::default()
        });
        let mut out = Vec::new();
        sim.handle(&header(), &m, &mut out);
        match out.last() {
            Some(MavMessage::COMMAND_ACK(a)) if a.command == command => a.result,
            other => panic!("no ack: {other:?}"),
        }
    }

    #[test]
    fn require_arming_gates_guided() {
        let cfg = fleet("require_arming = true");
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        assert!(!sim.armed);
        let guided = (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 2.0);
        assert_eq!(
            cmd(&mut sim, guided.0, guided.1, guided.2),
            MavResult::MAV_RESULT_DENIED
        );
        assert_eq!(
            cmd(&mut sim, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(
            cmd(&mut sim, guided.0, guided.1, guided.2),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(sim.mode, Mode::Guided);
        assert_eq!(
            cmd(&mut sim, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(sim.mode, Mode::Cruise);
        // Base mode without CUSTOM_MODE_ENABLED is refused.
        assert_eq!(
            cmd(&mut sim, guided.0, 0.0, 2.0),
            MavResult::MAV_RESULT_DENIED
        );
    }

    #[test]
    fn a_reboot_restarts_the_clock_and_the_mode_but_not_the_flight() {
        let cfg = fleet("");
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        assert_eq!(
            cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 2.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        sim.advance_to(10.0);
        let before = sim.true_state();
        assert!(sim
            .streams
            .set_interval_us(Stream::GlobalPositionInt, 1e6, 10.0));
        sim.reboot();
        assert_eq!(sim.mode, Mode::Cruise);
        assert_eq!(sim.stats.reboots, 1);
        assert_eq!(sim.streams.interval_s(Stream::GlobalPositionInt), Some(0.1));
        match sim.message_now(Stream::GlobalPositionInt) {
            MavMessage::GLOBAL_POSITION_INT(g) => assert_eq!(g.time_boot_ms, 0),
            other => panic!("{other:?}"),
        }
        assert_eq!(sim.true_state().x_m, before.x_m, "the aircraft flies on");
        sim.mode_from_other_station(Mode::Guided);
        assert_eq!(
            (sim.mode, sim.stats.external_mode_changes),
            (Mode::Guided, 1)
        );
    }

    #[test]
    fn timeout_reverts_exactly_after_setpoint_timeout() {
        let cfg = fleet("setpoint_timeout_s = 0.5");
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        assert_eq!(
            cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 2.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        sim.advance_to(0.495);
        assert_eq!(sim.mode, Mode::Guided);
        sim.advance_to(0.51);
        assert_eq!(sim.mode, Mode::Cruise);
        assert_eq!(sim.stats.setpoint_timeouts, 1);
    }

    fn plane_setpoint(roll: f64, thrust: f32, mask: u8) -> MavMessage {
        MavMessage::SET_ATTITUDE_TARGET(mavlink::dialects::common::SET_ATTITUDE_TARGET_DATA {
            q: setpoint::quaternion_from_euler(roll, 0.0, 0.0),
            thrust,
            type_mask: mavlink::dialects::common::AttitudeTargetTypemask::from_bits_retain(mask),
            target_system: 4,
            ..Default::default()
        })
    }

    fn targets(sim: &VehicleSim) -> (Option<f64>, Option<f64>) {
        sim.ardu
            .as_ref()
            .map_or((None, None), |a| a.guided_targets())
    }

    #[test]
    fn arduplane_axes_fall_back_separately_after_guided_timeout() {
        let cfg = fleet("personality = \"ardupilot-plane\"");
        let mut cfg = cfg;
        cfg.vehicles[0].state = [22.0, 0.0, 0.0, 0.0];
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        assert_eq!(sim.mode, Mode::Loiter);
        assert_eq!(
            cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let mut out = Vec::new();
        // t = 0: roll + thrust (0x86); t = 1: roll only (0xC6).
        sim.handle(&header(), &plane_setpoint(0.3, 0.8, 0x86), &mut out);
        sim.advance_to(1.0);
        sim.handle(&header(), &plane_setpoint(0.2, 0.1, 0xC6), &mut out);
        let (r, u) = targets(&sim);
        assert!(r.is_some_and(|r| (r - 0.2).abs() < 1e-6) && u == Some(0.800000011920929));
        sim.advance_to(2.995);
        assert!(targets(&sim).1.is_some());
        sim.advance_to(3.01);
        let (r, u) = targets(&sim);
        assert!(
            r.is_some() && u.is_none(),
            "throttle falls back 3 s after its target"
        );
        assert_eq!(sim.stats.throttle_fallbacks, 1);
        sim.advance_to(3.995);
        assert!(targets(&sim).0.is_some());
        let ap = cfg.ardupilot_plane();
        let trim_n = ap.trim_throttle_frac * ap.thrust_max_n;
        assert!(
            (sim.true_state().thrust_n - trim_n).abs() < 1e-9,
            "trim throttle (slewed)"
        );
        sim.advance_to(4.01);
        assert_eq!(targets(&sim), (None, None));
        assert_eq!(sim.stats.roll_fallbacks, 1);
        assert_eq!(sim.stats.setpoint_timeouts, 2);
        assert_eq!(sim.mode, Mode::Guided, "the mode stays GUIDED");
        // Then it loiters around the point where GUIDED was entered: right turns.
        sim.advance_to(120.0);
        let t = sim.true_state();
        assert!(t.roll_rad > 0.3 && t.mode == Mode::Guided, "{t:?}");
    }

    #[test]
    fn arduplane_ignores_setpoints_outside_guided_and_masked_axes() {
        let mut cfg = fleet("personality = \"ardupilot-plane\"");
        cfg.vehicles[0].state = [22.0, 0.0, 0.0, 0.0];
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        let mut out = Vec::new();
        for mode in [7.0, 12.0, 11.0, 5.0] {
            assert_eq!(
                cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, mode),
                MavResult::MAV_RESULT_ACCEPTED
            );
            sim.handle(&header(), &plane_setpoint(0.3, 0.8, 0x86), &mut out);
        }
        assert_eq!(sim.stats.setpoints_rejected_not_guided, 4);
        assert_eq!(targets(&sim), (None, None));
        for denied in [0.0, 1.0, 2.0, 10.0, 13.0, 14.0, 15.5, -1.0] {
            assert_eq!(
                cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, denied),
                MavResult::MAV_RESULT_DENIED,
                "mode {denied}"
            );
        }
        assert_eq!(sim.mode, Mode::Fbwa);
        assert_eq!(
            cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        // 0x87: no attitude, thrust only; 0xC6: roll only; 0x40: bit 7 clear = roll (no thrust).
        sim.handle(&header(), &plane_setpoint(0.3, 0.8, 0x87), &mut out);
        assert_eq!(targets(&sim), (None, Some(0.800000011920929)));
        sim.handle(&header(), &plane_setpoint(-0.2, 0.1, 0xC6), &mut out);
        let (r, u) = targets(&sim);
        assert!(r.is_some_and(|r| (r + 0.2).abs() < 1e-6) && u == Some(0.800000011920929));
        sim.handle(&header(), &plane_setpoint(0.1, 0.3, 0x40), &mut out);
        let (r, u) = targets(&sim);
        assert!(r.is_some_and(|r| (r - 0.1).abs() < 1e-6) && u == Some(0.800000011920929));
        assert_eq!(sim.stats.setpoints_accepted, 3);
    }

    fn stamped(roll: f64, stamp_ms: u32) -> MavMessage {
        MavMessage::SET_ATTITUDE_TARGET(mavlink::dialects::common::SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: stamp_ms,
            q: setpoint::quaternion_from_euler(roll, 0.0, 0.0),
            thrust: 0.5,
            type_mask: mavlink::dialects::common::AttitudeTargetTypemask::from_bits_retain(7),
            target_system: 4,
            ..Default::default()
        })
    }

    #[test]
    fn late_or_overtaken_stamped_setpoints_are_dropped_and_timesync_is_answered() {
        let cfg = fleet("setpoint_timeout_s = 10.0");
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        cmd(&mut sim, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 2.0);
        let mut out = Vec::new();
        sim.advance_to(2.0);
        sim.handle(&header(), &stamped(0.2, 1900), &mut out);
        assert!((sim.roll_sp_rad - 0.2).abs() < 1e-6);
        // Overtaken on the way: older than the one being flown.
        sim.handle(&header(), &stamped(0.4, 1800), &mut out);
        // Meant for 1.4 s, arriving at 2.0: later than setpoint_max_late_s = 0.5.
        sim.advance_to(2.0);
        sim.handle(&header(), &stamped(0.4, 1400), &mut out);
        assert!((sim.roll_sp_rad - 0.2).abs() < 1e-6);
        assert_eq!(sim.stats.setpoints_late, 2);
        // Not stamped (0): always on time.
        sim.handle(&header(), &stamped(0.3, 0), &mut out);
        assert!((sim.roll_sp_rad - 0.3).abs() < 1e-6);
        assert!(out.is_empty());
        let req =
            MavMessage::TIMESYNC(mavlink::dialects::common::TIMESYNC_DATA { tc1: 0, ts1: 42 });
        sim.handle(&header(), &req, &mut out);
        assert!(
            matches!(out.as_slice(), [MavMessage::TIMESYNC(r)] if r.ts1 == 42 && r.tc1 == 2_000_000_000),
            "{out:?}"
        );
    }

    #[test]
    fn wind_moves_the_ground_track_and_noise_only_the_telemetry() {
        let cfg = fleet("[plant]\nwind_east_mps = 5.0\nposition_noise_std_m = 2.0\nheading_noise_std_rad = 0.05");
        let mut sim = VehicleSim::new(&cfg, &cfg.vehicles[0]);
        sim.advance_to(10.0);
        let t = sim.true_state();
        assert!(
            (t.x_m - 200.0).abs() < 1e-6 && (t.y_m - 50.0).abs() < 1e-6,
            "{t:?}"
        );
        assert_eq!(t.psi_rad, 0.0);
        let mut dev = 0.0;
        for _ in 0..200 {
            if let MavMessage::LOCAL_POSITION_NED(p) = sim.message_now(Stream::LocalPositionNed) {
                dev += (f64::from(p.y) - 50.0).powi(2);
            }
        }
        let std = (dev / 200.0).sqrt();
        assert!((1.5..2.5).contains(&std), "position noise std {std}");
        assert_eq!(sim.true_state(), t, "noise must not touch the ground truth");
    }
}
