//! Telemetry streams: which messages a vehicle sends, how often (simulated time), and how each is
//! built from the vehicle's state.
//!
//! Streams: HEARTBEAT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD, SYS_STATUS.
//! Rates come from `[rates_hz]` and change at run time with MAV_CMD_SET_MESSAGE_INTERVAL (interval
//! in µs of simulated time; -1 disables, 0 restores the default). `time_boot_ms` is simulated time.

use std::f64::consts::{PI, TAU};

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavSysStatusSensor, MavType, ATTITUDE_DATA,
    GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, SYS_STATUS_DATA,
    VFR_HUD_DATA,
};

use crate::config::{Personality, RatesConfig};
use crate::observe::Mode;

/// One periodic message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Heartbeat,
    GlobalPositionInt,
    LocalPositionNed,
    Attitude,
    VfrHud,
    SysStatus,
}

impl Stream {
    pub const ALL: [Stream; 6] = [
        Stream::Heartbeat,
        Stream::GlobalPositionInt,
        Stream::LocalPositionNed,
        Stream::Attitude,
        Stream::VfrHud,
        Stream::SysStatus,
    ];

    /// The MAVLink message id of the stream.
    pub fn message_id(self) -> u32 {
        match self {
            Stream::Heartbeat => 0,
            Stream::GlobalPositionInt => 33,
            Stream::LocalPositionNed => 32,
            Stream::Attitude => 30,
            Stream::VfrHud => 74,
            Stream::SysStatus => 1,
        }
    }

    pub fn from_message_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Per-stream interval (simulated seconds, `None` = off) and next due time.
#[derive(Debug, Clone)]
pub struct Streams {
    default_interval_s: [Option<f64>; 6],
    interval_s: [Option<f64>; 6],
    next_due_s: [f64; 6],
}

fn interval_of(rate_hz: f64) -> Option<f64> {
    (rate_hz > 0.0).then(|| 1.0 / rate_hz)
}

impl Streams {
    pub fn new(rates: &RatesConfig) -> Self {
        let d = [
            interval_of(rates.heartbeat),
            interval_of(rates.global_position_int),
            interval_of(rates.local_position_ned),
            interval_of(rates.attitude),
            interval_of(rates.vfr_hud),
            interval_of(rates.sys_status),
        ];
        Self {
            default_interval_s: d,
            interval_s: d,
            next_due_s: [0.0; 6],
        }
    }

    /// Applies MAV_CMD_SET_MESSAGE_INTERVAL's param2 (µs; -1 off, 0 default).
    /// Returns false if the value is not acceptable.
    pub fn set_interval_us(&mut self, s: Stream, param2_us: f32, now_s: f64) -> bool {
        let i = s.index();
        let p = f64::from(param2_us);
        if !p.is_finite() {
            return false;
        }
        self.interval_s[i] = if p == -1.0 {
            None
        } else if p == 0.0 {
            self.default_interval_s[i]
        } else if p >= 1000.0 {
            Some(p * 1.0e-6)
        } else {
            // Below 1 ms (1 kHz) or another negative value: refuse.
            return false;
        };
        self.next_due_s[i] = now_s;
        true
    }

    /// Current interval of a stream (None = off).
    pub fn interval_s(&self, s: Stream) -> Option<f64> {
        self.interval_s[s.index()]
    }

    /// Streams due at `now_s`; advances their schedule.
    pub fn take_due(&mut self, now_s: f64, out: &mut Vec<Stream>) {
        for s in Stream::ALL {
            let i = s.index();
            if let Some(iv) = self.interval_s[i] {
                if self.next_due_s[i] <= now_s + 1e-9 {
                    out.push(s);
                    self.next_due_s[i] += iv;
                    if self.next_due_s[i] <= now_s {
                        // Fell behind (e.g. the process stalled): skip, don't burst.
                        self.next_due_s[i] = now_s + iv;
                    }
                }
            }
        }
    }

