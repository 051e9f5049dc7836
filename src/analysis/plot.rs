//! The one SVG plot writer (no plotting dependency): a figure of panels stacked top to bottom
//! sharing one x axis; each panel has its own y axis, linear or log on either axis, line, dot and
//! bar series with an inline legend, horizontal reference lines per panel and labelled vertical
//! reference lines through every panel (a flutter speed, say), axis labels with their units and
//! "nice" ticks; all text is escaped. The manoeuvre plots (time histories, sweep Bode), and the gap
//! report's time overlays, Bode with coherence and gap by band use it. The output is a standalone
//! SVG document that any browser, `rsvg-convert` or cairosvg renders; [`check_well_formed`] is a
//! small XML well-formedness check the tests run on every kind of figure.

use std::fmt::Write as _;

/// Axis scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scale {
    /// Linear axis.
    #[default]
    Linear,
    /// Base-10 logarithmic axis (values must be > 0; others are skipped).
    Log10,
}

impl Scale {
    /// The value on the drawn axis (log10 for a log axis).
    fn t(self, v: f64) -> f64 {
        match self {
            Scale::Linear => v,
            Scale::Log10 => v.log10(),
        }
    }

    /// Whether `v` can be drawn on this axis.
    fn accepts(self, v: f64) -> bool {
        v.is_finite() && (self == Scale::Linear || v > 0.0)
    }
}

/// One series on a panel: a line (a non-finite `y` breaks it), dots, or bars.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates, one per abscissa.
    pub y: Vec<f64>,
    /// Stroke colour (CSS); `None` takes the palette colour of the series' place in its panel.
    pub colour: Option<String>,
    /// Dashed line.
    pub dashed: bool,
    /// Draw a small dot at each point instead of a line.
    pub dots: bool,
    /// Draw bars instead: bar `i` spans `bars[i]` on the x axis (shared with the panel's other bar
    /// series, side by side) from the panel's [`Panel::bar_base`] to `y[i]`.
    pub bars: Option<Vec<(f64, f64)>>,
}

impl Series {
    /// A solid line with the next palette colour.
    pub fn line(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            ..Self::default()
        }
    }

    /// Bars: bar `i` covers `extents[i] = (x_lo, x_hi)` and reaches `y[i]`.
    pub fn bars(label: impl Into<String>, extents: Vec<(f64, f64)>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x: extents.iter().map(|e| 0.5 * (e.0 + e.1)).collect(),
            y,
            bars: Some(extents),
            ..Self::default()
        }
    }

    /// The same series in a fixed colour.
    pub fn coloured(mut self, colour: &str) -> Self {
        self.colour = Some(colour.to_string());
        self
    }

    /// The same series dashed.
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }

    /// The same series drawn as dots.
    pub fn dots(mut self) -> Self {
        self.dots = true;
        self
    }

    /// The x values that bound the series (bar edges for bars).
    fn x_extent(&self) -> Vec<f64> {
        match &self.bars {
            Some(b) => b.iter().flat_map(|e| [e.0, e.1]).collect(),
            None => self.x.clone(),
        }
    }
}

/// One panel: a y axis and its series.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Y-axis label, with its unit.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
    /// Fixed y range; `None` fits the data (with 5 % margins, in log10 on a log axis).
    pub y_range: Option<(f64, f64)>,
    /// Y-axis scale.
    pub y_scale: Scale,
    /// Horizontal reference lines (value, colour), drawn dashed.
    pub hlines: Vec<(f64, String)>,
    /// Where bars start: `None` is 0 on a linear axis and the bottom of a log axis.
    pub bar_base: Option<f64>,
}

impl Panel {
    /// A panel with a label and series.
    pub fn new(y_label: impl Into<String>, series: Vec<Series>) -> Self {
        Self {
            y_label: y_label.into(),
            series,
            ..Self::default()
        }
    }

    /// The same panel with a fixed y range.
    pub fn with_y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }

    /// The same panel with a log y axis.
    pub fn log_y(mut self) -> Self {
        self.y_scale = Scale::Log10;
        self
    }
}

/// A vertical reference line at one abscissa, drawn dashed through every panel of a figure
/// (e.g. a flutter speed on a V-g / V-f plot), optionally labelled at the top of the first panel.
#[derive(Debug, Clone, PartialEq)]
pub struct VLine {
    /// Abscissa (x-axis units); the line is skipped when it lies outside the drawn x range.
    pub x: f64,
    /// Stroke and label colour (CSS).
    pub colour: String,
    /// Text written just right of the line inside the first panel (empty: none).
    pub label: String,
}

