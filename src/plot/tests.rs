//! Tests of [`super::write_figures`] on a small synthetic record: 3 UAVs (one with a gap in its
//! samples, one unknown at first and left out of a horizon), 3 horizons, a zero and a NaN fitness.

use std::path::PathBuf;

use crate::model::{Control, State};
use crate::record::{HorizonRecord, RunRecord, Sample};

fn record() -> RunRecord {
    let names = vec![
        "uav1".to_string(),
        "sys 2".to_string(),
        "R&D <3>".to_string(),
    ];
    let samples = (0..=30)
        .map(|j| {
            let t = j as f64 * 0.2;
            let states = (0..3)
                .map(|i| {
                    let gap = (i == 1 && (10..=12).contains(&j)) || (i == 2 && j == 0);
                    let known = !gap;
                    let psi = 0.3 * t + i as f64;
                    let s = State::new(20.0, psi, 100.0 * i as f64 + 20.0 * t, 30.0 * psi.sin());
                    known.then_some(s)
                })
                .collect();
            Sample { t_s: t, states }
        })
        .collect();
    let histories = [
        vec![1e12, 1e6, 1e2, 1.0, 0.0],
        vec![100.0, 10.0, 1e-3],
        vec![5.0, f64::NAN, 2.0],
    ];
    let horizons = histories
        .into_iter()
        .enumerate()
        .map(|(k, fitness_history)| HorizonRecord {
            k,
            t_start_s: 2.0 * k as f64,
            states: vec![State::default(); 3],
            controls: (0..4)
                .map(|s| {
                    (0..3)
                        .map(|i| Control::new(1000.0 * (s + i) as f64, 0.2 * (s as f64 - 1.5)))
                        .collect()
                })
                .collect(),
            best_fitness: [0.0, 1e-3, 2.0][k],
            fitness_history,
            max_slot_error_m: 1.0,
            max_speed_error_mps: 0.1,
            max_heading_error_rad: 0.1,
            within_tolerance: k == 2,
            verdict: Default::default(),
            min_pair_m: 10.0,
            max_pair_m: 200.0,
            solve_ms: 5.0,
            stop_reason: "generations".to_string(),
            excluded: if k == 1 { vec![2] } else { vec![] },
            leader: 0,
            keep_apart_m: 5.0,
        })
        .collect();
    RunRecord {
        names,
        leader: 0,
        slots: vec![[0.0; 4]; 3],
        d_safe_m: 5.0,
        d_com_m: 250.0,
        horizon_s: 2.0,
        thrust_max_n: 6000.0,
        roll_max_rad: std::f64::consts::FRAC_PI_3,
        horizons,
        samples,
        reached: true,
        horizons_to_reach: Some(3),
        outcome: wingman_verdict(),
        stopped: false,
        verdict: "reached the formation after 3 horizons".to_string(),
    }
}

fn wingman_verdict() -> crate::verdict::Verdict {
    crate::verdict::Verdict::Reached { at: 2 }
}

fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    std::env::temp_dir().join(format!("wingman-plot-{tag}-{}-{nanos}", std::process::id()))
}

