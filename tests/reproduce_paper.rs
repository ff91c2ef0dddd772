//! Reproduction of the paper's two experiments with its own parameters, over 20 seeds: the
//! largest slot error after 4 horizons (experiment 1) and 5 horizons (experiment 2), and the
//! Dsafe/Dcom constraints at every instant (each horizon's closest and farthest pair, within 1 cm
//! of the true extremes of the model's trajectories). Also the shipped fast config's tighter bar.
//! The position error alone is the paper's measure; the verdict (which also asks for heading and
//! speed) is not asserted here.

use wingman::config::PlanConfig;
use wingman::plan;

const SEEDS: u64 = 20;

/// Run `horizons` horizons of `path` with each seed; returns the sorted final slot errors and the
/// extreme pair distances.
fn errors_after(path: &str, horizons: usize) -> (Vec<f64>, f64, f64) {
    let mut cfg = PlanConfig::load(std::path::Path::new(path)).expect("shipped config loads");
    cfg.tolerance.tolerance_m = 1e-9; // run exactly `horizons` horizons
    cfg.tolerance.max_horizons = horizons;
    let mut errors = Vec::new();
    let mut min_d = f64::INFINITY;
    let mut max_d = 0.0f64;
    for seed in 1..=SEEDS {
        cfg.solver.seed = seed;
        let r = plan::run(&cfg, &mut |_| {}).expect("plan runs");
        assert_eq!(r.horizons.len(), horizons);
        errors.push(r.horizons[horizons - 1].max_slot_error_m);
        let (lo, hi) = plan_extremes(&r);
        min_d = min_d.min(lo);
        max_d = max_d.max(hi);
    }
    errors.sort_by(f64::total_cmp);
    (errors, min_d, max_d)
}

/// Smallest and largest pair distance over every horizon (and every recorded sample).
fn plan_extremes(r: &wingman::record::RunRecord) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for h in &r.horizons {
        lo = lo.min(h.min_pair_m);
        hi = hi.max(h.max_pair_m);
    }
    for s in &r.samples {
        let states: Vec<_> = s.states.iter().flatten().copied().collect();
        let (a, b) = plan::pair_range(&states);
        // The extremes are within 1 cm of the true ones, so no sample lies further out.
        let r = wingman::closest::RESOLUTION_M;
        assert!(
            a >= lo - r && b <= hi + r,
            "a sample ({a}..{b} m) beyond the horizons' extremes ({lo}..{hi} m)"
        );
    }
    (lo, hi)
}

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

fn check(path: &str, horizons: usize, median_max: f64, worst_max: f64) {
    let (e, min_d, max_d) = errors_after(path, horizons);
    let (med, worst) = (median(&e), e[e.len() - 1]);
    eprintln!("{path}: after {horizons} horizons over {SEEDS} seeds: median {med:.3} m, worst {worst:.3} m, pair distances {min_d:.2}..{max_d:.2} m; all {e:.2?}");
    assert!(
        med <= median_max,
        "{path}: median slot error {med:.3} m > {median_max} m"
    );
    assert!(
        worst <= worst_max,
        "{path}: worst slot error {worst:.3} m > {worst_max} m"
    );
    assert!(
        min_d >= 5.0,
        "{path}: a pair distance {min_d:.3} m fell below Dsafe"
    );
    assert!(
        max_d <= 50.0,
        "{path}: a pair distance {max_d:.3} m exceeded Dcom"
    );
}

#[test]
fn experiment_1_reaches_the_v_in_four_horizons() {
    check("configs/paper_exp1.toml", 4, 2.5, 3.5);
}

#[test]
fn experiment_2_reaches_the_v_in_five_horizons() {
    check("configs/paper_exp2.toml", 5, 2.5, 3.5);
}

#[test]
fn fast_config_beats_the_paper_on_experiment_1() {
    check("configs/v_shape_fast.toml", 4, 1.5, 2.0);
}

