//! Config loading: the paper fleets parse with the right vehicles; every bad value or unknown
//! key is refused with an error naming the field (and the value).

use wingman_sitl::{ConfigError, FleetConfig};

const BASE: &str = "[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n";

fn vehicle(extra: &str) -> String {
    format!("[[vehicle]]\nsys_id = 1\nstate = [2.0, 0.0, 0.0, 0.0]\n{extra}\n")
}

fn err(toml: &str) -> String {
    match FleetConfig::from_toml_str(toml) {
        Ok(_) => panic!("accepted a bad config:\n{toml}"),
        Err(e) => e.to_string(),
    }
}

fn manifest_dir() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn paper_fleets_load() {
    for (file, psi) in [
        ("fleet_paper_exp1.toml", 0.0),
        ("fleet_paper_exp2.toml", std::f64::consts::PI),
    ] {
        let path = manifest_dir().join("../configs").join(file);
        let cfg = FleetConfig::from_file(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
        let got: Vec<(u8, [f64; 4])> = cfg.vehicles.iter().map(|v| (v.sys_id, v.state)).collect();
        let want: Vec<(u8, [f64; 4])> = (1..=5u8)
            .map(|i| (i, [2.0, psi, 0.0, 30.0 - 10.0 * f64::from(i)]))
            .collect();
        assert_eq!(got, want, "{file}");
        assert_eq!(cfg.speedup, 1.0);
        assert!(cfg.vehicles.iter().all(|v| v.endpoint == "udp:127.0.0.1:0"));
    }
}

#[test]
fn errors_name_the_field_and_value() {
    let cases = [
        (
            format!("speedup = -2.0\n{BASE}{}", vehicle("")),
            "speedup",
            "-2",
        ),
        (
            format!("setpoint_timeout_s = 0.0\n{BASE}{}", vehicle("")),
            "setpoint_timeout_s",
            "0",
        ),
        (
            format!("physics_dt_s = 0.05\n{BASE}{}", vehicle("")),
            "physics_dt_s",
            "0.05",
        ),
        (
            format!("{BASE}[rates_hz]\nattitude = -1.0\n{}", vehicle("")),
            "rates_hz.attitude",
            "-1",
        ),
        (
            format!("{BASE}[aircraft]\nroll_max_rad = 2.0\n{}", vehicle("")),
            "aircraft.roll_max_rad",
            "2",
        ),
        (
            format!("{BASE}[plant]\nroll_tau_s = -0.1\n{}", vehicle("")),
            "plant.roll_tau_s",
            "-0.1",
        ),
        (
            format!("{BASE}{}", vehicle("endpoint = \"udp:localhost\"")),
            "vehicle[0].endpoint",
            "udp:localhost",
        ),
        (
            format!(
                "{BASE}{}",
                vehicle("[vehicle.faults]\ndrop_in_fraction = 1.5")
            ),
            "vehicle[0].faults.drop_in_fraction",
            "1.5",
        ),
        (
            format!(
                "{BASE}{}",
                vehicle("[vehicle.aircraft]\nthrust_max_n = 100.0")
            ),
            "vehicle[0].aircraft.thrust_max_n",
            "100",
        ),
        (
            format!("{BASE}{}{}", vehicle(""), vehicle("")),
            "vehicle[1].sys_id",
            "1",
        ),
        (
            format!("{BASE}[[vehicle]]\nsys_id = 0\nstate = [2.0, 0.0, 0.0, 0.0]\n"),
            "vehicle[0].sys_id",
            "0",
        ),
        (
            format!("{BASE}[[vehicle]]\nsys_id = 1\nstate = [0.1, 0.0, 0.0, 0.0]\n"),
            "vehicle[0].state[0]",
            "0.1",
        ),
        (
            format!("{BASE}[[vehicle]]\nsys_id = 1\nstate = [2.0, nan, 0.0, 0.0]\n"),
            "vehicle[0].state[1]",
            "NaN",
        ),
        (format!("vehicle = []\n{BASE}"), "vehicle", "[]"),
    ];
    for (toml, field, value) in cases {
        let e = err(&toml);
        assert!(
            e.contains(field) && e.contains(value),
            "error {e:?} should name {field} = {value}"
        );
    }
}

#[test]
fn unknown_keys_and_wrong_types_are_refused() {
    let e = err(&format!("spedup = 2.0\n{BASE}{}", vehicle("")));
    assert!(e.contains("spedup"), "{e}");
    let e = err(&format!("{BASE}{}", vehicle("altitude = 100.0")));
    assert!(e.contains("altitude"), "{e}");
    let e = err(&format!(
        "{BASE}[aircraft]\nturn_law = \"cos\"\n{}",
        vehicle("")
    ));
    assert!(e.contains("turn_law") || e.contains("cos"), "{e}");
    let e = err(&format!(
        "{BASE}[[vehicle]]\nsys_id = 300\nstate = [2.0, 0.0, 0.0, 0.0]\n"
    ));
    assert!(e.contains("sys_id"), "{e}");
    let e = err("speedup = 1.0\n");
    assert!(e.contains("origin"), "{e}");
    match FleetConfig::from_file("/nonexistent/fleet.toml") {
        Err(ConfigError::Io { path, .. }) => assert!(path.contains("nonexistent")),
        other => panic!("{other:?}"),
    }
}

#[tokio::test]
async fn spawn_reports_a_busy_port_naming_the_vehicle() {
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
    let port = taken.local_addr().map(|a| a.port()).unwrap_or(0);
    let toml = format!(
        "{BASE}[[vehicle]]\nsys_id = 7\nstate = [2.0, 0.0, 0.0, 0.0]\nendpoint = \"udp:127.0.0.1:{port}\"\n"
    );
    let cfg = FleetConfig::from_toml_str(&toml).unwrap_or_else(|e| panic!("{e}"));
    match wingman_sitl::spawn(cfg).await {
        Err(e) => assert!(e.to_string().contains("vehicle 7"), "{e}"),
        Ok(_) => panic!("bound a port that is in use"),
    }
}

const PLANE: &str = "personality = \"ardupilot-plane\"\n";

fn plane_vehicle(extra: &str) -> String {
    format!("[[vehicle]]\nsys_id = 1\nstate = [22.0, 0.0, 0.0, 0.0]\n{extra}\n")
}

#[test]
fn ardupilot_plane_fleet_loads() {
    let path = manifest_dir().join("../configs/fleet_ardupilot_plane.toml");
    let cfg = FleetConfig::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg.personality, wingman_sitl::Personality::ArdupilotPlane);
    let ap = cfg.ardupilot_plane();
    assert_eq!(
        ap,
        wingman_sitl::ArdupilotPlaneConfig::default(),
        "the file shows the defaults"
    );
    let trim = ap.plane_params().trim_airspeed_mps(ap.trim_throttle_frac);
    // TECS's AIRSPEED_CRUISE 22 m/s on the HUD.
    assert!((trim * ap.hud_airspeed_ratio - 22.0).abs() < 0.02, "{trim}");
    let got: Vec<(u8, [f64; 3])> = cfg
        .vehicles
        .iter()
        .map(|v| (v.sys_id, [v.state[1], v.state[2], v.state[3]]))
        .collect();
    let want: Vec<(u8, [f64; 3])> = (1..=5u8)
        .map(|i| (i, [0.0, 0.0, 40.0 * f64::from(i) - 120.0]))
        .collect();
    assert_eq!(got, want, "line abreast 40 m apart heading North");
    assert!(
        cfg.vehicles
            .iter()
            .all(|v| (v.state[0] - trim).abs() < 0.01),
        "at the trim speed {trim}"
    );
    assert!(cfg.vehicles.iter().all(|v| v.altitude_m == 100.0));
    // Without the key: generic, as before.
    let generic = FleetConfig::from_toml_str(&format!("{BASE}{}", vehicle("")))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(generic.personality, wingman_sitl::Personality::Generic);
}

