//! Every shipped config loads and validates (they are runnable documentation).

use std::path::Path;

#[test]
fn plan_configs_load() {
    for f in ["paper_exp1.toml", "paper_exp2.toml", "v_shape_fast.toml"] {
        wingman::config::PlanConfig::load(&Path::new("configs").join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}

#[test]
fn mission_configs_load() {
    for f in ["mission_paper_exp1.toml", "mission_ardupilot_sitl.toml"] {
        let m = wingman::mission::MissionConfig::load(&Path::new("configs").join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(!m.vehicles.is_empty());
    }
    let a = wingman::mission::MissionConfig::load(Path::new("configs/mission_ardupilot_sitl.toml"))
        .unwrap();
    assert!(a
        .vehicles
        .iter()
        .all(|v| v.profile == wingman::link::Profile::ArdupilotPlane));
}

#[test]
fn fleet_configs_load() {
    for f in ["fleet_paper_exp1.toml", "fleet_paper_exp2.toml"] {
        wingman_sitl::FleetConfig::from_file(Path::new("configs").join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}

#[test]
fn mission_config_errors_name_the_key() {
    let text = std::fs::read_to_string("configs/mission_paper_exp1.toml").unwrap();
    for (from, to, needle) in [
        ("leader = 3", "leader = 9", "formation.leader"),
        (
            "time_scale = 1.0",
            "time_scale = -1.0",
            "mission.time_scale",
        ),
        (
            "setpoint_rate_hz = 10.0",
            "setpoint_rate_hz = 0.0",
            "setpoint_rate_hz",
        ),
        ("profile = \"generic\"", "profile = \"apm\"", "profile"),
        ("\nsys_id = 2\n", "\nsys_id = 1\n", "sys_id"),
        ("on_reached = \"hold\"", "on_reachd = \"hold\"", "on_reachd"),
    ] {
        let bad = text.replacen(from, to, 1);
        let e = wingman::mission::MissionConfig::from_toml(&bad, "m.toml")
            .expect_err(needle)
            .to_string();
        assert!(e.contains(needle), "{to}: {e}");
    }
}
