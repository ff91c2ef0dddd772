//! Figure 8: every UAV's path in the horizontal plane, East rightwards and North upwards at equal
//! scale, with a circle at its first known position, a triangle pointing along its heading at its
//! last, the leader drawn thicker, and a ring where each UAV's slot is at the end (the slots are
//! offsets from the leader in the earth frame, as in the paper).

use super::axis::AxisSpec;
use super::figure::{Figure, LegendEntry};
use super::panel::{Mark, Marker, Panel, Series};
use super::{fleet_size, uav_name};
use crate::record::RunRecord;

pub fn figure(r: &RunRecord) -> Figure {
    let n = fleet_size(r);
    let x = AxisSpec::linear("East y (m)").pad(0.05);
    let y = AxisSpec::linear("North x (m)").pad(0.05);
    let mut panel = Panel::new(x, y);
    let mut legend = vec![];
    let last_of = |i: usize| {
        r.samples
            .iter()
            .rev()
            .find_map(|s| s.states.get(i).copied().flatten().filter(|s| s.is_finite()))
    };
    let leader_end = last_of(r.leader);
    for i in 0..n {
        let states = r.samples.iter().map(|s| s.states.get(i).copied().flatten());
        let known: Vec<_> = states.map(|s| s.filter(|s| s.is_finite())).collect();
        let points = known.iter().map(|s| s.map(|s| (s.y_m, s.x_m))).collect();
        let leader = i == r.leader;
        let name = if leader {
            format!("{} (leader)", uav_name(r, i))
        } else {
            uav_name(r, i)
        };
        let mut series = Series::line(&uav_name(r, i), i, points);
        series.width = if leader { 3.0 } else { 1.5 };
        panel.series.push(series);
        let mut entry = LegendEntry::line(&name, i);
        entry.width = if leader { 3.0 } else { 1.5 };
        legend.push(entry);
        let first = known.iter().flatten().next();
        let last = known.iter().flatten().next_back();
        if let Some(s) = first {
            let size = if leader { 5.5 } else { 4.0 };
            panel.marks.push(Mark {
                at: (s.y_m, s.x_m),
                marker: Marker::Circle,
                style: i,
                size,
            });
        }
        if let (Some(l), Some(slot)) = (leader_end, r.slots.get(i)) {
            panel.marks.push(Mark {
                at: (l.y_m + slot[3], l.x_m + slot[2]),
                marker: Marker::Ring,
                style: i,
                size: 6.0,
            });
        }
        if let Some(s) = last {
            let marker = Marker::Triangle(s.psi_rad);
            let size = if leader { 6.0 } else { 4.5 };
            panel.marks.push(Mark {
                at: (s.y_m, s.x_m),
                marker,
                style: i,
                size,
            });
        }
    }
    let neutral = |name: &str, marker| LegendEntry {
        name: name.to_string(),
        style: None,
        line: false,
        width: 1.0,
        marker: Some(marker),
    };
    legend.push(neutral("start", Marker::Circle));
    legend.push(neutral("slot at the end", Marker::Ring));
    legend.push(neutral(
        "end (heading)",
        Marker::Triangle(std::f64::consts::FRAC_PI_2),
    ));
    let mut fig = Figure::new("UAV trajectories", vec![panel]);
    fig.subtitle = (!r.verdict.is_empty()).then(|| r.verdict.clone());
    fig.legend = legend;
    fig.equal_aspect = true;
    fig
}