    /// The earliest due time of any enabled stream.
    pub fn next_due_s(&self) -> Option<f64> {
        (0..6)
            .filter(|&i| self.interval_s[i].is_some())
            .map(|i| self.next_due_s[i])
            .reduce(f64::min)
    }
}

/// Everything a telemetry message reports, already with noise applied.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    pub time_s: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub altitude_m: f64,
    pub origin_alt_m: f64,
    /// Ground velocity North / East, m/s.
    pub vn_mps: f64,
    pub ve_mps: f64,
    pub airspeed_mps: f64,
    pub heading_rad: f64,
    pub roll_rad: f64,
    pub roll_rate_rps: f64,
    pub yaw_rate_rps: f64,
    pub throttle_frac: f64,
    pub mode: Mode,
    pub armed: bool,
    pub personality: Personality,
}

/// Heading wrapped to [0, 2π).
pub fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// Angle wrapped to (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = wrap_2pi(a);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

fn time_ms(t: f64) -> u32 {
    (t * 1000.0).round().clamp(0.0, f64::from(u32::MAX)) as u32
}

fn sat_i16(x: f64) -> i16 {
    x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// HEARTBEAT base_mode for the mode / armed state.
pub fn base_mode(mode: Mode, armed: bool) -> MavModeFlag {
    let mut m = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        m |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    if mode == Mode::Guided {
        m |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    m
}

/// Builds the message of `stream` from `s`.
pub fn build(stream: Stream, s: &Snapshot) -> MavMessage {
    let t = time_ms(s.time_s);
    let hdg = wrap_2pi(s.heading_rad);
    match stream {
        Stream::Heartbeat => MavMessage::HEARTBEAT(match s.personality {
            Personality::Generic => HEARTBEAT_DATA {
                custom_mode: s.mode.custom_mode(),
                mavtype: MavType::MAV_TYPE_FIXED_WING,
                autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
                base_mode: base_mode(s.mode, s.armed),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            },
            Personality::ArdupilotPlane => HEARTBEAT_DATA {
                custom_mode: crate::ardupilot::custom_mode(s.mode),
                mavtype: MavType::MAV_TYPE_FIXED_WING,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: crate::ardupilot::base_mode(s.mode, s.armed),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            },
        }),
        Stream::GlobalPositionInt => MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: t,
            lat: (s.lat_deg * 1.0e7).round() as i32,
            lon: (s.lon_deg * 1.0e7).round() as i32,
            alt: ((s.origin_alt_m + s.altitude_m) * 1000.0).round() as i32,
            relative_alt: (s.altitude_m * 1000.0).round() as i32,
            vx: sat_i16(s.vn_mps * 100.0),
            vy: sat_i16(s.ve_mps * 100.0),
            vz: 0,
            hdg: ((hdg.to_degrees() * 100.0).round() as u32 % 36000) as u16,
        }),
        Stream::LocalPositionNed => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t,
            x: s.x_m as f32,
            y: s.y_m as f32,
            z: -s.altitude_m as f32,
            vx: s.vn_mps as f32,
            vy: s.ve_mps as f32,
            vz: 0.0,
        }),
        Stream::Attitude => MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t,
            roll: s.roll_rad as f32,
            pitch: 0.0,
            yaw: wrap_pi(s.heading_rad) as f32,
            rollspeed: s.roll_rate_rps as f32,
            pitchspeed: 0.0,
            yawspeed: s.yaw_rate_rps as f32,
        }),
        Stream::VfrHud => MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: s.airspeed_mps as f32,
            groundspeed: s.vn_mps.hypot(s.ve_mps) as f32,
            alt: (s.origin_alt_m + s.altitude_m) as f32,
            climb: 0.0,
            heading: (hdg.to_degrees().round() as i16).rem_euclid(360),
            throttle: (s.throttle_frac * 100.0).round().clamp(0.0, 100.0) as u16,
        }),
        Stream::SysStatus => {
            let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION;
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: sensors,
                onboard_control_sensors_health: sensors,
                load: 100,
                voltage_battery: 12600,
                current_battery: -1,
                battery_remaining: -1,
                ..SYS_STATUS_DATA::default()
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps() {
        assert!((wrap_pi(PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_2pi(-0.1) - (TAU - 0.1)).abs() < 1e-12);
    }

    #[test]
    fn schedule_keeps_rate() {
        let mut st = Streams::new(&RatesConfig::default());
        let mut out = Vec::new();
        let mut t = 0.0;
        while t < 10.0 {
            st.take_due(t, &mut out);
            t += 0.001;
        }
        let n = out.iter().filter(|s| **s == Stream::Attitude).count();
        assert!((199..=201).contains(&n), "{n}");
    }
}