#[test]
fn ardupilot_plane_errors_name_the_key() {
    let ap = |table: &str| {
        format!(
            "{PLANE}{BASE}[ardupilot_plane]\n{table}\n{}",
            plane_vehicle("")
        )
    };
    let cases = [
        (ap("roll_tau_s = 0.0"), "ardupilot_plane.roll_tau_s", "0"),
        (
            ap("roll_rate_max_rad_s = -1.0"),
            "ardupilot_plane.roll_rate_max_rad_s",
            "-1",
        ),
        (
            ap("guided_timeout_s = 0.0"),
            "ardupilot_plane.guided_timeout_s",
            "0",
        ),
        (
            ap("roll_max_rad = 1.6"),
            "ardupilot_plane.roll_max_rad",
            "1.6",
        ),
        (
            ap("drag_coeff_n_per_mps2 = 0.0"),
            "ardupilot_plane.drag_coeff_n_per_mps2",
            "0",
        ),
        (
            ap("trim_throttle_frac = 1.5"),
            "ardupilot_plane.trim_throttle_frac",
            "1.5",
        ),
        (
            ap("trim_throttle_frac = 0.05"),
            "ardupilot_plane.trim_throttle_frac",
            "below",
        ),
        (
            ap("loiter_radius_m = 0.5"),
            "ardupilot_plane.loiter_radius_m",
            "0.5",
        ),
        (
            ap("turn_rate_factor = 0.0"),
            "ardupilot_plane.turn_rate_factor",
            "0",
        ),
        (
            ap("roll_delay_s = -0.1"),
            "ardupilot_plane.roll_delay_s",
            "-0.1",
        ),
        (
            ap("hud_airspeed_ratio = 3.0"),
            "ardupilot_plane.hud_airspeed_ratio",
            "3",
        ),
        (
            ap("initial_mode = \"AUTO\""),
            "ardupilot_plane.initial_mode",
            "AUTO",
        ),
        (
            format!("{PLANE}{BASE}{}", plane_vehicle("").replace("22.0", "5.0")),
            "vehicle[0].state[0]",
            "5",
        ),
        (
            format!(
                "{PLANE}setpoint_timeout_s = 2.0\n{BASE}{}",
                plane_vehicle("")
            ),
            "setpoint_timeout_s",
            "guided_timeout_s",
        ),
        (
            format!(
                "{PLANE}{BASE}[plant]\nroll_tau_s = 0.3\n{}",
                plane_vehicle("")
            ),
            "plant.roll_tau_s",
            "ardupilot_plane.roll_tau_s",
        ),
        (
            format!(
                "{PLANE}{BASE}[aircraft]\nweight_n = 20.0\n{}",
                plane_vehicle("")
            ),
            "aircraft.weight_n",
            "ardupilot_plane",
        ),
        (
            format!(
                "{PLANE}{BASE}{}",
                plane_vehicle("[vehicle.aircraft]\nroll_max_rad = 0.5")
            ),
            "vehicle[0].aircraft",
            "ardupilot-plane",
        ),
        (
            format!("{BASE}[ardupilot_plane]\nroll_tau_s = 0.4\n{}", vehicle("")),
            "ardupilot_plane",
            "personality",
        ),
    ];
    for (toml, field, value) in cases {
        let e = err(&toml);
        assert!(
            e.contains(field) && e.contains(value),
            "error {e:?} should name {field} ({value})"
        );
    }
    let e = err(&ap("roll_tau = 0.5"));
    assert!(e.contains("roll_tau"), "{e}");
    let e = err(&format!(
        "personality = \"ardupilot\"\n{BASE}{}",
        vehicle("")
    ));
    assert!(e.contains("personality") || e.contains("ardupilot"), "{e}");
}
