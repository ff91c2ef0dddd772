//! Figure 13: the distance between every pair of UAVs over time, from the trajectory samples,
//! with dashed lines at the safety distance and the communication range.

use super::axis::AxisSpec;
use super::figure::{Figure, LegendEntry};
use super::panel::{HLine, Panel, Series};
use super::{fleet_size, uav_name};
use crate::record::RunRecord;

pub fn figure(r: &RunRecord) -> Figure {
    let n = fleet_size(r);
    let y = AxisSpec::linear("Distance (m)").include(0.0);
    let mut panel = Panel::new(AxisSpec::linear("Time (s)"), y);
    let mut legend = vec![];
    let mut style = 0;
    for i in 0..n {
        for j in i + 1..n {
            let name = format!("{}-{}", uav_name(r, i), uav_name(r, j));
            let points = r.samples.iter().map(|s| {
                let a = s.states.get(i).copied().flatten()?;
                let b = s.states.get(j).copied().flatten()?;
                let d = (a.x_m - b.x_m).hypot(a.y_m - b.y_m);
                (d.is_finite() && s.t_s.is_finite()).then_some((s.t_s, d))
            });
            panel
                .series
                .push(Series::line(&name, style, points.collect()));
            legend.push(LegendEntry::line(&name, style));
            style += 1;
        }
    }
    for (v, what) in [(r.d_safe_m, "d_safe"), (r.d_com_m, "d_com")] {
        if v.is_finite() {
            panel.hlines.push(HLine {
                y: v,
                label: format!("{what} = {v} m"),
            });
        }
    }
    let mut fig = Figure::new("Pairwise distances", vec![panel]);
    fig.legend = legend;
    fig
}