impl VLine {
    /// An unlabelled line at `x` in `colour`.
    pub fn new(x: f64, colour: &str) -> Self {
        Self {
            x,
            colour: colour.to_string(),
            label: String::new(),
        }
    }

    /// The same line with a label.
    pub fn labelled(mut self, label: impl Into<String>) -> Self {
        self.label = label.into();
        self
    }
}

/// A figure: title, shared x axis, panels stacked top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title above the first panel.
    pub title: String,
    /// X-axis label, with its unit (drawn under the last panel).
    pub x_label: String,
    /// X-axis scale.
    pub x_scale: Scale,
    /// Fixed x range; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// The panels.
    pub panels: Vec<Panel>,
    /// Vertical reference lines through every panel (they do not widen a fitted x range).
    pub vlines: Vec<VLine>,
    /// Width, px.
    pub width_px: f64,
    /// Height of each panel, px.
    pub panel_height_px: f64,
}

/// Line colours, in order.
pub const PALETTE: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// One drawn axis: its scale, data range and pixel range.
struct Axis {
    scale: Scale,
    lo: f64,
    hi: f64,
    p_lo: f64,
    p_hi: f64,
}

impl Axis {
    /// Pixel coordinate of the data value `v`.
    fn px(&self, v: f64) -> f64 {
        let (a, b) = (self.scale.t(self.lo), self.scale.t(self.hi));
        self.p_lo + (self.scale.t(v) - a) / (b - a).max(1e-12) * (self.p_hi - self.p_lo)
    }

    /// `v` clamped into the axis range.
    fn clamp(&self, v: f64) -> f64 {
        v.clamp(self.lo.min(self.hi), self.lo.max(self.hi))
    }

    /// Whether `v` lies on the drawn axis.
    fn contains(&self, v: f64) -> bool {
        self.scale.accepts(v) && v >= self.lo.min(self.hi) && v <= self.lo.max(self.hi)
    }

    /// The tick values: nice linear ticks, or 1-2-5 per decade on a log axis (only the powers of
    /// ten, thinned to at most about eight, when the axis spans more than four decades).
    fn ticks(&self) -> Vec<f64> {
        match self.scale {
            Scale::Linear => ticks(self.lo, self.hi),
            Scale::Log10 => {
                let decades = (self.hi / self.lo).log10();
                if decades <= 4.0 {
                    log_ticks(self.lo, self.hi)
                } else {
                    let every = (decades / 8.0).ceil().max(1.0) as i32;
                    log_ticks(self.lo, self.hi)
                        .into_iter()
                        .filter(|t| {
                            let e = t.log10();
                            (e - e.round()).abs() < 1e-9
                                && (e.round() as i32).rem_euclid(every) == 0
                        })
                        .collect()
                }
            }
        }
    }
}

/// The range of the values drawable on `scale` with 5 % margins (in log10 on a log axis).
fn fit_range(scale: Scale, values: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = values
        .filter(|v| scale.accepts(*v))
        .map(|v| scale.t(v))
        .collect();
    let (lo, hi) = range_with_margin(&v);
    match scale {
        Scale::Linear => (lo, hi),
        Scale::Log10 if v.is_empty() => (0.1, 1.0),
        Scale::Log10 => (10f64.powf(lo), 10f64.powf(hi)),
    }
}

