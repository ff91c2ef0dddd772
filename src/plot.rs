//! SVG figures of a run record (the paper's figures 8-13), written by hand with no plotting
//! crate. [`write_figures`] draws a [`RunRecord`] as standalone SVG files: trajectories in the
//! plane, the DE fitness per generation and per horizon, the applied thrust and roll, and the
//! pairwise distances. The figure modules build [`figure::Figure`]s out of [`panel::Panel`]s;
//! [`svg`] guarantees escaped text and that no non-finite number is ever written.

use std::path::{Path, PathBuf};

use crate::record::RunRecord;

mod axis;
mod controls;
mod distances;
mod figure;
mod fitness;
mod palette;
mod panel;
mod slot_error;
mod svg;
mod ticks;
mod trajectories;

#[cfg(test)]
mod tests;

/// Writes every figure into `dir` (created if missing); returns the paths written.
///
/// Files: `trajectories.svg` (Fig. 8), `fitness_generations.svg` (Fig. 9),
/// `fitness_horizons.svg` (Fig. 10), `thrust.svg` (Fig. 11), `roll.svg` (Fig. 12) and
/// `distances.svg` (Fig. 13), and `slot_error.svg` (the largest slot error per horizon).
pub fn write_figures(record: &RunRecord, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let figures = [
        ("trajectories.svg", trajectories::figure(record)),
        ("fitness_generations.svg", fitness::generations(record)),
        ("fitness_horizons.svg", fitness::horizons(record)),
        ("thrust.svg", controls::thrust(record)),
        ("roll.svg", controls::roll(record)),
        ("distances.svg", distances::figure(record)),
        ("slot_error.svg", slot_error::figure(record)),
    ];
    let mut written = Vec::with_capacity(figures.len());
    for (name, fig) in figures {
        let path = dir.join(name);
        std::fs::write(&path, fig.render())?;
        written.push(path);
    }
    Ok(written)
}

/// Number of UAVs: the names, or more if samples or controls know of more.
fn fleet_size(r: &RunRecord) -> usize {
    let samples = r.samples.iter().map(|s| s.states.len()).max().unwrap_or(0);
    let controls = r
        .horizons
        .iter()
        .flat_map(|h| h.controls.iter().map(Vec::len))
        .max()
        .unwrap_or(0);
    r.names.len().max(samples).max(controls)
}

/// Name of UAV `i` (`uav{i+1}` if the record has none).
fn uav_name(r: &RunRecord, i: usize) -> String {
    r.names
        .get(i)
        .cloned()
        .unwrap_or_else(|| format!("uav{}", i + 1))
}
