//! Helpers shared by the integration tests (each test crate uses some of them).
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Fail (never skip) when pymavlink, the reference implementation the test checks against, is
/// missing.
pub fn require_pymavlink() {
    let ok = Command::new("python3")
        .args(["-c", "import pymavlink"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        ok,
        "python3 with pymavlink is required for this test: pip install -r tests/requirements.txt"
    );
}

/// Ground truth of a leader-frame formation: the largest slot error of the best matching of
/// wingmen to `slots` (fleet order, leader frame; the leader keeps its own), the closest pair
/// and the slowest aircraft.
pub fn judge_leader_frame(
    fleet: &wingman_sitl::Fleet,
    m: &wingman::mission::MissionConfig,
    slots: &[[f64; 4]],
) -> (f64, f64, f64) {
    let truth: Vec<_> = m
        .vehicles
        .iter()
        .map(|v| fleet.true_state(v.sys_id).expect("state"))
        .collect();
    let leader = m.index_of(m.formation.leader).expect("leader");
    let l = truth[leader];
    let (sn, cs) = l.psi_rad.sin_cos();
    let err = |i: usize, s: &[f64; 4]| {
        let want = (l.x_m + s[2] * cs - s[3] * sn, l.y_m + s[2] * sn + s[3] * cs);
        (truth[i].x_m - want.0).hypot(truth[i].y_m - want.1)
    };
    let wing: Vec<usize> = (0..truth.len()).filter(|&i| i != leader).collect();
    let cost: Vec<Vec<f64>> = wing
        .iter()
        .map(|&i| wing.iter().map(|&j| err(i, &slots[j]).powi(2)).collect())
        .collect();
    let pick = wingman::formation::hungarian(&cost);
    let worst = wing
        .iter()
        .enumerate()
        .map(|(r, &i)| err(i, &slots[wing[pick[r]]]))
        .fold(0.0, f64::max);
    let mut closest = f64::INFINITY;
    for a in 0..truth.len() {
        for b in a + 1..truth.len() {
            closest = closest.min((truth[a].x_m - truth[b].x_m).hypot(truth[a].y_m - truth[b].y_m));
        }
    }
    let slowest = truth.iter().map(|t| t.v_mps).fold(f64::INFINITY, f64::min);
    (worst, closest, slowest)
}
