//! `cargo bench`: one horizon's DE-RHC solve on the paper's experiment 1 (paper parameters, one
//! and two threads), the same DE with a cost that costs nothing (the serial floor: trial
//! generation and selection), and the pieces of one candidate's cost. Prints medians.

use std::hint::black_box;
use std::time::Instant;

use rand::{Rng, SeedableRng};

use wingman::config::PlanConfig;
use wingman::cost::FormationCost;
use wingman::de::{Problem, SharedCost};
use wingman::model::lanes::{sample_lanes, LANES};
use wingman::model::{Control, State};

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
    let mut two = cfg.clone();
    two.solver.threads = 2;
    let b = wingman::bench::one_horizon(&two, 31).expect("bench");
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
    let population: Vec<f64> = candidates.iter().flatten().copied().collect();

    // DE alone: the same bounds, trials and selection, a cost of (almost) nothing.
    struct Free(Vec<f64>, Vec<f64>);
    impl Problem for Free {
        fn bounds(&self) -> (&[f64], &[f64]) {
            (&self.0, &self.1)
        }
        fn cost(&mut self, x: &[f64]) -> f64 {
            x[0] * 1e-9
        }
    }
    let (lo, hi) = cost.bounds();
    let mut free = Free(lo.to_vec(), hi.to_vec());
    let mut seed = 0;
    let de_alone = median_ns(
        || {
            seed += 1;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            black_box(
                wingman::de::minimize(&params.de, &mut free, &mut rng, &[], &mut || false)
                    .expect("de"),
            );
        },
        5,
        11,
    );
    println!(
        "DE/rand/1/bin alone (NP = {}, NC = {}, a free cost): median {:.3} ms",
        params.de.np(),
        params.de.generations(),
        de_alone * 1e-6
    );
    let mut out = vec![0.0; candidates.len()];
    let per_candidate = median_ns(
        || {
            cost.cost_population(black_box(&population), &mut out);
            black_box(&out);
        },
        500,
        11,
    ) / candidates.len() as f64;
    println!("one candidate's cost in a whole-population call (N = 5, p = 1, 10 samples): median {per_candidate:.0} ns");
    // The lower bound DE/rand/1/bin judges most trials by (the tracking part alone).
    let mut open = vec![0; candidates.len()];
    let per_bound = median_ns(
        || {
            assert!(cost.lower_bounds(0, black_box(&population), &mut out, Some(&mut open)));
            black_box((&out, &open));
        },
        500,
        11,
    ) / candidates.len() as f64;
    println!("one candidate's lower bound (its tracking part, the end states alone): median {per_bound:.0} ns");
    // A whole group of eight, and one of four (the last group of a population or of the
    // trials a bound left), which the AVX2 build computes in half the lanes; and the cost of
    // the cost after their bounds of candidates that the bounds left some pairs open of.
    let (mut left_rows, mut left_bounds, mut left_open) = (vec![], vec![], vec![]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (lo, hi) = cost.bounds();
    let (lo, hi) = (lo.to_vec(), hi.to_vec());
    while left_open.len() < LANES {
        let row: Vec<f64> = lo
            .iter()
            .zip(&hi)
            .map(|(&a, &b)| rng.random_range(a..=b))
            .collect();
        let (mut b, mut o) = ([0.0], [0]);
        assert!(cost.lower_bounds(0, &row, &mut b, Some(&mut o)));
        if o[0] != 0 {
            left_rows.extend(row);
            left_bounds.push(b[0]);
            left_open.push(o[0]);
        }
    }
    for rows in [LANES, LANES / 2] {
        let part = &population[..rows * 10];
        let group = median_ns(
            || {
                cost.cost_population(black_box(part), &mut out[..rows]);
                black_box(&out);
            },
            2000,
            11,
        );
        let bound = median_ns(
            || {
                let (o, e) = (&mut out[..rows], &mut open[..rows]);
                assert!(cost.lower_bounds(0, black_box(part), o, Some(e)));
                black_box((&out, &open));
            },
            2000,
            11,
        );
        let (b, o) = (&left_bounds[..rows], &left_open[..rows]);
        let after = median_ns(
            || {
                let part = &left_rows[..rows * 10];
                cost.costs_after_bounds(0, black_box(part), b, o, &mut out[..rows]);
                black_box(&out);
            },
            2000,
            11,
        );
        let opened = o.iter().fold(0u64, |a, &b| a | b).count_ones();
        println!(
            "a group of {rows} candidates: cost median {group:.0} ns, lower bound median {bound:.0} ns, \
             cost after the bounds median {after:.0} ns (of others, {opened} of {} pairs open)",
            cost.pair_counts().0
        );
    }
    // The arcs' inputs, made before timing (the modulo arithmetic that picks them would
    // otherwise be a good part of what is timed).
    let inputs: Vec<([State; LANES], [Control; LANES])> = (0..candidates.len())
        .map(|k| {
            let u = std::array::from_fn(|l| {
                let c = &candidates[(k + l) % candidates.len()];
                Control::new(c[0], c[1])
            });
            (std::array::from_fn(|l| states[(k + l) % 5]), u)
        })
        .collect();
    let mut k = 0;
    let (mut xs, mut ys) = ([[0.0; LANES]; 10], [[0.0; LANES]; 10]);
    let per_lanes = median_ns(
        || {
            k = (k + 1) % inputs.len();
            let (start, u) = &inputs[k];
            black_box(sample_lanes(
                &params.aircraft,
                start,
                u,
                0.1,
                10,
                &mut xs,
                &mut ys,
            ));
        },
        100_000,
        11,
    );
    println!("{LANES} aircraft's arcs in SIMD lanes, 10 samples each (baseline x86-64 code, no AVX2 dispatch): median {per_lanes:.0} ns");
    // The same call compiled for the builds the cost dispatches to.
    #[cfg(target_arch = "x86_64")]
    {
        type Arcs = ([State; LANES], [bool; LANES]);
        #[target_feature(enable = "avx512f,fma")]
        unsafe fn avx512(
            p: &wingman::model::AircraftParams,
            start: &[State; LANES],
            u: &[Control; LANES],
            xs: &mut [[f64; LANES]],
            ys: &mut [[f64; LANES]],
        ) -> Arcs {
            sample_lanes(p, start, u, 0.1, 10, xs, ys)
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn avx2(
            p: &wingman::model::AircraftParams,
            start: &[State; LANES],
            u: &[Control; LANES],
            xs: &mut [[f64; LANES]],
            ys: &mut [[f64; LANES]],
        ) -> Arcs {
            sample_lanes(p, start, u, 0.1, 10, xs, ys)
        }
        let has = |f: &str| match f {
            "avx512f" => std::is_x86_feature_detected!("avx512f"),
            _ => std::is_x86_feature_detected!("avx2"),
        } && std::is_x86_feature_detected!("fma");
        for (name, feature) in [("AVX-512", "avx512f"), ("AVX2", "avx2")] {
            if !has(feature) {
                continue;
            }
            let per_lanes = median_ns(
                || {
                    k = (k + 1) % inputs.len();
                    let (start, u) = &inputs[k];
                    let p = &params.aircraft;
                    // SAFETY: the CPU has the build's features (checked above).
                    black_box(unsafe {
                        if feature == "avx512f" {
                            avx512(p, start, u, &mut xs, &mut ys)
                        } else {
                            avx2(p, start, u, &mut xs, &mut ys)
                        }
                    });
                },
                100_000,
                11,
            );
            println!("{LANES} aircraft's arcs in SIMD lanes, 10 samples each ({name} build): median {per_lanes:.0} ns");
        }
    }
}
