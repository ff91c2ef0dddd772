//! One plot panel: a framed data area with axes, grid, tick labels, series (polylines broken at
//! missing points), horizontal reference lines and point markers. A [`super::figure::Figure`]
//! lays panels out and decides their axes; the panel draws itself into the frame it is given.

use super::axis::{Axis, AxisSpec};
use super::palette;
use super::svg::{escape, Anchor, Stroke, Svg};

/// Marker shapes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Marker {
    Circle,
    /// A hollow circle (a target position).
    Ring,
    /// A triangle pointing along a heading, rad clockwise from screen-up (North when the panel
    /// has East rightwards and North upwards).
    Triangle(f64),
}

/// A data series.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    /// Palette style index.
    pub style: usize,
    pub width: f64,
    /// Raw data points; `None` breaks the line.
    pub points: Vec<Option<(f64, f64)>>,
    /// Draw lines between consecutive points.
    pub line: bool,
    /// Draw this marker at every point.
    pub marker: Option<Marker>,
}

impl Series {
    pub fn line(name: &str, style: usize, points: Vec<Option<(f64, f64)>>) -> Self {
        Self {
            name: name.to_string(),
            style,
            width: 1.5,
            points,
            line: true,
            marker: None,
        }
    }
}

/// A dashed horizontal reference line with a label.
#[derive(Debug, Clone)]
pub struct HLine {
    pub y: f64,
    pub label: String,
}

/// A single marker.
#[derive(Debug, Clone)]
pub struct Mark {
    pub at: (f64, f64),
    pub marker: Marker,
    pub style: usize,
    pub size: f64,
}

/// Everything drawn in one panel.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: Option<String>,
    pub x: AxisSpec,
    pub y: AxisSpec,
    pub series: Vec<Series>,
    pub hlines: Vec<HLine>,
    pub marks: Vec<Mark>,
}

/// Where a panel is drawn and with which resolved axes.
#[derive(Debug, Clone)]
pub struct Frame {
    pub left: f64,
    pub top: f64,
    pub width: f64,
    pub height: f64,
    pub x: Axis,
    pub y: Axis,
    pub x_label: bool,
}

impl Frame {
    /// Raw data point to pixels; `None` if it cannot be drawn.
    pub fn px(&self, (x, y): (f64, f64)) -> Option<(f64, f64)> {
        let tx = self.x.t(x)?;
        let ty = self.y.t(y)?;
        let p = (self.px_x(tx), self.px_y(ty));
        (p.0.is_finite() && p.1.is_finite()).then_some(p)
    }

    fn px_x(&self, t: f64) -> f64 {
        self.left + INSET + self.x.frac(t) * (self.width - 2.0 * INSET)
    }

    fn px_y(&self, t: f64) -> f64 {
        self.top + self.height - INSET - self.y.frac(t) * (self.height - 2.0 * INSET)
    }
}

/// Gap between the axis range's ends and the frame, px, so no data sits on the frame.
const INSET: f64 = 6.0;
const GRID: Stroke = Stroke::solid("#e6e6e6", 1.0);
const AXIS: Stroke = Stroke::solid("#555555", 1.0);

impl Panel {
    pub fn new(x: AxisSpec, y: AxisSpec) -> Self {
        Self {
            title: None,
            x,
            y,
            series: vec![],
            hlines: vec![],
            marks: vec![],
        }
    }