impl Figure {
    /// An empty figure, 760 px wide, 190 px per panel.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            x_scale: Scale::Linear,
            x_range: None,
            panels: Vec::new(),
            vlines: Vec::new(),
            width_px: 760.0,
            panel_height_px: 190.0,
        }
    }

    /// The same figure with a log x axis.
    pub fn log_x(mut self) -> Self {
        self.x_scale = Scale::Log10;
        self
    }

    /// The same figure with `panel` appended.
    pub fn with_panel(mut self, panel: Panel) -> Self {
        self.panels.push(panel);
        self
    }

    /// The same figure with the vertical reference line `line` added.
    pub fn with_vline(mut self, line: VLine) -> Self {
        self.vlines.push(line);
        self
    }

    /// The x range: fixed, or the drawable data exactly (a unit range when there is none).
    fn x_axis(&self, p_lo: f64, p_hi: f64) -> Axis {
        let scale = self.x_scale;
        let (lo, hi) = self.x_range.unwrap_or_else(|| {
            let xs: Vec<f64> = self
                .panels
                .iter()
                .flat_map(|p| p.series.iter().flat_map(|s| s.x_extent()))
                .filter(|v| scale.accepts(*v))
                .collect();
            let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if lo.is_finite() && hi > lo {
                (lo, hi)
            } else if lo.is_finite() {
                match scale {
                    Scale::Linear => (lo, lo + 1.0),
                    Scale::Log10 => (lo, 10.0 * lo),
                }
            } else {
                (if scale == Scale::Log10 { 0.1 } else { 0.0 }, 1.0)
            }
        });
        Axis {
            scale,
            lo,
            hi,
            p_lo,
            p_hi,
        }
    }

    /// Renders the figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        const ML: f64 = 78.0;
        const MR: f64 = 20.0;
        const MT: f64 = 26.0;
        const MB: f64 = 24.0;
        const TITLE: f64 = 26.0;
        const XAXIS: f64 = 40.0;
        let w = self.width_px;
        let ph = self.panel_height_px;
        let height = TITLE + ph * self.panels.len() as f64 + XAXIS;
        let xa = self.x_axis(ML, w - MR);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{height}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
            w / 2.0,
            escape(&self.title)
        );
        let xticks = xa.ticks();
        for (i, panel) in self.panels.iter().enumerate() {
            let oy = TITLE + i as f64 * ph;
            let (top, bottom) = (oy + MT, oy + ph - MB);
            let ys = panel.y_scale;
            let (y0, y1) = panel.y_range.unwrap_or_else(|| {
                let values = panel
                    .series
                    .iter()
                    .flat_map(|se| {
                        let xs = se.x.iter();
                        xs.zip(&se.y).filter_map(|(&xv, &yv)| {
                            let inside = xv >= xa.lo.min(xa.hi) && xv <= xa.lo.max(xa.hi);
                            inside.then_some(yv)
                        })
                    })
                    .chain(panel.hlines.iter().map(|h| h.0))
                    .chain(
                        panel
                            .series
                            .iter()
                            .any(|se| se.bars.is_some())
                            .then(|| panel.bar_base.unwrap_or(0.0)),
                    );
                fit_range(ys, values)
            });
            let ya = Axis {
                scale: ys,
                lo: y0,
                hi: y1,
                p_lo: bottom,
                p_hi: top,
            };
            let _ = writeln!(
                s,
                r#"<rect x="{ML}" y="{top:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
                w - ML - MR,
                bottom - top
            );
            for &t in &xticks {
                let x = xa.px(t);
                let _ = writeln!(
                    s,
                    r##"<line x1="{x:.1}" y1="{top:.1}" x2="{x:.1}" y2="{bottom:.1}" stroke="#e4e4e4"/>"##
                );
                if i + 1 == self.panels.len() {
                    let _ = writeln!(
                        s,
                        r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                        bottom + 15.0,
                        fmt_tick(t)
                    );
                }
            }
            for t in ya.ticks() {
                let y = ya.px(t);
                let _ = writeln!(
                    s,
                    r##"<line x1="{ML}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                    w - MR,
                    ML - 6.0,
                    y + 4.0,
                    fmt_tick(t)
                );
            }
            for (v, c) in &panel.hlines {
                if ya.contains(*v) {
                    let _ = writeln!(
                        s,
                        r#"<line x1="{ML}" y1="{0:.1}" x2="{1:.1}" y2="{0:.1}" stroke="{2}" stroke-dasharray="5 3"/>"#,
                        ya.px(*v),
                        w - MR,
                        escape(c)
                    );
                }
            }
            for vl in &self.vlines {
                if xa.contains(vl.x) {
                    let x = xa.px(vl.x);
                    let c = escape(&vl.colour);
                    let _ = writeln!(
                        s,
                        r#"<line x1="{x:.1}" y1="{top:.1}" x2="{x:.1}" y2="{bottom:.1}" stroke="{c}" stroke-dasharray="4 3"/>"#
                    );
                    if i == 0 && !vl.label.is_empty() {
                        let _ = writeln!(
                            s,
                            r#"<text x="{:.1}" y="{:.1}" fill="{c}">{}</text>"#,
                            x + 4.0,
                            top + 15.0,
                            escape(&vl.label)
                        );
                    }
                }
            }
            let _ = writeln!(
                s,
                r#"<text transform="translate(16 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
                (top + bottom) / 2.0,
                escape(&panel.y_label)
            );
            let n_bars = panel.series.iter().filter(|se| se.bars.is_some()).count();
            let mut k_bar = 0;
            let mut legend_x = ML + 6.0;
            for (k, se) in panel.series.iter().enumerate() {
                let c = escape(se.colour.as_deref().unwrap_or(PALETTE[k % PALETTE.len()]));
                let dash = if se.dashed {
                    r#" stroke-dasharray="6 3""#
                } else {
                    ""
                };
                if let Some(extents) = &se.bars {
                    let base = ya.clamp(panel.bar_base.unwrap_or(match ys {
                        Scale::Linear => 0.0,
                        Scale::Log10 => y0.min(y1),
                    }));
                    for (&(a, b), &yv) in extents.iter().zip(&se.y) {
                        if !(xa.scale.accepts(a) && xa.scale.accepts(b) && ys.accepts(yv)) {
                            continue;
                        }
                        // The bar's slot: its share of the middle 80 % of its extent.
                        let (pa, pb) = (xa.px(a), xa.px(b));
                        let slot = 0.8 * (pb - pa) / n_bars as f64;
                        let x = pa + 0.1 * (pb - pa) + k_bar as f64 * slot;
                        let (yt, yb) = (ya.px(ya.clamp(yv)), ya.px(base));
                        let _ = writeln!(
                            s,
                            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{c}" fill-opacity="0.8"/>"#,
                            x.min(x + slot),
                            yt.min(yb),
                            slot.abs(),
                            (yb - yt).abs()
                        );
                    }
                    k_bar += 1;
                } else if se.dots {
                    for (&xv, &yv) in se.x.iter().zip(&se.y) {
                        if ys.accepts(yv) && xa.scale.accepts(xv) {
                            let _ = writeln!(
                                s,
                                r#"<circle cx="{:.1}" cy="{:.1}" r="1.8" fill="{c}"/>"#,
                                xa.px(xv),
                                ya.px(ya.clamp(yv))
                            );
                        }
                    }
                } else {
                    let mut pts: Vec<String> = Vec::new();
                    let flush = |pts: &mut Vec<String>, s: &mut String| {
                        if pts.len() > 1 {
                            let _ = writeln!(
                                s,
                                r#"<polyline fill="none" stroke="{c}" stroke-width="1.3"{dash} points="{}"/>"#,
                                pts.join(" ")
                            );
                        }
                        pts.clear();
                    };
                    for (&xv, &yv) in se.x.iter().zip(&se.y) {
                        if !ys.accepts(yv) || !xa.scale.accepts(xv) {
                            flush(&mut pts, &mut s);
                            continue;
                        }
                        pts.push(format!("{:.1},{:.1}", xa.px(xv), ya.px(ya.clamp(yv))));
                    }
                    flush(&mut pts, &mut s);
                }
                if !se.label.is_empty() {
                    let (ly, ty) = (oy + MT - 9.0, oy + MT - 5.0);
                    if se.bars.is_some() {
                        let _ = write!(
                            s,
                            r#"<rect x="{legend_x:.1}" y="{:.1}" width="18" height="8" fill="{c}" fill-opacity="0.8"/>"#,
                            ly - 4.0
                        );
                    } else {
                        let _ = write!(
                            s,
                            r#"<line x1="{legend_x:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{c}" stroke-width="2"{dash}/>"#,
                            legend_x + 18.0
                        );
                    }
                    let _ = writeln!(
                        s,
                        r#"<text x="{:.1}" y="{ty:.1}">{}</text>"#,
                        legend_x + 22.0,
                        escape(&se.label)
                    );
                    legend_x += 34.0 + 7.0 * se.label.chars().count() as f64;
                }
            }
        }
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ML + 0.5 * (w - ML - MR),
            height - 8.0,
            escape(&self.x_label)
        );
        s.push_str("</svg>\n");
        s
    }
}

