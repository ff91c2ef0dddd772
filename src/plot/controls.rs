//! Figures 11 and 12: the thrust and roll applied to every UAV over time, one step-plot panel per
//! UAV. Each horizon's `controls[step][uav]` is held for `horizon_s / controls.len()` from the
//! horizon's start; gaps between horizons and UAVs left out of a horizon break the line.

use super::axis::AxisSpec;
use super::figure::Figure;
use super::panel::{HLine, Panel, Series};
use super::{fleet_size, uav_name};
use crate::model::Control;
use crate::record::RunRecord;

/// The step-plot points of `value(control)` for UAV `i`.
pub fn steps(r: &RunRecord, i: usize, value: impl Fn(&Control) -> f64) -> Vec<Option<(f64, f64)>> {
    let mut pts = vec![];
    let mut end: Option<f64> = None;
    for h in &r.horizons {
        let m = h.controls.len();
        if m == 0 || !(r.horizon_s.is_finite() && r.horizon_s > 0.0) {
            continue;
        }
        let dt = r.horizon_s / m as f64;
        for (j, step) in h.controls.iter().enumerate() {
            let t0 = h.t_start_s + j as f64 * dt;
            let u = step.get(i).filter(|_| !h.excluded.contains(&i));
            let contiguous = end.is_some_and(|e| (t0 - e).abs() <= 1e-6 * r.horizon_s);
            if !contiguous {
                pts.push(None);
            }
            match u {
                Some(u) => {
                    let v = value(u);
                    pts.push(Some((t0, v)));
                    pts.push(Some((t0 + dt, v)));
                    end = Some(t0 + dt);
                }
                None => {
                    pts.push(None);
                    end = None;
                }
            }
        }
    }
    pts
}

fn figure(r: &RunRecord, title: &str, panels: Vec<Panel>) -> Figure {
    let mut fig = Figure::new(title, panels);
    fig.shared_x = true;
    fig.panel_height = if fleet_size(r) > 6 { 100.0 } else { 140.0 };
    fig
}

fn panel_for(r: &RunRecord, i: usize, y_label: &str, points: Vec<Option<(f64, f64)>>) -> Panel {
    let name = uav_name(r, i);
    let mut p = Panel::new(AxisSpec::linear("Time (s)"), AxisSpec::linear(y_label));
    p.title = Some(if i == r.leader {
        format!("{name} (leader)")
    } else {
        name.clone()
    });
    p.series.push(Series::line(&name, i, points));
    p
}

/// Figure 11: thrust, N.
pub fn thrust(r: &RunRecord) -> Figure {
    let panels = (0..fleet_size(r))
        .map(|i| {
            let mut p = panel_for(r, i, "Thrust (N)", steps(r, i, |u| u.thrust_n));
            p.y = p.y.include(0.0);
            if r.thrust_max_n.is_finite() {
                let label = format!("T max = {} N", r.thrust_max_n);
                p.hlines.push(HLine {
                    y: r.thrust_max_n,
                    label,
                });
            }
            p
        })
        .collect();
    figure(r, "Applied thrust", panels)
}

/// Figure 12: roll, degrees.
pub fn roll(r: &RunRecord) -> Figure {
    let lim = r.roll_max_rad.to_degrees();
    let panels = (0..fleet_size(r))
        .map(|i| {
            let mut p = panel_for(r, i, "Roll (deg)", steps(r, i, |u| u.roll_rad.to_degrees()));
            if lim.is_finite() {
                let fmt = |v: f64| format!("{:.1}", v).trim_end_matches(".0").to_string();
                p.hlines.push(HLine {
                    y: lim,
                    label: format!("+{} deg", fmt(lim)),
                });
                p.hlines.push(HLine {
                    y: -lim,
                    label: format!("-{} deg", fmt(lim)),
                });
            }
            p
        })
        .collect();
    figure(r, "Applied roll angle", panels)
}
