//! A whole figure: a title, optional subtitle and notes, one or more panels stacked vertically
//! (optionally sharing the x range, or a single panel drawn at equal aspect scale), and a legend
//! in columns to the right. Resolves every panel's axes from its data and renders the SVG text.

use super::axis::{Axis, Kind};
use super::palette;
use super::panel::{draw_marker, Frame, Marker, Panel};
use super::svg::{escape, Anchor, Stroke, Svg};
use super::ticks;

/// One legend line.
#[derive(Debug, Clone)]
pub struct LegendEntry {
    pub name: String,
    /// Palette style, or `None` for neutral grey.
    pub style: Option<usize>,
    pub line: bool,
    pub width: f64,
    pub marker: Option<Marker>,
}

impl LegendEntry {
    pub fn line(name: &str, style: usize) -> Self {
        Self {
            name: name.to_string(),
            style: Some(style),
            line: true,
            width: 1.5,
            marker: None,
        }
    }
}

/// A panel's resolved axes and inner size: `(x, y, width px, height px)`.
type Resolved = (Axis, Axis, f64, f64);

/// A figure under construction.
#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    pub subtitle: Option<String>,
    pub panels: Vec<Panel>,
    pub legend: Vec<LegendEntry>,
    /// All panels use the union of their x ranges (and only the last one labels x).
    pub shared_x: bool,
    /// Draw the (single) panel with the same metres per pixel on both axes.
    pub equal_aspect: bool,
    /// Inner height of each panel, px (ignored with `equal_aspect`).
    pub panel_height: f64,
}

const LEFT: f64 = 80.0;
const INNER_W: f64 = 620.0;
const BELOW: f64 = 48.0;
const PANEL_TITLE: f64 = 22.0;
const LEGEND_ROW: f64 = 17.0;
const MAX_EQUAL: f64 = 620.0;
const MIN_EQUAL: f64 = 260.0;

impl Figure {
    pub fn new(title: &str, panels: Vec<Panel>) -> Self {
        Self {
            title: title.to_string(),
            subtitle: None,
            panels,
            legend: vec![],
            shared_x: false,
            equal_aspect: false,
            panel_height: 400.0,
        }
    }

