//! The ground-truth judge of the ArduPlane SITL flights (`tests/py/formation_metrics.py`) is
//! checked here, in the default suite, on a tlog it writes itself: a wingman whose simulator
//! clock slips 80 ms (as a CPU-starved ArduPlane SITL's does) must still be judged in its slot.
//! Needs `pip install -r tests/requirements.txt`.

mod common;
use common::{require_pymavlink, root};

#[test]
fn the_flight_judge_follows_a_simulator_clock_slip() {
    require_pymavlink();
    let out = std::process::Command::new("python3")
        .arg(root().join("tests/py/formation_metrics.py"))
        .arg("--self-test")
        .output()
        .expect("run formation_metrics.py");
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
