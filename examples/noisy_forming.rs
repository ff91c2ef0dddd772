//! Forming again from recorded flights, against a plant that turns unlike the model.
//!
//! ```text
//! cargo run --release --example noisy_forming -- MISSION.toml FLIGHT_DIR... \
//!     [--seeds 6] [--horizons 12] [--every 3] [--spread 1.0] [--delay-s 0.2]
//! ```
//!
//! Each `FLIGHT_DIR` is an `ARDUPLANE_OUT` directory of `tests/arduplane_sitl.rs` (its
//! `record/horizons.jsonl`). From the recorded state of every `--every`-th horizon before the V
//! was first within tolerance, the mission's planner (`MISSION.toml`'s controller and solver,
//! forming, the slots dealt as the flight dealt them) flies `--horizons` horizons against a
//! plant: the mission's lagged model with, for each plane and each second afresh, its turn gain
//! times a factor uniform in `1 +- spread` and its roll answering up to `delay_s` later. That
//! is a stand-in for what the ArduPlane SITL flights showed (TECS pitching a banked plane down
//! until it stops turning, then pulling it round faster than the model), not a fit of it. It
//! prints, per start and seed, the closest any two planes came (sampled every 0.05 s), then how
//! many runs came within 15, 10 and 5 m. The plant is this file's; only the planner is the
//! library's. It is not a test: it needs recorded flights, which the repository does not hold.

use std::error::Error;
use std::path::{Path, PathBuf};

use wingman::mission::MissionConfig;
use wingman::model::lagged::Flight;
use wingman::model::State;
use wingman::record::HorizonRecord;
use wingman::rhc::{rebase_slots, Planner, PlannerParams};

struct Args {
    mission: PathBuf,
    flights: Vec<PathBuf>,
    seeds: u64,
    horizons: usize,
    every: usize,
    spread: f64,
    delay_s: f64,
}

fn args() -> Result<Args, Box<dyn Error>> {
    let mut a = Args {
        mission: PathBuf::new(),
        flights: Vec::new(),
        seeds: 6,
        horizons: 12,
        every: 3,
        spread: 1.0,
        delay_s: 0.2,
    };
    let mut it = std::env::args().skip(1);
    let mut paths = Vec::new();
    while let Some(s) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match s.as_str() {
            "--seeds" => a.seeds = value("--seeds")?.parse()?,
            "--horizons" => a.horizons = value("--horizons")?.parse()?,
            "--every" => a.every = value("--every")?.parse::<usize>()?.max(1),
            "--spread" => a.spread = value("--spread")?.parse()?,
            "--delay-s" => a.delay_s = value("--delay-s")?.parse()?,
            _ => paths.push(PathBuf::from(s)),
        }
    }
    if paths.len() < 2 {
        return Err(
            "usage: noisy_forming MISSION.toml FLIGHT_DIR... [--seeds N] [--horizons N] \
                    [--every N] [--spread X] [--delay-s S]"
                .into(),
        );
    }
    a.mission = paths.remove(0);
    a.flights = paths;
    Ok(a)
}

/// xorshift64: the plant's own numbers, apart from the planner's seeded RNG.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        let x = &mut self.0;
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        (*x >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The closest pair of one run from `start`, recorded at mission time `t_s`.
fn run(
    a: &Args,
    cfg: &MissionConfig,
    params: &PlannerParams,
    flight: (&[[f64; 4]], usize, f64),
    start: (&[State], f64),
    noise: &mut Noise,
) -> Result<f64, Box<dyn Error>> {
    let (slots, leader, t0) = flight;
    let (mut states, mut t) = (start.0.to_vec(), start.1);
    let ids: Vec<usize> = (0..states.len()).collect();
    let mut planner = Planner::new(params.clone(), states.len());
    let mut near = f64::INFINITY;
    for _ in 0..a.horizons {
        planner.set_leader_reference(cfg.leader.reference_at(t - t0));
        planner.set_forming(true);
        let plan = planner.solve(&ids, &states, slots, leader, &mut || false)?;
        let flights: Vec<Flight> = states
            .iter()
            .zip(&plan.controls[0])
            .map(|(s, u)| {
                let mut plant = params.aircraft;
                plant.turn_gain *= 1.0 + a.spread * (2.0 * noise.uniform() - 1.0);
                plant.roll_delay_s += a.delay_s * noise.uniform();
                Flight::new(&plant, s, u)
            })
            .collect();
        for q in 1..=20 {
            let at: Vec<State> = flights.iter().map(|f| f.at(0.05 * q as f64)).collect();
            near = near.min(wingman::closest::pair_range(&at).0);
        }
        states = flights.iter().map(|f| f.at(1.0)).collect();
        t += 1.0;
    }
    Ok(near)
}

fn horizons(dir: &Path) -> Result<Vec<HorizonRecord>, Box<dyn Error>> {
    let path = dir.join("record/horizons.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        out.push(
            serde_json::from_str(line)
                .map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))?,
        );
    }
    Ok(out)
}

fn main() -> Result<(), Box<dyn Error>> {
    let a = args()?;
    let cfg = MissionConfig::load(&a.mission)?;
    let params = cfg
        .controller_config()
        .planner_params()
        .map_err(|e| e.message)?;
    let tolerance_m = cfg.tolerance.tolerance_m;
    let mut all = Vec::new();
    for dir in &a.flights {
        let hs = horizons(dir)?;
        let first = hs
            .first()
            .ok_or(format!("{}: no horizons", dir.display()))?;
        let leader = first.leader;
        // The slots dealt as the flight dealt them, at its first horizon.
        let course = cfg.leader.reference_at(0.0).map(|r| r.course_rad);
        let slots = wingman::formation::assign_states(
            cfg.controller.slot_frame,
            &first.states,
            &rebase_slots(&cfg.slots().map_err(|e| e.message)?, leader),
            leader,
            course,
        );
        let formed = hs
            .iter()
            .position(|h| h.max_slot_error_m <= tolerance_m)
            .unwrap_or(hs.len());
        for k in (0..formed).step_by(a.every) {
            for seed in 0..a.seeds {
                let mut noise =
                    Noise(0x9E37_79B9_7F4A_7C15 ^ (k as u64 * 7919 + seed * 104_729 + 1));
                let near = run(
                    &a,
                    &cfg,
                    &params,
                    (&slots, leader, first.t_start_s),
                    (&hs[k].states, hs[k].t_start_s),
                    &mut noise,
                )?;
                println!("{} {k} {seed} {near:.2}", dir.display());
                all.push(near);
            }
        }
    }
    let below = |d: f64| all.iter().filter(|&&x| x < d).count();
    println!(
        "{} runs: within 15 m {}, 10 m {}, 5 m {}",
        all.len(),
        below(15.0),
        below(10.0),
        below(5.0)
    );
    Ok(())
}