/// Escapes `&`, `<`, `>` and both quotes, so the text is safe as SVG text and attribute values.
pub fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// The range of the finite values with 5 % margins (a unit range around a constant).
pub fn range_with_margin(v: &[f64]) -> (f64, f64) {
    let lo = v
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(f64::INFINITY, f64::min);
    let hi = v
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1e-12) {
        let half = (lo.abs() * 0.05).max(1e-6);
        return (lo - half, hi + half);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// About five "nice" ticks (steps of 1, 2 or 5 times a power of ten) covering `[lo, hi]`.
pub fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    // Integer multiples of the step (no accumulated round-off), with a little slack at both
    // ends so a bound that is itself a multiple (-0.3 / 0.1 = -2.9999999999999996) is kept.
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|k| {
            let t = k as f64 * step;
            // Round to the step's decimal so 3 x 0.1 prints and compares as 0.3.
            let digits = (-step.log10().floor()).max(0.0) as i32 + 1;
            let p = 10f64.powi(digits);
            (t * p).round() / p
        })
        .collect()
}

/// Ticks of a log axis: 1, 2, 5 times each power of ten inside `[lo, hi]` (`lo > 0`).
pub fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo) {
        return Vec::new();
    }
    let mut out = Vec::new();
    let mut e = lo.log10().floor() as i32;
    while 10f64.powi(e) <= hi * (1.0 + 1e-9) {
        for m in [1.0, 2.0, 5.0] {
            let t = m * 10f64.powi(e);
            if t >= lo * (1.0 - 1e-9) && t <= hi * (1.0 + 1e-9) {
                out.push(t);
            }
        }
        e += 1;
    }
    out
}