    /// Resolves the axes of every panel: `(x axis, y axis, inner width, inner height)`, plus
    /// notes about values clamped on log axes.
    fn resolve(&self) -> (Vec<Resolved>, Vec<String>) {
        let mut notes = vec![];
        let mut axes = vec![];
        let mut shared: Option<(f64, f64)> = None;
        let mut prepared = vec![];
        for p in &self.panels {
            let (fx, cx) = p.x.floor_for(p.xs());
            let (fy, cy) = p.y.floor_for(p.ys());
            for (clamped, floor) in [(cx, fx), (cy, fy)] {
                let note = format!("values \u{2264} 0 or undefined are drawn at 1e{floor}");
                if clamped && !notes.contains(&note) {
                    notes.push(note);
                }
            }
            let ex = Panel::extent(&p.x, fx, p.xs());
            let ey = Panel::extent(&p.y, fy, p.ys());
            if let Some((lo, hi)) = ex {
                shared = Some(shared.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
            }
            prepared.push((fx, fy, ex, ey));
        }
        for (p, (fx, fy, ex, ey)) in self.panels.iter().zip(prepared) {
            let ex = if self.shared_x { shared } else { ex };
            if self.equal_aspect && p.x.kind == Kind::Linear && p.y.kind == Kind::Linear {
                axes.push(equal_axes(p, ex, ey));
                continue;
            }
            let h = self.panel_height;
            // x tick labels are wider than they are tall.
            let x = Axis::resolve(&p.x, ex, fx, INNER_W / 2.0);
            let y = Axis::resolve(&p.y, ey, fy, h);
            axes.push((x, y, INNER_W, h));
        }
        (axes, notes)
    }

    /// The SVG document.
    pub fn render(&self) -> String {
        let (axes, notes) = self.resolve();
        let mut top = 34.0;
        if self.subtitle.is_some() {
            top += 16.0;
        }
        top += 14.0 * notes.len() as f64 + 8.0;
        let inner_w = axes.iter().map(|a| a.2).fold(200.0, f64::max);
        let titled = self.panels.iter().any(|p| p.title.is_some());
        let per_panel = |h: f64| h + BELOW + if titled { PANEL_TITLE } else { 0.0 };
        let panels_h: f64 = axes.iter().map(|a| per_panel(a.3)).sum();
        // Legend columns to the right of the panels.
        let rows = ((panels_h - BELOW) / LEGEND_ROW).floor().max(1.0) as usize;
        let cols = self.legend.len().div_ceil(rows);
        let chars = self
            .legend
            .iter()
            .map(|e| e.name.chars().count())
            .max()
            .unwrap_or(0);
        let col_w = 40.0 + 6.8 * chars as f64;
        let legend_w = if cols == 0 {
            0.0
        } else {
            16.0 + col_w * cols as f64
        };
        let width = LEFT + inner_w + legend_w + 24.0;
        let height = top + panels_h.max(LEGEND_ROW * rows.min(self.legend.len()) as f64) + 8.0;
        let mut svg = Svg::new(width, height);
        svg.markup(
            (width / 2.0, 22.0),
            15.0,
            Anchor::Middle,
            r#"font-weight="bold""#,
            &escape(&self.title),
        );
        let mut y = 34.0;
        if let Some(sub) = &self.subtitle {
            y += 12.0;
            svg.markup(
                (width / 2.0, y),
                11.0,
                Anchor::Middle,
                r##"fill="#444444""##,
                &escape(sub),
            );
            y += 4.0;
        }
        for n in &notes {
            y += 12.0;
            svg.markup(
                (width / 2.0, y),
                10.0,
                Anchor::Middle,
                r##"fill="#666666""##,
                &escape(n),
            );
        }
        let mut t = top;
        let last = axes.len().saturating_sub(1);
        for (i, (p, (x, yax, w, h))) in self.panels.iter().zip(axes).enumerate() {
            let ft = t + if titled { PANEL_TITLE } else { 0.0 };
            let frame = Frame {
                left: LEFT,
                top: ft,
                width: w,
                height: h,
                x,
                y: yax,
                x_label: !self.shared_x || i == last,
            };
            p.draw(&mut svg, &frame);
            t += per_panel(h);
        }
        let lx = LEFT + inner_w + 16.0;
        let ly = top + if titled { PANEL_TITLE } else { 0.0 };
        self.draw_legend(&mut svg, lx, ly, rows, col_w);
        svg.finish()
    }

    fn draw_legend(&self, svg: &mut Svg, x0: f64, y0: f64, rows: usize, col_w: f64) {
        if self.legend.is_empty() {
            return;
        }
        svg.open_group(r#"class="legend""#);
        for (i, e) in self.legend.iter().enumerate() {
            let x = x0 + col_w * (i / rows) as f64;
            let y = y0 + LEGEND_ROW * (i % rows) as f64 + 8.0;
            let colour = e.style.map_or("#555555", palette::colour);
            if e.line {
                let dash = e.style.and_then(palette::dash);
                svg.line(
                    (x, y),
                    (x + 24.0, y),
                    &Stroke {
                        colour,
                        width: e.width,
                        dash,
                    },
                );
            }
            if let Some(m) = e.marker {
                draw_marker(svg, (x + 12.0, y), m, 4.0, colour);
            }
            svg.text((x + 30.0, y + 4.0), 11.0, Anchor::Start, &e.name);
        }
        svg.close_group();
    }
}

/// Axes of an equal-aspect panel: the same metres per pixel on both axes, the plot area shaped
/// like the data (within [`MIN_EQUAL`, `MAX_EQUAL`] px a side) and one tick step for both.
fn equal_axes(p: &Panel, ex: Option<(f64, f64)>, ey: Option<(f64, f64)>) -> Resolved {
    let pad = |e: Option<(f64, f64)>, pad: f64| {
        let (lo, hi) = ticks::sanitize(e.map_or(0.0, |e| e.0), e.map_or(1.0, |e| e.1));
        let d = (hi - lo) * pad;
        (lo - d, hi + d)
    };
    let (mut x0, mut x1) = pad(ex, p.x.pad);
    let (mut y0, mut y1) = pad(ey, p.y.pad);
    // Neither axis may be degenerate relative to the other.
    let span = (x1 - x0).max(y1 - y0);
    let widen = |lo: &mut f64, hi: &mut f64, min: f64| {
        if *hi - *lo < min {
            let c = 0.5 * (*lo + *hi);
            *lo = c - 0.5 * min;
            *hi = c + 0.5 * min;
        }
    };
    widen(&mut x0, &mut x1, span * MIN_EQUAL / MAX_EQUAL);
    widen(&mut y0, &mut y1, span * MIN_EQUAL / MAX_EQUAL);
    let scale = (MAX_EQUAL / (x1 - x0)).min(MAX_EQUAL / (y1 - y0));
    let (w, h) = ((x1 - x0) * scale, (y1 - y0) * scale);
    // One step for both axes, small enough that the shorter axis still gets about three ticks.
    let short = (x1 - x0).min(y1 - y0);
    let step = ticks::nice_step(span, 6).min(ticks::nice_step(short, 3));
    (Axis::fixed(x0, x1, step), Axis::fixed(y0, y1, step), w, h)
}