/// A simple well-formedness check: one root `<svg>`, balanced and properly nested tags, quoted
/// attributes, and only the five XML entities.
fn assert_well_formed(name: &str, s: &str) {
    assert!(s.starts_with("<svg"), "{name}: does not start with <svg");
    let mut stack: Vec<&str> = vec![];
    let mut rest = s;
    let mut roots = 0;
    while let Some(open) = rest.find('<') {
        check_text(name, &rest[..open]);
        let close = rest[open..]
            .find('>')
            .unwrap_or_else(|| panic!("{name}: unclosed tag"))
            + open;
        let tag = &rest[open + 1..close];
        assert!(!tag.contains('<'), "{name}: '<' inside a tag: {tag}");
        assert_eq!(
            tag.matches('"').count() % 2,
            0,
            "{name}: unbalanced quotes in {tag}"
        );
        check_text(name, tag);
        if let Some(end) = tag.strip_prefix('/') {
            assert_eq!(stack.pop(), Some(end.trim()), "{name}: mismatched </{end}>");
        } else {
            let tag_name = tag
                .split(|c: char| c.is_whitespace() || c == '/')
                .next()
                .unwrap();
            if stack.is_empty() {
                roots += 1;
            }
            if !tag.ends_with('/') {
                stack.push(tag_name);
            }
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "{name}: unclosed {stack:?}");
    assert_eq!(roots, 1, "{name}: more than one root element");
    assert!(rest.trim().is_empty(), "{name}: text after the root");
}

fn check_text(name: &str, text: &str) {
    for (i, _) in text.match_indices('&') {
        let ok = ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
            .iter()
            .any(|e| text[i..].starts_with(e));
        assert!(ok, "{name}: bare '&' in {text}");
    }
}

fn count(s: &str, pat: &str) -> usize {
    s.matches(pat).count()
}

#[test]
fn writes_every_figure() {
    let dir = temp_dir("full");
    let paths = super::write_figures(&record(), &dir).unwrap();
    let names: Vec<_> = paths
        .iter()
        .map(|p| p.file_name().unwrap().to_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "trajectories.svg",
            "fitness_generations.svg",
            "fitness_horizons.svg",
            "thrust.svg",
            "roll.svg",
            "distances.svg",
            "slot_error.svg"
        ]
    );
    // (file, series, polylines, texts that must appear)
    let expect: [(&str, usize, usize, &[&str]); 6] = [
        (
            "trajectories.svg",
            3,
            4,
            &[
                "uav1 (leader)",
                "sys 2",
                "R&amp;D &lt;3&gt;",
                "East y (m)",
                "North x (m)",
            ],
        ),
        (
            "fitness_generations.svg",
            3,
            3,
            &["k = 0", "k = 1", "k = 2", "drawn at 1e-4"],
        ),
        (
            "fitness_horizons.svg",
            1,
            1,
            &["Horizon k", "drawn at 1e-4"],
        ),
        (
            "thrust.svg",
            3,
            4,
            &[
                "uav1 (leader)",
                "sys 2",
                "R&amp;D &lt;3&gt;",
                "T max = 6000 N",
            ],
        ),
        ("roll.svg", 3, 4, &["+60 deg", "-60 deg", "Roll (deg)"]),
        (
            "distances.svg",
            3,
            5,
            &[
                "uav1-sys 2",
                "uav1-R&amp;D &lt;3&gt;",
                "sys 2-R&amp;D &lt;3&gt;",
                "d_safe = 5 m",
                "d_com = 250 m",
            ],
        ),
    ];
    for (path, (file, series, polylines, texts)) in paths.iter().zip(expect) {
        let s = std::fs::read_to_string(path).unwrap();
        assert!(path.ends_with(file));
        assert_well_formed(file, &s);
        assert!(
            !s.contains("NaN") && !s.contains("inf"),
            "{file}: non-finite number"
        );
        assert_eq!(count(&s, r#"class="series""#), series, "{file}: series");
        assert_eq!(count(&s, "<polyline"), polylines, "{file}: polylines");
        for t in texts {
            assert!(s.contains(t), "{file}: missing {t}");
        }
    }
    let traj = std::fs::read_to_string(&paths[0]).unwrap();
    // Start circles, slot rings and end triangles for 3 UAVs, plus their legend keys.
    assert_eq!(count(&traj, "<circle"), 8);
    let rings = traj
        .lines()
        .filter(|l| l.contains("<circle") && l.contains(r#"fill="none""#))
        .count();
    assert_eq!(rings, 4, "3 slot rings and their key");
    assert_eq!(count(&traj, "<polygon"), 4);
    let horizons = std::fs::read_to_string(&paths[2]).unwrap();
    assert_eq!(count(&horizons, "<circle"), 3, "one marker per horizon");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn empty_record_still_draws() {
    let mut r = record();
    r.samples.clear();
    r.horizons.clear();
    r.names.clear();
    r.horizon_s = f64::NAN;
    r.d_safe_m = f64::INFINITY;
    let dir = temp_dir("empty");
    for path in super::write_figures(&r, &dir).unwrap() {
        let s = std::fs::read_to_string(&path).unwrap();
        let file = path.file_name().unwrap().to_str().unwrap();
        assert_well_formed(file, &s);
        assert!(
            !s.contains("NaN") && !s.contains("inf"),
            "{file}: non-finite number"
        );
        assert_eq!(count(&s, "<polyline"), 0, "{file}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