/// A tick label: integers plain, otherwise one or two decimals without trailing zeros, and
/// exponent notation below 0.01.
pub fn fmt_tick(t: f64) -> String {
    if t.abs() >= 100.0 || t == t.round() {
        format!("{t:.0}")
    } else if t.abs() >= 1.0 {
        format!("{t:.1}")
    } else if t.abs() >= 0.01 {
        format!("{t:.2}").trim_end_matches('0').to_string()
    } else {
        format!("{t:.1e}")
    }
}

/// Reduces a dense series to at most about `max_points` points keeping each bucket's minimum and
/// maximum (in time order), so peaks survive: for plotting 1 kHz histories.
pub fn decimate_min_max(x: &[f64], y: &[f64], max_points: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len().min(y.len());
    let buckets = (max_points / 2).max(1);
    if n <= max_points {
        return (x[..n].to_vec(), y[..n].to_vec());
    }
    let per = n.div_ceil(buckets);
    let mut xo = Vec::with_capacity(2 * buckets);
    let mut yo = Vec::with_capacity(2 * buckets);
    for start in (0..n).step_by(per) {
        let end = (start + per).min(n);
        let (mut imin, mut imax) = (start, start);
        for i in start..end {
            if y[i] < y[imin] {
                imin = i;
            }
            if y[i] > y[imax] {
                imax = i;
            }
        }
        let (a, b) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        xo.push(x[a]);
        yo.push(y[a]);
        if b != a {
            xo.push(x[b]);
            yo.push(y[b]);
        }
    }
    (xo, yo)
}

