//! A minimal hand-written SVG writer: XML escaping, compact number formatting, and the handful of
//! elements the figures use. Every element whose coordinates are not all finite is silently
//! dropped, so no `NaN` or `inf` can ever reach the output.

use std::fmt::Write;

/// Escapes text for use in XML character data and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Control characters other than tab/newline are not allowed in XML 1.0.
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// Formats a finite pixel coordinate with at most one decimal (`12`, `3.5`, never `-0`).
pub fn num(v: f64) -> String {
    debug_assert!(v.is_finite());
    let r = (v * 10.0).round() / 10.0;
    if r == 0.0 || !r.is_finite() {
        "0".to_string()
    } else if r.fract() == 0.0 {
        format!("{}", r as i64)
    } else {
        format!("{r:.1}")
    }
}

fn finite(pts: &[(f64, f64)]) -> bool {
    pts.iter().all(|(x, y)| x.is_finite() && y.is_finite())
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy)]
pub struct Stroke {
    pub colour: &'static str,
    pub width: f64,
    /// SVG `stroke-dasharray`, e.g. `"6 3"`; `None` for solid.
    pub dash: Option<&'static str>,
}

impl Stroke {
    pub const fn solid(colour: &'static str, width: f64) -> Self {
        Self {
            colour,
            width,
            dash: None,
        }
    }

    fn attrs(&self) -> String {
        let mut s = format!(
            r#"stroke="{}" stroke-width="{}""#,
            self.colour,
            num(self.width)
        );
        if let Some(d) = self.dash {
            let _ = write!(s, r#" stroke-dasharray="{d}""#);
        }
        s
    }
}

/// Horizontal text alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

impl Anchor {
    fn as_str(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

/// A document under construction.
#[derive(Debug)]
pub struct Svg {
    width: f64,
    height: f64,
    body: String,
    next_id: usize,
}

impl Svg {
    pub fn new(width: f64, height: f64) -> Self {
        let mut svg = Self {
            width,
            height,
            body: String::new(),
            next_id: 0,
        };
        svg.body
            .push_str(r#"<rect width="100%" height="100%" fill="white"/>"#);
        svg.body.push('\n');
        svg
    }

    /// Opens a `<g>` with the given (already escaped) attributes.
    pub fn open_group(&mut self, attrs: &str) {
        let _ = writeln!(self.body, "<g {attrs}>");
    }

    pub fn close_group(&mut self) {
        self.body.push_str("</g>\n");
    }

    /// Defines a rectangular clip path and returns its id.
    pub fn clip_rect(&mut self, x: f64, y: f64, w: f64, h: f64) -> String {
        let id = format!("clip{}", self.next_id);
        self.next_id += 1;
        if finite(&[(x, y), (w, h)]) {
            let _ = writeln!(
                self.body,
                r#"<clipPath id="{id}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
                num(x),
                num(y),
                num(w.max(0.0)),
                num(h.max(0.0))
            );
        }
        id
    }

    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), stroke: &Stroke) {
        if !finite(&[a, b]) {
            return;
        }
        let _ = writeln!(
            self.body,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" {}/>"#,
            num(a.0),
            num(a.1),
            num(b.0),
            num(b.1),
            stroke.attrs()
        );
    }

    fn points(pts: &[(f64, f64)]) -> String {
        let mut s = String::with_capacity(pts.len() * 12);
        for (i, (x, y)) in pts.iter().enumerate() {
            if i > 0 {
                s.push(' ');
            }
            let _ = write!(s, "{},{}", num(*x), num(*y));
        }
        s
    }

    pub fn polyline(&mut self, pts: &[(f64, f64)], stroke: &Stroke) {
        if pts.len() < 2 || !finite(pts) {
            return;
        }
        let _ = writeln!(
            self.body,
            r#"<polyline fill="none" stroke-linejoin="round" {} points="{}"/>"#,
            stroke.attrs(),
            Self::points(pts)
        );
    }

    pub fn polygon(&mut self, pts: &[(f64, f64)], fill: &str, stroke: &Stroke) {
        if pts.len() < 3 || !finite(pts) {
            return;
        }
        let _ = writeln!(
            self.body,
            r#"<polygon fill="{fill}" {} points="{}"/>"#,
            stroke.attrs(),
            Self::points(pts)
        );
    }

    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, fill: &str, stroke: &Stroke) {
        if !finite(&[(x, y), (w, h)]) {
            return;
        }
        let _ = writeln!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{fill}" {}/>"#,
            num(x),
            num(y),
            num(w.max(0.0)),
            num(h.max(0.0)),
            stroke.attrs()
        );
    }

    pub fn circle(&mut self, c: (f64, f64), r: f64, fill: &str, stroke: &Stroke) {
        if !finite(&[c, (r, 0.0)]) {
            return;
        }
        let _ = writeln!(
            self.body,
            r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}" {}/>"#,
            num(c.0),
            num(c.1),
            num(r),
            stroke.attrs()
        );
    }

    /// Plain text (escaped here).
    pub fn text(&mut self, at: (f64, f64), size: f64, anchor: Anchor, s: &str) {
        self.markup(at, size, anchor, "", &escape(s));
    }

    /// Text whose content is trusted, already escaped markup (e.g. with a `<tspan>`), and
    /// `extra` attributes such as a rotation.
    pub fn markup(&mut self, at: (f64, f64), size: f64, anchor: Anchor, extra: &str, m: &str) {
        if !finite(&[at, (size, 0.0)]) {
            return;
        }
        let _ = writeln!(
            self.body,
            r#"<text x="{}" y="{}" font-size="{}" text-anchor="{}"{}{extra}>{m}</text>"#,
            num(at.0),
            num(at.1),
            num(size),
            anchor.as_str(),
            if extra.is_empty() { "" } else { " " }
        );
    }

    /// The finished document.
    pub fn finish(self) -> String {
        let (w, h) = (num(self.width.max(1.0)), num(self.height.max(1.0)));
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
             viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n{}</svg>\n",
            self.body
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_drops_non_finite() {
        assert_eq!(escape(r#"a<b & "c"'"#), "a&lt;b &amp; &quot;c&quot;&apos;");
        assert_eq!(num(-0.01), "0");
        assert_eq!(num(2.0), "2");
        assert_eq!(num(2.25), "2.3");
        let mut s = Svg::new(10.0, 10.0);
        let k = Stroke::solid("black", 1.0);
        s.line((0.0, f64::NAN), (1.0, 1.0), &k);
        s.polyline(&[(0.0, 0.0), (f64::INFINITY, 1.0)], &k);
        s.circle((1.0, 1.0), f64::NAN, "none", &k);
        let out = s.finish();
        assert!(!out.contains("NaN") && !out.contains("inf"));
        assert!(!out.contains("<line") && !out.contains("<polyline") && !out.contains("<circle"));
    }
}
