//! `cargo bench`: one horizon's DE-RHC solve on the paper's experiment 1 (paper parameters,
//! single-threaded), and the pieces of one candidate's cost. Prints medians.

use std::hint::black_box;
use std::time::Instant;

use wingman::config::PlanConfig;
use wingman::cost::FormationCost;
use wingman::de::Problem;
use wingman::model::{Arc, Control, State};

fn median_ns(mut f: impl FnMut(), reps: usize, rounds: usize) -> f64 {
    let mut t: Vec<f64> = (0..rounds)
        .map(|_| {
            let s = Instant::now();
            for _ in 0..reps {
                f();
            }
            s.elapsed().as_secs_f64() * 1e9 / reps as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[rounds / 2]
}

fn main() {
    let cfg = PlanConfig::load(std::path::Path::new("configs/paper_exp1.toml")).expect("config");
    let b = wingman::bench::one_horizon(&cfg, 31).expect("bench");
    println!("{b}");

    let params = cfg.controller_config().planner_params().expect("params");
    let states: Vec<State> = cfg
        .fleet
        .initial_states
        .iter()
        .map(|a| State::from_array(*a))
        .collect();
    let mut cost = FormationCost::new(
        params.aircraft,
        params.cost,
        states.clone(),
        cfg.fleet.slots.clone(),
        2,
    );
    let candidates: Vec<Vec<f64>> = (0..64)
        .map(|i| {
            (0..10)
                .map(|d| {
                    if d % 2 == 0 {
                        (i * 977 + d * 131) as f64 % 6000.0
                    } else {
                        ((i * 37 + d * 11) % 200) as f64 / 100.0 - 1.0
                    }
                })
                .collect()
        })
        .collect();
    let mut k = 0;
    let per_candidate = median_ns(
        || {
            k = (k + 1) % candidates.len();
            black_box(cost.cost(black_box(&candidates[k])));
        },
        20_000,
        11,
    );
    println!("one candidate's cost (N = 5, p = 1, 10 samples): median {per_candidate:.0} ns");

    let mut batch = wingman::model::ArcBatch::new();
    let per_arc = median_ns(
        || {
            k = (k + 1) % candidates.len();
            let c = &candidates[k];
            let arc = Arc::new(&params.aircraft, &states[k % 5], &Control::new(c[0], c[1]));
            batch.clear();
            batch.push(&arc, 0.1, 10);
            batch.run();
            black_box(&batch.x);
        },
        100_000,
        11,
    );
    println!("one aircraft's arc, 10 samples: median {per_arc:.0} ns");
}
