//! SVG → PNG rendering with resvg, and a small writer for the hand-drawn SVG figures.

use std::fmt::Write as _;
use std::sync::Arc;

use resvg::tiny_skia;
use resvg::usvg;

use crate::markup::escape;

/// PNG pixels per SVG pixel.
pub(super) const PNG_SCALE: f32 = 2.0;

/// Font families tried in order for the generic `sans-serif` and `serif` families and for text
/// without a family.
const PREFERRED_FAMILIES: [&str; 5] = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "Arial", "Helvetica"];

/// Renders SVG text to PNG with the system fonts (loaded once per instance).
pub(super) struct Renderer {
    options: usvg::Options<'static>,
}

impl Renderer {
    /// Loads the system fonts and maps the generic families to an installed sans-serif face.
    /// Without any font, text is left out of the PNG.
    pub(super) fn new() -> Self {
        let mut db = usvg::fontdb::Database::new();
        db.load_system_fonts();
        let family = PREFERRED_FAMILIES
            .iter()
            .find(|name| db.faces().any(|f| f.families.iter().any(|(n, _)| n == *name)))
            .map(|s| (*s).to_owned())
            .or_else(|| {
                // Deterministic fallback: the alphabetically first family of the database.
                db.faces().flat_map(|f| f.families.iter().map(|(n, _)| n.clone())).min()
            });
        let mut options = usvg::Options::default();
        if let Some(family) = family {
            db.set_sans_serif_family(family.clone());
            db.set_serif_family(family.clone());
            options.font_family = family;
        }
        options.fontdb = Arc::new(db);
        Self { options }
    }

    /// Parses `svg` (the check that every figure is valid SVG) and renders it on white at
    /// [`PNG_SCALE`]; returns the PNG bytes.
    pub(super) fn png(&self, svg: &str) -> Result<Vec<u8>, String> {
        let tree = usvg::Tree::from_str(svg, &self.options).map_err(|e| format!("invalid SVG: {e}"))?;
        let size = tree.size();
        let width = (size.width() * PNG_SCALE).ceil() as u32;
        let height = (size.height() * PNG_SCALE).ceil() as u32;
        let mut pixmap =
            tiny_skia::Pixmap::new(width, height).ok_or_else(|| format!("bad PNG size {width}×{height}"))?;
        pixmap.fill(tiny_skia::Color::WHITE);
        resvg::render(&tree, tiny_skia::Transform::from_scale(PNG_SCALE, PNG_SCALE), &mut pixmap.as_mut());
        pixmap.encode_png().map_err(|e| format!("PNG encoding failed: {e}"))
    }
}

/// Font stack of the hand-drawn figures (the same generic family plotters writes).
const FONT: &str = "sans-serif";

/// Horizontal text anchor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Anchor {
    /// Text starts at x.
    Start,
    /// Text is centred on x.
    Middle,
    /// Text ends at x.
    End,
}

impl Anchor {
    fn name(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

/// Size (px), anchor, colour and weight of a text.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct TextStyle {
    /// Font size (px).
    pub size: f64,
    /// Horizontal anchor.
    pub anchor: Anchor,
    /// Colour (`#RRGGBB`).
    pub color: String,
    /// Bold face.
    pub bold: bool,
}

impl TextStyle {
    /// Regular text.
    pub(super) fn new(size: f64, anchor: Anchor, color: &str) -> Self {
        Self { size, anchor, color: color.to_owned(), bold: false }
    }

    /// Bold if `bold`.
    pub(super) fn bold(mut self, bold: bool) -> Self {
        self.bold = bold;
        self
    }
}

/// Stroke and fill of a shape.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Paint {
    /// Stroke colour (`#RRGGBB`) or `None`.
    pub stroke: Option<String>,
    /// Stroke width (px).
    pub width: f64,
    /// Fill colour or `None`.
    pub fill: Option<String>,
    /// Fill opacity.
    pub fill_opacity: f64,
    /// Dash pattern (`6 4`), if any.
    pub dash: Option<&'static str>,
}

impl Paint {
    /// A plain line.
    pub(super) fn line(color: &str, width: f64) -> Self {
        Self { stroke: Some(color.to_owned()), width, fill: None, fill_opacity: 1.0, dash: None }
    }

    /// A filled shape without outline.
    pub(super) fn filled(color: &str, opacity: f64) -> Self {
        Self { stroke: None, width: 0.0, fill: Some(color.to_owned()), fill_opacity: opacity, dash: None }
    }

    /// With a dash pattern.
    pub(super) fn dashed(mut self, dash: &'static str) -> Self {
        self.dash = Some(dash);
        self
    }

    /// With a fill.
    pub(super) fn with_fill(mut self, color: &str, opacity: f64) -> Self {
        self.fill = Some(color.to_owned());
        self.fill_opacity = opacity;
        self
    }