/// Checks that `doc` is a well-formed XML document of the kind this module writes: one root
/// element, every start tag closed in order, attributes quoted and not repeated, and `&` only
/// in the five predefined entities or a character reference. Comments, `<?...?>` and
/// `<!DOCTYPE ...>` are skipped; CDATA is not supported. Returns what is wrong and where (byte
/// offset) otherwise. For tests of SVG output: it does not validate against the SVG schema.
pub fn check_well_formed(doc: &str) -> Result<(), String> {
    fn entities_ok(text: &str, at: usize) -> Result<(), String> {
        let mut rest = text;
        let mut off = at;
        while let Some(i) = rest.find('&') {
            let after = &rest[i + 1..];
            let end = after
                .find(';')
                .ok_or(format!("bare '&' at byte {}", off + i))?;
            let name = &after[..end];
            let ok = matches!(name, "amp" | "lt" | "gt" | "quot" | "apos")
                || name
                    .strip_prefix("#x")
                    .is_some_and(|h| !h.is_empty() && h.chars().all(|c| c.is_ascii_hexdigit()))
                || name
                    .strip_prefix('#')
                    .is_some_and(|d| !d.is_empty() && d.chars().all(|c| c.is_ascii_digit()));
            if !ok {
                return Err(format!("unknown entity '&{name};' at byte {}", off + i));
            }
            off += i + 1 + end + 1;
            rest = &after[end + 1..];
        }
        Ok(())
    }
    // The end of the XML name starting at byte `j` (`j` itself when there is none).
    let name_end = |j: usize| {
        let is_name_start = |c: char| c.is_ascii_alphabetic() || c == '_' || c == ':';
        let is_name = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | ':' | '-' | '.');
        doc[j..]
            .char_indices()
            .find(|&(k, c)| {
                if k == 0 {
                    !is_name_start(c)
                } else {
                    !is_name(c)
                }
            })
            .map_or(doc.len(), |(k, _)| j + k)
    };
    let bytes = doc.as_bytes();
    let mut stack: Vec<&str> = Vec::new();
    let mut roots = 0;
    let mut i = 0;
    while i < doc.len() {
        let next = doc[i..].find('<').map_or(doc.len(), |k| i + k);
        let text = &doc[i..next];
        if text.contains('>') {
            return Err(format!("'>' in text at byte {i}"));
        }
        if stack.is_empty() && !text.trim().is_empty() {
            return Err(format!("text outside the root element at byte {i}"));
        }
        entities_ok(text, i)?;
        if next == doc.len() {
            break;
        }
        i = next;
        let rest = &doc[i..];
        let skip = |open: &str, close: &str| -> Option<Result<usize, String>> {
            rest.starts_with(open).then(|| {
                rest.find(close)
                    .map(|k| k + close.len())
                    .ok_or(format!("unclosed '{open}' at byte {i}"))
            })
        };
        if let Some(r) = skip("<!--", "-->")
            .or_else(|| skip("<?", "?>"))
            .or_else(|| skip("<!DOCTYPE", ">"))
        {
            i += r?;
            continue;
        }
        if let Some(close) = rest.strip_prefix("</") {
            let end = close
                .find('>')
                .ok_or(format!("unclosed end tag at byte {i}"))?;
            let name = close[..end].trim_end();
            match stack.pop() {
                Some(open) if open == name => {}
                Some(open) => {
                    return Err(format!("</{name}> at byte {i} closes <{open}>"));
                }
                None => return Err(format!("</{name}> at byte {i} closes nothing")),
            }
            i += 2 + end + 1;
            continue;
        }
        // A start tag: name, attributes, then '>' or '/>'.
        let mut j = i + 1;
        let tag_name_end = name_end(j);
        if tag_name_end == j {
            return Err(format!("'<' not starting a tag at byte {i}"));
        }
        let name = &doc[j..tag_name_end];
        j = tag_name_end;
        let mut seen: Vec<&str> = Vec::new();
        loop {
            let ws = doc[j..].len() - doc[j..].trim_start().len();
            j += ws;
            match bytes.get(j) {
                None => return Err(format!("unclosed <{name}> tag at byte {i}")),
                Some(b'>') => {
                    stack.push(name);
                    j += 1;
                    break;
                }
                Some(b'/') if bytes.get(j + 1) == Some(&b'>') => {
                    j += 2;
                    break;
                }
                Some(_) if ws == 0 => {
                    return Err(format!(
                        "no space before an attribute of <{name}> at byte {j}"
                    ));
                }
                Some(_) => {}
            }
            let an_end = name_end(j);
            if an_end == j {
                return Err(format!("bad attribute in <{name}> at byte {j}"));
            }
            let attr = &doc[j..an_end];
            if seen.contains(&attr) {
                return Err(format!("attribute {attr} repeated in <{name}> at byte {j}"));
            }
            seen.push(attr);
            j = an_end;
            if bytes.get(j) != Some(&b'=') {
                return Err(format!(
                    "attribute {attr} of <{name}> has no '=' at byte {j}"
                ));
            }
            let q = match bytes.get(j + 1) {
                Some(&q) if q == b'"' || q == b'\'' => q as char,
                _ => return Err(format!("attribute {attr} of <{name}> is not quoted")),
            };
            let v_start = j + 2;
            let v_end = doc[v_start..]
                .find(q)
                .map(|k| v_start + k)
                .ok_or(format!("unclosed value of {attr} in <{name}>"))?;
            let value = &doc[v_start..v_end];
            if value.contains('<') {
                return Err(format!("'<' in the value of {attr} in <{name}>"));
            }
            entities_ok(value, v_start)?;
            j = v_end + 1;
        }
        // Depth 0 before this tag: one open element now, or none for `<x/>`.
        if stack.len() == usize::from(!doc[i..j].ends_with("/>")) {
            roots += 1;
        }
        i = j;
    }
    if let Some(open) = stack.last() {
        return Err(format!("<{open}> is never closed"));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements (one expected)"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        assert_eq!(ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(ticks(-0.3, 0.3), vec![-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]);
        assert_eq!(
            log_ticks(0.1, 20.0),
            vec![0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
        );
        assert_eq!(log_ticks(0.3, 0.4), Vec::<f64>::new());
        let labels: Vec<String> = [0.1, 0.25, 0.5, 2.5, 3.0, 150.0, 0.002]
            .into_iter()
            .map(fmt_tick)
            .collect();
        assert_eq!(labels, ["0.1", "0.25", "0.5", "2.5", "3", "150", "2.0e-3"]);
    }

    #[test]
    fn min_max_decimation_keeps_the_peak() {
        let x: Vec<f64> = (0..10_000).map(|i| i as f64).collect();
        let mut y = vec![0.0; 10_000];
        y[4321] = 7.0;
        y[777] = -3.0;
        let (xd, yd) = decimate_min_max(&x, &y, 200);
        assert!(xd.len() <= 200);
        assert!(yd.contains(&7.0) && yd.contains(&-3.0));
        assert!(xd.windows(2).all(|w| w[0] < w[1]), "time order kept");
    }

    #[test]
    fn svg_has_one_polyline_per_unbroken_series_and_escapes_text() {
        let mut f = Figure::new("a < b", "time (s)");
        f.panels.push(Panel::new(
            "y (deg)",
            vec![
                Series::line("one", vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 0.0]),
                Series::line(
                    "gap",
                    vec![0.0, 1.0, 2.0, 3.0],
                    vec![0.0, f64::NAN, 1.0, 2.0],
                )
                .dashed(),
            ],
        ));
        let svg = f.to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a &lt; b"));
        // "one" is one polyline; "gap" has a 1-point piece (not drawn) and a 2-point piece.
        assert_eq!(svg.matches("<polyline").count(), 2);
        check_well_formed(&svg).unwrap();
    }

    #[test]
    fn the_well_formedness_check_accepts_xml_and_names_each_fault() {
        let good =
            "<?xml version=\"1.0\"?>\n<!-- c --><a x=\"1\" y='&amp;'><b/>t &lt; u<c></c></a>\n";
        check_well_formed(good).unwrap();
        for (bad, what) in [
            ("<a><b></a>", "closes <b>"),
            ("<a>x & y</a>", "bare '&'"),
            ("<a>&nbsp;</a>", "unknown entity"),
            ("<a x=1/>", "not quoted"),
            ("<a x=\"1\" x=\"2\"/>", "repeated"),
            ("<a/><b/>", "2 root elements"),
            ("<a>", "never closed"),
            ("<a x=\"<\"/>", "'<' in the value"),
            ("<a> 1 > 0 </a>", "'>' in text"),
            ("text<a/>", "outside the root"),
            ("<a x=\"1\"y=\"2\"/>", "no space"),
        ] {
            let e = check_well_formed(bad).expect_err(bad);
            assert!(e.contains(what), "{bad}: {e}");
        }
    }

    /// A figure with every kind of series and axis: two stacked panels on a log x axis, lines
    /// broken by NaN and by non-positive values on a log y axis, dots, grouped bars, reference
    /// lines, and text that needs escaping everywhere.
    fn every_kind() -> Figure {
        let f: Vec<f64> = (0..50).map(|k| 0.1 * 1.12f64.powi(k)).collect();
        let mut mag: Vec<f64> = f.iter().map(|x| 1.0 / (1.0 + x * x)).collect();
        mag[10] = 0.0;
        mag[20] = f64::NAN;
        let mut top = Panel::new(
            "|H| (1) <ratio>",
            vec![
                Series::line("model \"A\" & 'B'", f.clone(), mag.clone()),
                Series::line("", f.clone(), mag.iter().map(|m| 2.0 * m).collect()).dots(),
            ],
        )
        .log_y();
        top.hlines.push((0.5, "#000000".into()));
        let bands = vec![(0.1, 0.2), (0.2, 0.4), (0.4, 0.8), (0.8, 1.6)];
        let mut bars = Panel::new(
            "gap / floor (1)",
            vec![
                Series::bars("q", bands.clone(), vec![0.5, 2.0, 8.0, 1.0]),
                Series::bars("Nz", bands, vec![1.5, f64::NAN, 0.2, 30.0]),
            ],
        )
        .log_y();
        bars.bar_base = Some(1.0);
        Figure::new("every kind <of> figure & more", "frequency (Hz)")
            .log_x()
            .with_panel(top)
            .with_panel(bars)
            .with_vline(VLine::new(1.0, "red").labelled("flutter <1 Hz> & \"so\""))
            .with_vline(VLine::new(1e6, "blue").labelled("off the axis"))
    }

    #[test]
    fn every_kind_of_figure_is_well_formed_xml() {
        let fig = every_kind();
        check_well_formed(&fig.to_svg()).unwrap();
        // Degenerate figures too: no panels, an empty panel, a constant series, all-NaN data.
        let mut empty = Figure::new("", "");
        check_well_formed(&empty.to_svg()).unwrap();
        empty.panels.push(Panel::new("nothing", vec![]));
        empty.panels.push(Panel::new(
            "constant",
            vec![Series::line("c", vec![1.0, 2.0], vec![3.0, 3.0])],
        ));
        empty.panels.push(
            Panel::new(
                "nan",
                vec![Series::line("n", vec![1.0, 2.0], vec![f64::NAN; 2])],
            )
            .log_y(),
        );
        let svg = empty.to_svg();
        check_well_formed(&svg).unwrap();
        assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
        let svg = fig.to_svg();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        assert!(svg.contains("model &quot;A&quot; &amp; &apos;B&apos;"));
        // The vertical line inside the x range is drawn in both panels and labelled once; the
        // one outside is not drawn.
        assert_eq!(
            svg.matches(r#"stroke="red" stroke-dasharray="4 3""#)
                .count(),
            2
        );
        assert_eq!(
            svg.matches("flutter &lt;1 Hz&gt; &amp; &quot;so&quot;")
                .count(),
            1
        );
        assert!(!svg.contains("off the axis") && !svg.contains(r#"stroke="blue""#));
    }

    #[test]
    fn log_axes_place_values_by_their_logarithm() {
        // On a log axis from 1 to 100, 10 is half way (log10 10 = 1 of 2 decades).
        let a = Axis {
            scale: Scale::Log10,
            lo: 1.0,
            hi: 100.0,
            p_lo: 0.0,
            p_hi: 200.0,
        };
        assert!((a.px(10.0) - 100.0).abs() < 1e-9);
        assert_eq!(a.ticks(), vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]);
        // Ten decades: powers of ten only, every other one (at most about eight ticks).
        let wide = Axis {
            lo: 1e-5,
            hi: 1e5,
            ..a
        };
        assert_eq!(wide.ticks(), vec![1e-4, 1e-2, 1.0, 1e2, 1e4]);
        // A log y panel fits the decades of its data with 5 % margins in log10: 0.01..100 spans
        // 4 decades, so 0.2 decade each side.
        let (lo, hi) = fit_range(Scale::Log10, [0.01, 100.0, 0.0, -1.0].into_iter());
        assert!((lo.log10() + 2.2).abs() < 1e-12 && (hi.log10() - 2.2).abs() < 1e-12);
        // The log y line is broken at the zero: two polylines for the first series.
        let svg = every_kind().to_svg();
        let first_panel = svg.split("gap / floor").next().unwrap();
        assert_eq!(
            first_panel.matches("<polyline").count(),
            3,
            "0 and NaN break the line"
        );
    }

    #[test]
    fn bars_sit_side_by_side_from_their_base() {
        // Two bar series over two extents on a linear 0..4 axis: the panel's plot area is
        // 190 - 26 - 24 = 140 px high, so a bar to 2 is 70 px and one to 4 is 140 px.
        let mut fig = Figure::new("bars", "x (1)");
        fig.x_range = Some((0.0, 2.0));
        fig.panels.push(
            Panel::new(
                "y (1)",
                vec![
                    Series::bars("a", vec![(0.0, 1.0), (1.0, 2.0)], vec![2.0, 4.0]),
                    Series::bars("b", vec![(0.0, 1.0), (1.0, 2.0)], vec![1.0, 3.0]),
                ],
            )
            .with_y_range(0.0, 4.0),
        );
        let svg = fig.to_svg();
        check_well_formed(&svg).unwrap();
        let bars: Vec<(f64, f64, f64)> = svg
            .lines()
            .filter(|l| {
                l.starts_with("<rect") && l.contains("fill-opacity") && !l.contains("height=\"8\"")
            })
            .map(|l| {
                let attr = |n: &str| -> f64 {
                    let v = l.split(&format!(" {n}=\"")).nth(1).unwrap();
                    v[..v.find('"').unwrap()].parse().unwrap()
                };
                (attr("x"), attr("width"), attr("height"))
            })
            .collect();
        assert_eq!(bars.len(), 4);
        let heights: Vec<f64> = bars.iter().map(|b| b.2).collect();
        assert_eq!(heights, vec![70.0, 140.0, 35.0, 105.0]);
        // Each extent is 331 px wide (760 - 78 - 20 = 662 for two); each bar has 40 % of it,
        // series "b" right after "a".
        assert!((bars[0].1 - 0.4 * 331.0).abs() < 0.1);
        assert!((bars[2].0 - (bars[0].0 + bars[0].1)).abs() < 0.1);
    }
}
