//! Figures 9 and 10: the DE best fitness per generation within every horizon (one line per
//! horizon), and the best fitness of every horizon, both on log10 axes.

use super::axis::AxisSpec;
use super::figure::{Figure, LegendEntry};
use super::panel::{Marker, Panel, Series};
use crate::record::RunRecord;

/// Figure 9: best fitness vs generation, one line per horizon.
pub fn generations(r: &RunRecord) -> Figure {
    let x = AxisSpec::linear("Generation").integer();
    let mut panel = Panel::new(x, AxisSpec::log("Best fitness"));
    let mut legend = vec![];
    for (i, h) in r.horizons.iter().enumerate() {
        let name = format!("k = {}", h.k);
        let points = h
            .fitness_history
            .iter()
            .enumerate()
            .map(|(g, f)| Some((g as f64, *f)));
        panel.series.push(Series::line(&name, i, points.collect()));
        legend.push(LegendEntry::line(&name, i));
    }
    let mut fig = Figure::new("DE best fitness per generation", vec![panel]);
    fig.legend = legend;
    fig
}

/// Figure 10: best fitness of every horizon.
pub fn horizons(r: &RunRecord) -> Figure {
    let x = AxisSpec::linear("Horizon k").integer();
    let mut panel = Panel::new(x, AxisSpec::log("Best fitness"));
    let points = r
        .horizons
        .iter()
        .map(|h| Some((h.k as f64, h.best_fitness)));
    let mut series = Series::line("best fitness", 0, points.collect());
    series.marker = Some(Marker::Circle);
    panel.series.push(series);
    Figure::new("Best fitness per horizon", vec![panel])
}
