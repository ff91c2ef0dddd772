//! `wingman plan`: the horizon driver ([`crate::driver`]) run offline with the exact model as the
//! plant — the driver solves at each boundary, the model flies the first m optimized steps, until
//! the formation is reached or `max_horizons` is done. This file is only that plant and the
//! record it samples for the figures; the loop and the verdict are the driver's.

use crate::config::{ConfigError, PlanConfig};
use crate::de::DeError;
use crate::driver::{Commands, Driver, DriverSetup, Step};
use crate::horizon::VehicleView;
use crate::model::{AircraftParams, Arc, Control, State};
use crate::record::{HorizonRecord, RunRecord, Sample};
use crate::vehicle::Telemetry;

pub use crate::closest::pair_range;

/// Why a plan could not run.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("solver: {0}")]
    Solver(#[from] DeError),
}

/// Run the whole reconfiguration; `progress` sees each horizon as it is closed.
pub fn run(
    cfg: &PlanConfig,
    progress: &mut dyn FnMut(&HorizonRecord),
) -> Result<RunRecord, PlanError> {
    let cc = cfg.controller_config();
    cfg.fleet.validate().map_err(|e| e.at("plan config"))?;
    let params = cc.planner_params().map_err(|e| e.at("plan config"))?;
    let n = cfg.fleet.initial_states.len();
    let leader = cfg.fleet.leader - 1;
    let aircraft = params.aircraft;
    let samples_per_step = params.cost.samples_per_step;
    let mut driver = Driver::new(
        DriverSetup {
            params,
            slots: cfg.fleet.slots.clone(),
            leader_order: vec![leader],
            tolerances: cc.tolerance.tolerances(),
            max_horizons: cc.tolerance.max_horizons,
            stop_when_reached: cfg.fleet.stop_when_reached,
            frame: cc.controller.slot_frame,
            leader: cc.leader.clone(),
            assignment: cfg.fleet.assignment,
        },
        n,
    );
    let mut plant = ModelPlant {
        aircraft,
        states: cfg
            .fleet
            .initial_states
            .iter()
            .map(|a| State::from_array(*a))
            .collect(),
        flying: vec![Control::new(aircraft.trim_thrust_n(), 0.0); n],
        t: 0.0,
        samples_per_step,
        samples: Vec::new(),
    };
    plant.sample(0.0);
    let mut horizons = Vec::new();
    loop {
        let out = driver.step(plant.t, &plant.views(), &mut || false)?;
        if let Some(r) = out.closed {
            progress(&r);
            horizons.push(r);
        }
        match out.step {
            Step::Fly(c) => plant.fly(&c),
            Step::Idle { .. } => unreachable!("the model's vehicles are always live"),
            Step::Done => break,
        }
    }
    let outcome = driver.verdict();
    Ok(RunRecord {
        names: (1..=n).map(|i| format!("UAV{i}")).collect(),
        leader,
        slots: cfg.fleet.slots.clone(),
        d_safe_m: cfg.controller.d_safe_m,
        d_com_m: cfg.controller.d_com_m,
        horizon_s: driver.horizon_s(),
        thrust_max_n: cfg.aircraft.thrust_max_n,
        roll_max_rad: cfg.aircraft.roll_max_rad,
        horizons,
        samples: plant.samples,
        reached: outcome.in_formation(),
        horizons_to_reach: driver.horizons_to_reach(),
        outcome,
        stopped: false,
        verdict: driver.verdict_line(),
    })
}

/// The exact model flying the driver's commands, sampled for the figures.
struct ModelPlant {
    aircraft: AircraftParams,
    states: Vec<State>,
    flying: Vec<Control>,
    t: f64,
    samples_per_step: usize,
    samples: Vec<Sample>,
}

impl ModelPlant {
    /// The driver's view: every vehicle live, its state exact now.
    fn views(&self) -> Vec<VehicleView> {
        self.states
            .iter()
            .zip(&self.flying)
            .enumerate()
            .map(|(i, (s, u))| VehicleView {
                telemetry: Some(Telemetry {
                    sys_id: u8::try_from(i + 1).unwrap_or(u8::MAX),
                    time_s: self.t,
                    state: *s,
                    // The lagged model carries the roll flown; the paper's flies the command.
                    roll_rad: Some(if self.aircraft.is_paper_model() {
                        u.roll_rad
                    } else {
                        s.roll_rad
                    }),
                }),
                stale: false,
                flying: *u,
                controlled: true,
                latency_s: 0.0,
                setpoint_hold_s: 1.0,
                fallback_rolls_frac: &[0.0],
                overdue_s: 0.0,
            })
            .collect()
    }

    fn sample(&mut self, t_s: f64) {
        self.samples.push(Sample {
            t_s,
            states: self.states.iter().copied().map(Some).collect(),
        });
    }

    /// Fly every step of `c`, sampling each `samples_per_step` times.
    fn fly(&mut self, c: &Commands) {
        for step in &c.controls {
            for (i, u) in step.iter().enumerate() {
                if let Some(u) = u {
                    self.flying[i] = *u;
                }
            }
            let arcs: Vec<Arc> = self
                .states
                .iter()
                .zip(&self.flying)
                .map(|(s, u)| Arc::new(&self.aircraft, s, u))
                .collect();
            let t0 = self.t;
            for q in 1..=self.samples_per_step {
                let dt = q as f64 * c.step_s / self.samples_per_step as f64;
                self.samples.push(Sample {
                    t_s: t0 + dt,
                    states: arcs.iter().map(|a| Some(a.at(dt))).collect(),
                });
            }
            self.states = arcs.iter().map(|a| a.at(c.step_s)).collect();
            self.t = t0 + c.step_s;
        }
    }
}
