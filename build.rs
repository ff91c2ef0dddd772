//! Enables the ArduPlane SITL test tier (`tests/arduplane_sitl.rs`) when `ARDUPILOT_DIR` names
//! an ArduPilot checkout: without it those tests are reported as ignored, never as passed.

fn main() {
    println!("cargo::rustc-check-cfg=cfg(arduplane_sitl)");
    println!("cargo::rerun-if-env-changed=ARDUPILOT_DIR");
    if std::env::var_os("ARDUPILOT_DIR").is_some_and(|d| !d.is_empty()) {
        println!("cargo::rustc-cfg=arduplane_sitl");
    }
}