    fn attributes(&self) -> String {
        let mut s = String::new();
        match &self.stroke {
            Some(c) => {
                let _ =
                    write!(s, r#" stroke="{c}" stroke-width="{}" stroke-linejoin="round""#, num(self.width));
            }
            None => s.push_str(r#" stroke="none""#),
        }
        match &self.fill {
            Some(c) => {
                let _ = write!(s, r#" fill="{c}""#);
                if self.fill_opacity < 1.0 {
                    let _ = write!(s, r#" fill-opacity="{}""#, num(self.fill_opacity));
                }
            }
            None => s.push_str(r#" fill="none""#),
        }
        if let Some(d) = self.dash {
            let _ = write!(s, r#" stroke-dasharray="{d}""#);
        }
        s
    }
}

/// A hand-written SVG document (pixel coordinates, y down). Coordinates are written with two
/// decimals, so equal input gives byte-identical output.
pub(super) struct SvgDoc {
    body: String,
    width: u32,
    height: u32,
}

impl SvgDoc {
    /// An empty white canvas.
    pub(super) fn new(width: u32, height: u32) -> Self {
        let mut doc = Self { body: String::new(), width, height };
        let _ =
            writeln!(doc.body, r##"<rect x="0" y="0" width="{width}" height="{height}" fill="#FFFFFF"/>"##);
        doc
    }

    /// A polyline (`closed` = polygon). Non-finite points are skipped.
    pub(super) fn path(&mut self, points: &[(f64, f64)], closed: bool, paint: &Paint) {
        let pts: Vec<String> = points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| format!("{},{}", num(x), num(y)))
            .collect();
        if pts.is_empty() {
            return;
        }
        let tag = if closed { "polygon" } else { "polyline" };
        let _ = writeln!(self.body, r#"<{tag} points="{}"{}/>"#, pts.join(" "), paint.attributes());
    }

    /// A line segment.
    pub(super) fn line(&mut self, a: (f64, f64), b: (f64, f64), paint: &Paint) {
        self.path(&[a, b], false, paint);
    }

    /// A circle.
    pub(super) fn circle(&mut self, c: (f64, f64), r: f64, paint: &Paint) {
        if c.0.is_finite() && c.1.is_finite() {
            let _ = writeln!(
                self.body,
                r#"<circle cx="{}" cy="{}" r="{}"{}/>"#,
                num(c.0),
                num(c.1),
                num(r),
                paint.attributes()
            );
        }
    }

    /// A rectangle from its upper-left corner and size.
    pub(super) fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, paint: &Paint) {
        let _ = writeln!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}"{}/>"#,
            num(x),
            num(y),
            num(w),
            num(h),
            paint.attributes()
        );
    }

    /// Text with its baseline at `at.1`.
    pub(super) fn text(&mut self, at: (f64, f64), style: &TextStyle, s: &str) {
        let weight = if style.bold { r#" font-weight="bold""# } else { "" };
        let _ = writeln!(
            self.body,
            r#"<text x="{}" y="{}" font-family="{FONT}" font-size="{}" text-anchor="{}" fill="{}"{weight}>{}</text>"#,
            num(at.0),
            num(at.1),
            num(style.size),
            style.anchor.name(),
            style.color,
            escape(s)
        );
    }

    /// The finished document.
    pub(super) fn finish(self) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n{}</svg>\n",
            self.body,
            w = self.width,
            h = self.height
        )
    }
}

/// A coordinate with two decimals, without trailing zeros and never `-0`.
fn num(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" || s.is_empty() { "0".to_owned() } else { s.to_owned() }
}

/// A figure with only a title and a centred message (e.g. “no valid designs”).
pub(super) fn message_figure(width: u32, height: u32, title: &str, message: &str) -> String {
    let mut doc = SvgDoc::new(width, height);
    let cx = f64::from(width) / 2.0;
    doc.text((cx, 36.0), &TextStyle::new(20.0, Anchor::Middle, "#000000").bold(true), title);
    doc.rect(20.0, 56.0, f64::from(width) - 40.0, f64::from(height) - 76.0, &Paint::line("#BBBBBB", 1.0));
    doc.text((cx, f64::from(height) / 2.0 + 8.0), &TextStyle::new(18.0, Anchor::Middle, "#555555"), message);
    doc.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_and_escaping() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.001), "0");
        assert_eq!(num(2.505), "2.5");
        assert_eq!(num(-12.25), "-12.25");
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }

    #[test]
    fn message_figure_renders_to_png_of_the_scaled_size() {
        let svg = message_figure(300, 200, "T <1>", "no valid designs");
        let png = Renderer::new().png(&svg).expect("renders");
        let pixmap = tiny_skia::Pixmap::decode_png(&png).expect("decodes");
        assert_eq!((pixmap.width(), pixmap.height()), (600, 400));
    }

    #[test]
    fn invalid_svg_is_an_error_not_a_panic() {
        assert!(Renderer::new().png("<svg").is_err());
    }
}