/// Beyond the paper: experiment 1 with the leader commanded to 2 m/s and speed bounds, flown for
/// all 20 horizons. Once in formation every aircraft stays within 10 % of the reference speed,
/// and none turns faster than the roll limit allows at the configured speed floor (the paper's
/// cost alone ends at the 0.5 m/s model floor, spinning at three times that rate).
#[test]
fn a_speed_reference_keeps_the_formation_at_speed() {
    let mut cfg = PlanConfig::load(std::path::Path::new("configs/paper_exp1_speed_ref.toml"))
        .expect("shipped config loads");
    let a = cfg.aircraft;
    let floor = cfg.controller.speed_floor_mps.expect("a speed floor");
    for seed in 1..=5 {
        cfg.solver.seed = seed;
        let r = plan::run(&cfg, &mut |_| {}).expect("plan runs");
        assert_eq!(r.horizons.len(), 20, "seed {seed}: all 20 horizons flown");
        let first = r
            .horizons
            .iter()
            .find(|h| h.within_tolerance)
            .unwrap_or_else(|| panic!("seed {seed}: never in formation"));
        let from_s = first.t_start_s + r.horizon_s;
        let mut worst_speed: f64 = 0.0;
        let mut worst_turn: f64 = 0.0;
        for pair in r.samples.windows(2) {
            let dt = pair[1].t_s - pair[0].t_s;
            for (s0, s1) in pair[0].states.iter().zip(&pair[1].states) {
                let (Some(s0), Some(s1)) = (s0, s1) else {
                    continue;
                };
                if pair[0].t_s >= from_s {
                    worst_speed = worst_speed.max((s1.v_mps - 2.0).abs() / 2.0);
                }
                // The turn rate the roll limit allows at the speed floor.
                let limit = a.turn_numerator(a.roll_max_rad) / floor;
                if dt > 0.0 {
                    worst_turn = worst_turn.max((s1.psi_rad - s0.psi_rad).abs() / dt / limit);
                }
            }
        }
        eprintln!(
            "seed {seed}: in formation after horizon {}, then speed within {:.1} % of 2 m/s; turn rate at most {:.2} of the limit",
            first.k,
            100.0 * worst_speed,
            worst_turn
        );
        assert!(
            worst_speed <= 0.10,
            "seed {seed}: speed off by {:.1} %",
            100.0 * worst_speed
        );
        assert!(
            worst_turn <= 1.0 + 1e-9,
            "seed {seed}: turn rate {worst_turn} of the limit"
        );
    }
}

/// Optimal slot assignment: experiment 1's line abreast told to form a V whose slots are listed
/// mirrored (every wingman's slot on the other side of the leader). In config order the wingmen
/// must cross the formation; assigned optimally they take the slots on their own side and the V
/// is reached in fewer horizons: in the median over seeds 1 to 9 (one seed can be unlucky either
/// way; a seed that never reaches the V in 30 horizons counts as 31).
#[test]
fn optimal_assignment_needs_fewer_horizons_than_fixed() {
    let mut cfg = PlanConfig::load(std::path::Path::new("configs/paper_exp1.toml"))
        .expect("shipped config loads");
    cfg.fleet.slots.reverse();
    cfg.tolerance.max_horizons = 30;
    let horizons = |cfg: &PlanConfig| {
        let r = plan::run(cfg, &mut |_| {}).expect("plan runs");
        (
            r.horizons_to_reach.unwrap_or(31),
            r.horizons
                .iter()
                .map(|h| h.min_pair_m)
                .fold(f64::INFINITY, f64::min),
        )
    };
    let (mut fixed, mut optimal) = (Vec::new(), Vec::new());
    for seed in 1..=9 {
        cfg.solver.seed = seed;
        cfg.fleet.assignment = wingman::formation::Assignment::Fixed;
        let (f, fixed_pair) = horizons(&cfg);
        cfg.fleet.assignment = wingman::formation::Assignment::Optimal;
        let (o, optimal_pair) = horizons(&cfg);
        eprintln!("mirrored V, seed {seed}: fixed {f} horizons (closest pair {fixed_pair:.2} m), optimal {o} (closest {optimal_pair:.2} m)");
        fixed.push(f);
        optimal.push(o);
    }
    fixed.sort();
    optimal.sort();
    assert!(
        optimal[4] <= 30,
        "the optimal assignment reaches the V: {optimal:?}"
    );
    assert!(
        optimal[4] < fixed[4],
        "median horizons: optimal {optimal:?} vs fixed {fixed:?}"
    );
}

/// Largest slot error (m), heading error (degrees) and speed error (m/s) after `horizons`
/// horizons of `path`, for seeds 1 to 20, and the longest solve seen (ms).
fn quality_after(path: &str, horizons: usize) -> (Vec<[f64; 3]>, f64) {
    let mut cfg = PlanConfig::load(std::path::Path::new(path)).expect("shipped config loads");
    cfg.tolerance.tolerance_m = 1e-9; // run exactly `horizons` horizons
    cfg.tolerance.max_horizons = horizons;
    let mut rows = Vec::new();
    let mut slowest = 0.0f64;
    for seed in 1..=SEEDS {
        cfg.solver.seed = seed;
        let r = plan::run(&cfg, &mut |_| {}).expect("plan runs");
        assert_eq!(r.horizons.len(), horizons);
        let h = &r.horizons[horizons - 1];
        rows.push([
            h.max_slot_error_m,
            h.max_heading_error_rad.to_degrees(),
            h.max_speed_error_mps,
        ]);
        let (lo, _) = plan_extremes(&r);
        assert!(
            lo >= 5.0,
            "{path} seed {seed}: a pair at {lo:.3} m, below Dsafe"
        );
        for h in &r.horizons {
            slowest = slowest.max(h.solve_ms);
        }
    }
    (rows, slowest)
}