    /// Every raw x value.
    pub fn xs(&self) -> impl Iterator<Item = f64> + '_ {
        let s = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().flatten().map(|p| p.0));
        s.chain(self.marks.iter().map(|m| m.at.0))
    }

    /// Every raw y value.
    pub fn ys(&self) -> impl Iterator<Item = f64> + '_ {
        let s = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().flatten().map(|p| p.1));
        s.chain(self.marks.iter().map(|m| m.at.1))
            .chain(self.hlines.iter().map(|h| h.y))
    }

    /// Range of the drawable values in axis units.
    pub fn extent(
        spec: &AxisSpec,
        floor_t: f64,
        vals: impl Iterator<Item = f64>,
    ) -> Option<(f64, f64)> {
        vals.filter_map(|v| super::axis::transform(spec.kind, floor_t, v))
            .fold(None, |e, t| {
                Some(e.map_or((t, t), |(lo, hi): (f64, f64)| (lo.min(t), hi.max(t))))
            })
    }

    /// Draws the panel into `f`.
    pub fn draw(&self, svg: &mut Svg, f: &Frame) {
        let (l, t, w, h) = (f.left, f.top, f.width, f.height);
        svg.rect(l, t, w, h, "white", &Stroke::solid("none", 0.0));
        self.draw_axes(svg, f);
        let clip = svg.clip_rect(l - 5.0, t - 5.0, w + 10.0, h + 10.0);
        svg.open_group(&format!(r#"clip-path="url(#{clip})""#));
        for hl in &self.hlines {
            let Some(ty) = f.y.t(hl.y) else { continue };
            let y = f.px_y(ty);
            svg.line(
                (l, y),
                (l + w, y),
                &Stroke {
                    colour: "#444444",
                    width: 1.0,
                    dash: Some("5 4"),
                },
            );
            let extra = r##"fill="#444444""##;
            // Label above the line, or below it when the line is near the top of the frame.
            let ly = if y - t < 16.0 { y + 12.0 } else { y - 4.0 };
            svg.markup(
                (l + w - 4.0, ly),
                10.0,
                Anchor::End,
                extra,
                &escape(&hl.label),
            );
        }
        for s in &self.series {
            draw_series(svg, f, s);
        }
        for m in &self.marks {
            if let Some(p) = f.px(m.at) {
                draw_marker(svg, p, m.marker, m.size, palette::colour(m.style));
            }
        }
        svg.close_group();
        svg.rect(l, t, w, h, "none", &AXIS);
        if let Some(title) = &self.title {
            svg.markup(
                (l, t - 6.0),
                12.0,
                Anchor::Start,
                r#"font-weight="bold""#,
                &escape(title),
            );
        }
    }

    fn draw_axes(&self, svg: &mut Svg, f: &Frame) {
        let (l, t, w, h) = (f.left, f.top, f.width, f.height);
        let (b, r) = (t + h, l + w);
        let tick_text = r##"fill="#333333""##;
        for (tx, label) in &f.x.major {
            let x = f.px_x(*tx);
            svg.line((x, t), (x, b), &GRID);
            svg.line((x, b), (x, b + 4.0), &AXIS);
            svg.markup((x, b + 16.0), 11.0, Anchor::Middle, tick_text, label);
        }
        for (ty, label) in &f.y.major {
            let y = f.px_y(*ty);
            svg.line((l, y), (r, y), &GRID);
            svg.line((l - 4.0, y), (l, y), &AXIS);
            svg.markup((l - 7.0, y + 4.0), 11.0, Anchor::End, tick_text, label);
        }
        for ty in &f.y.minor {
            let y = f.px_y(*ty);
            svg.line((l - 2.5, y), (l, y), &AXIS);
        }
        if f.x_label {
            svg.text((l + w / 2.0, b + 34.0), 12.0, Anchor::Middle, &self.x.label);
        }
        let (yx, yy) = (l - 58.0, t + h / 2.0);
        let rot = format!(
            r#"transform="rotate(-90 {} {})""#,
            super::svg::num(yx),
            super::svg::num(yy)
        );
        svg.markup((yx, yy), 12.0, Anchor::Middle, &rot, &escape(&self.y.label));
    }
}

/// Splits a series into drawable runs of pixel points, each simplified so that no dropped point
/// lies more than [`SIMPLIFY_PX`] from the drawn line.
pub fn runs(f: &Frame, points: &[Option<(f64, f64)>]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![];
    let mut cur: Vec<(f64, f64)> = vec![];
    for p in points {
        match p.and_then(|p| f.px(p)) {
            Some(q) => cur.push(q),
            None if !cur.is_empty() => out.push(simplify(&std::mem::take(&mut cur))),
            None => {}
        }
    }
    if !cur.is_empty() {
        out.push(simplify(&cur));
    }
    out
}

/// Largest distance, px, of a dropped point from the simplified line.
pub const SIMPLIFY_PX: f64 = 0.25;

/// Ramer-Douglas-Peucker simplification (iterative) with tolerance [`SIMPLIFY_PX`].
fn simplify(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (p, q) = (pts[a], pts[b]);
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (i, r) in pts.iter().enumerate().take(b).skip(a + 1) {
            let d = if len < 1e-9 {
                (r.0 - p.0).hypot(r.1 - p.1)
            } else {
                ((r.0 - p.0) * dy - (r.1 - p.1) * dx).abs() / len
            };
            if d > worst.0 {
                worst = (d, i);
            }
        }
        if worst.0 > SIMPLIFY_PX {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    pts.iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

fn draw_series(svg: &mut Svg, f: &Frame, s: &Series) {
    let colour = palette::colour(s.style);
    let stroke = Stroke {
        colour,
        width: s.width,
        dash: palette::dash(s.style),
    };
    svg.open_group(&format!(
        r#"class="series" data-name="{}""#,
        escape(&s.name)
    ));
    for run in runs(f, &s.points) {
        if s.line && run.len() >= 2 {
            svg.polyline(&run, &stroke);
        } else if s.line && s.marker.is_none() {
            // An isolated point between gaps: show it as a dot rather than lose it.
            svg.circle(
                run[0],
                s.width.max(1.5),
                colour,
                &Stroke::solid("none", 0.0),
            );
        }
    }
    if let Some(m) = s.marker {
        for p in s.points.iter().flatten().filter_map(|p| f.px(*p)) {
            draw_marker(svg, p, m, 4.0, colour);
        }
    }
    svg.close_group();
}

/// Draws a marker of half-size `r` centred on `c` (filled, with a white rim).
pub fn draw_marker(svg: &mut Svg, c: (f64, f64), m: Marker, r: f64, colour: &'static str) {
    let rim = Stroke::solid("white", 1.0);
    match m {
        Marker::Circle => svg.circle(c, r, colour, &rim),
        Marker::Ring => svg.circle(c, r, "none", &Stroke::solid(colour, 1.5)),
        Marker::Triangle(heading) => {
            let (s, co) = heading.sin_cos();
            let d = (s, -co); // screen direction of the heading
            let n = (-d.1, d.0);
            let tip = (c.0 + 1.5 * r * d.0, c.1 + 1.5 * r * d.1);
            let back = (c.0 - r * d.0, c.1 - r * d.1);
            let a = (back.0 + r * n.0, back.1 + r * n.1);
            let b = (back.0 - r * n.0, back.1 - r * n.1);
            svg.polygon(&[tip, a, b], colour, &rim);
        }
    }
}
