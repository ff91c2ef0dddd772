//! Every shipped config loads and validates (they are runnable documentation).

use std::path::Path;

#[test]
fn plan_configs_load() {
    for f in [
        "paper_exp1.toml",
        "paper_exp2.toml",
        "v_shape_fast.toml",
        "plane_v_commanded.toml",
    ] {
        wingman::config::PlanConfig::load(&Path::new("configs").join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}

#[test]
fn mission_configs_load() {
    for f in [
        "mission_paper_exp1.toml",
        "mission_ardupilot_sitl.toml",
        "mission_ardupilot_5.toml",
    ] {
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

#[test]
fn formation_and_leader_errors_name_the_key() {
    let text = std::fs::read_to_string("configs/mission_ardupilot_5.toml").unwrap();
    for (from, to, needle) in [
        (
            "spacing_m = 35.0",
            "spacing_m = 10.0",
            "formation.spacing_m",
        ),
        ("shape = \"v\"", "shape = \"w\"", "shape"),
        (
            "shape = \"v\"",
            "shape = \"diamond\"",
            "a diamond is four aircraft",
        ),
        (
            "airspeed_mps = 25.0",
            "airspeed_mps = -1.0",
            "leader.airspeed_mps",
        ),
        (
            "{ course_deg = 0.0, duration_s = 100.0 }",
            "{ course_deg = 0.0, duration_s = 0.0 }",
            "leader.legs[0].duration_s",
        ),
        (
            "speed_floor_mps = 19.0",
            "speed_floor_mps = 40.0",
            "speed_floor_mps",
        ),
        (
            "roll_delay_s = 0.1814",
            "roll_delay_s = -0.21",
            "aircraft.roll_delay_s",
        ),
        (
            "change_duration_s = 16.0",
            "change_duration_s = -16.0",
            "formation.change_duration_s",
        ),
        ("drag = \"quadratic\"", "drag = \"cubic\"", "cubic"),
        ("slot_frame = \"leader\"", "slot_frame = \"body\"", "body"),
        (
            "profile = \"ardupilot-plane\"\n",
            "profile = \"ardupilot-plane\"\nslot = [0.0, 0.0, 0.0, 0.0]\n",
            "vehicle[0].slot",
        ),
    ] {
        let bad = text.replacen(from, to, 1);
        let e = wingman::mission::MissionConfig::from_toml(&bad, "m.toml")
            .expect_err(needle)
            .to_string();
        assert!(e.contains(needle), "{to}: {e}");
    }
}

#[test]
fn the_shipped_v_places_the_leader_first_and_keeps_dsafe() {
    let m = wingman::mission::MissionConfig::load(Path::new("configs/mission_ardupilot_5.toml"))
        .unwrap();
    let slots = m.slots().unwrap();
    let leader = m.index_of(m.formation.leader).unwrap();
    assert_eq!(slots[leader], [0.0; 4]);
    // Every other vehicle behind the leader, half on each side.
    let right = slots.iter().filter(|s| s[3] > 0.0).count();
    let left = slots.iter().filter(|s| s[3] < 0.0).count();
    assert_eq!((right, left), (2, 2));
    assert!(slots
        .iter()
        .enumerate()
        .all(|(i, s)| i == leader || s[2] < 0.0));
}