/// The 95th percentile of 20 (the 19th smallest).
fn p95_of(sorted: &[f64]) -> f64 {
    sorted[((0.95 * sorted.len() as f64).ceil() as usize).saturating_sub(1)]
}

/// Beyond the paper: `configs/paper_exp1_tight.toml` and `paper_exp2_tight.toml` (p = 2, heading
/// weight 12, SHADE, per-vehicle sweeps) put every slot within 1.0 m, heading within 5 degrees
/// and speed within 0.5 m/s of the leader's after 4 horizons (experiment 1) and 5 (experiment
/// 2), for 20 of 20 seeds. Prints the quality table (median, p95, worst over the seeds) for
/// these and for the paper's configs: `cargo test --release --test reproduce_paper tight --
/// --nocapture`. Solve times are printed, not asserted.
#[test]
fn tight_configs_reach_a_tight_v() {
    let cases = [
        ("configs/paper_exp1.toml", 4, false),
        ("configs/paper_exp1_tight.toml", 4, true),
        ("configs/paper_exp2.toml", 5, false),
        ("configs/paper_exp2_tight.toml", 5, true),
    ];
    eprintln!("config                          after  | slot error m (median p95 worst) | heading deg (median p95 worst) | speed m/s (median p95 worst) | in 1 m/5 deg/0.5 m/s | longest solve ms");
    let mut failures = Vec::new();
    for (path, horizons, tight) in cases {
        let (rows, slowest) = quality_after(path, horizons);
        let ok = rows
            .iter()
            .filter(|r| r[0] <= 1.0 && r[1] <= 5.0 && r[2] <= 0.5)
            .count();
        let col = |k: usize| {
            let mut xs: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            xs.sort_by(f64::total_cmp);
            format!(
                "{:7.3} {:7.3} {:7.3}",
                median(&xs),
                p95_of(&xs),
                xs[xs.len() - 1]
            )
        };
        eprintln!(
            "{path:31} {horizons:>5}  | {}         | {}        | {}      | {ok:>2}/{SEEDS}                | {slowest:.1}",
            col(0),
            col(1),
            col(2)
        );
        if tight && ok != rows.len() {
            failures.push(format!(
                "{path}: {ok}/{SEEDS} seeds in 1 m, 5 deg, 0.5 m/s: {rows:.3?}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The search compared on the tight experiment 1 (p = 2, heading weight 12, NP = 100, NC =
/// 200): each DE variant without and with two per-vehicle sweeps, seeds 1 to 20, the quality
/// after 4 horizons. SHADE with sweeps (the shipped tight config) puts the most seeds within
/// 1 m, 5 degrees and 0.5 m/s. Slow (about two minutes): `cargo test --release --test
/// reproduce_paper search_variants -- --ignored --nocapture`.
#[test]
#[ignore = "slow: compares six solver set-ups over 20 seeds"]
fn search_variants_compared_on_the_tight_experiment_1() {
    use wingman::de::Algorithm;
    let base = PlanConfig::load(std::path::Path::new("configs/paper_exp1_tight.toml"))
        .expect("shipped config loads");
    let dir = std::env::temp_dir().join(format!("wingman-variants-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut counts = Vec::new();
    for algorithm in [Algorithm::Paper, Algorithm::Jde, Algorithm::Shade] {
        for sweeps in [0, 2] {
            let mut cfg = base.clone();
            cfg.solver.algorithm = algorithm;
            cfg.solver.sweeps = sweeps;
            let path = dir.join(format!("{algorithm:?}_{sweeps}.toml"));
            std::fs::write(&path, toml::to_string(&cfg).expect("serializes")).expect("write");
            let (rows, slowest) = quality_after(path.to_str().expect("utf-8 path"), 4);
            let ok = rows
                .iter()
                .filter(|r| r[0] <= 1.0 && r[1] <= 5.0 && r[2] <= 0.5)
                .count();
            let worst = |k: usize| rows.iter().map(|r| r[k]).fold(0.0, f64::max);
            eprintln!(
                "{algorithm:?} + {sweeps} sweeps: {ok:>2}/{SEEDS} in 1 m, 5 deg, 0.5 m/s; worst {:.3} m, {:.2} deg, {:.3} m/s; longest solve {slowest:.1} ms",
                worst(0),
                worst(1),
                worst(2)
            );
            counts.push(((algorithm, sweeps), ok));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let best = counts.iter().map(|c| c.1).max().unwrap_or(0);
    assert_eq!(
        counts
            .iter()
            .find(|c| c.0 == (Algorithm::Shade, 2))
            .map(|c| c.1),
        Some(best),
        "{counts:?}"
    );
}
