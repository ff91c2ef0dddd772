//! The largest slot error of the fleet at the start of every horizon, over time: how fast the
//! formation was reached and how well it was held (through turns and formation changes).

use super::axis::AxisSpec;
use super::figure::{Figure, LegendEntry};
use super::panel::{Panel, Series};
use crate::record::RunRecord;

pub fn figure(r: &RunRecord) -> Figure {
    let y = AxisSpec::linear("Largest slot error (m)").include(0.0);
    let mut panel = Panel::new(AxisSpec::linear("Time (s)"), y);
    let points = r
        .horizons
        .iter()
        .filter(|h| h.t_start_s.is_finite() && h.max_slot_error_m.is_finite())
        .map(|h| Some((h.t_start_s, h.max_slot_error_m)))
        .collect();
    let name = "largest slot error";
    panel.series.push(Series::line(name, 0, points));
    let mut fig = Figure::new("Slot error over time", vec![panel]);
    fig.legend = vec![LegendEntry::line(name, 0)];
    fig
}
