//! Formation change in flight through a watched file: `[formation] change_file = "PATH"` in the
//! mission config names a small TOML file; whenever its contents change, the
//! companion reads it, checks the new formation against Dsafe and Dcom exactly as at start-up,
//! and from the next horizon on flies to the new slots from wherever the fleet is. A file that
//! does not parse or validate is reported (key and value) and ignored: the formation flown
//! stays. The file holds the shape keys of `[formation]`:
//!
//! ```toml
//! shape = "echelon_right"   # or v, line_abreast, column, echelon_left, diamond
//! spacing_m = 35.0
//! angle_deg = 45.0
//! change_duration_s = 16.0  # this change only (see crate::transition)
//! ```
//!
//! Write it whole (e.g. to a temporary name, then rename) so that a half-written file is
//! never read. Not a socket or MAVLink interface; the file is read once per horizon.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::config::{parse_toml, ConfigError, Invalid};
use crate::formation::Shape;
use crate::mission::MissionConfig;

/// The contents of a change file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationChange {
    pub shape: Shape,
    /// m (default: the mission's).
    pub spacing_m: Option<f64>,
    /// degrees (default: the mission's).
    pub angle_deg: Option<f64>,
    /// How long this change takes, s (default: the mission's `change_duration_s`).
    pub change_duration_s: Option<f64>,
}

impl FormationChange {
    /// The mission with this formation instead, validated as a whole.
    pub fn apply(&self, mission: &MissionConfig) -> Result<MissionConfig, Invalid> {
        let mut m = mission.clone();
        m.formation.shape = self.shape;
        if let Some(s) = self.spacing_m {
            m.formation.spacing_m = s;
        }
        if let Some(a) = self.angle_deg {
            m.formation.angle_deg = a;
        }
        if let Some(d) = self.change_duration_s {
            m.formation.change_duration_s = d;
        }
        if self.shape == Shape::Custom {
            return Err(Invalid::new(
                "shape",
                "custom",
                "a change file names a shape; custom slots are set in the mission config",
            ));
        }
        for v in &mut m.vehicles {
            v.slot = None;
        }
        m.validate()?;
        Ok(m)
    }
}

/// Polls a change file.
#[derive(Debug)]
pub struct ChangeFile {
    path: PathBuf,
    seen: Option<String>,
}

impl ChangeFile {
    /// Watch `path`; a file already there at start is taken as the baseline, not a change.
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            seen: std::fs::read_to_string(path).ok(),
        }
    }

    /// If the file's contents changed since the last poll: the mission with the new
    /// formation, or why it was refused. A missing file is no change.
    pub fn poll(&mut self, mission: &MissionConfig) -> Option<Result<MissionConfig, ConfigError>> {
        let text = std::fs::read_to_string(&self.path).ok()?;
        if self.seen.as_deref() == Some(text.as_str()) {
            return None;
        }
        self.seen = Some(text.clone());
        let p = self.path.display().to_string();
        Some(
            parse_toml(&text, &p, |_: &FormationChange| Ok(()))
                .and_then(|c: FormationChange| c.apply(mission).map_err(|e| e.at(&p))),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mission() -> MissionConfig {
        MissionConfig::load(Path::new("configs/mission_ardupilot_5.toml")).expect("shipped")
    }

    #[test]
    fn a_changed_file_gives_the_new_slots_and_a_bad_one_names_the_key() {
        let dir = std::env::temp_dir().join(format!("wingman-reform-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("formation.toml");
        let _ = std::fs::remove_file(&path);
        let m = mission();
        let mut watch = ChangeFile::new(&path);
        assert!(watch.poll(&m).is_none(), "no file yet");
        std::fs::write(&path, "shape = \"echelon_right\"\nspacing_m = 40.0\n").expect("write");
        let next = watch.poll(&m).expect("changed").expect("valid");
        let slots = next.slots().expect("slots");
        assert!(
            slots.iter().all(|s| s[3] >= 0.0),
            "all on the right: {slots:?}"
        );
        assert!(watch.poll(&next).is_none(), "unchanged since");
        // Too close for Dsafe: refused with the key named; then a typo.
        std::fs::write(&path, "shape = \"column\"\nspacing_m = 5.0\n").expect("write");
        let e = watch.poll(&next).expect("changed").expect_err("too close");
        assert!(e.to_string().contains("formation.spacing_m"), "{e}");
        std::fs::write(&path, "shape = \"v\"\nchange_duration_s = -3.0\n").expect("write");
        let e = watch.poll(&next).expect("changed").expect_err("negative");
        assert!(e.to_string().contains("formation.change_duration_s"), "{e}");
        std::fs::write(&path, "shape = \"v\"\nchange_duration_s = 8.0\n").expect("write");
        let v = watch.poll(&next).expect("changed").expect("valid");
        assert_eq!(v.formation.change_duration_s, 8.0);
        std::fs::write(&path, "shap = \"v\"\n").expect("write");
        let e = watch.poll(&next).expect("changed").expect_err("typo");
        assert!(e.to_string().contains("shap"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
