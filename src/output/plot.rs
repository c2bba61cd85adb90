//! Plots as PNG and SVG: the paper's Figure 15 (vesicles remaining and their mean normalized
//! distance to the active zone over time, with action potentials marked) and a general x–y
//! plot with interval bars and optional log axes (parameter sweeps, work-precision).
//!
//! Each plot is drawn twice through the same drawing code, once into an RGB buffer encoded
//! as PNG and once into an SVG string, and each file is written atomically. Text in the PNG
//! uses the embedded DejaVu Sans (see `fonts`); the SVG carries real `<text>` elements.

use super::atomic::write_atomic_bytes;
use super::fonts::{ensure_fonts, FAMILY};
use super::OutputError;
use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Pixel size of every plot (the SVG uses the same size in user units).
pub const PLOT_SIZE: (u32, u32) = (1000, 620);

/// The series behind the paper's Figure 15.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure15Data {
    /// Sample times.
    pub t: Vec<f64>,
    /// Vesicles remaining at each sample time (left axis).
    pub vesicles: Vec<f64>,
    /// Mean distance of the remaining vesicles from the active zone, normalized by the
    /// compartment diameter, at each sample time (right axis).
    pub distance: Vec<f64>,
    /// Times of action potentials, drawn as vertical marks.
    pub action_potentials: Vec<f64>,
    /// Label of the time axis with its unit, e.g. `time (µs)`.
    pub time_label: String,
    /// Real seconds per unit of `t`: the time axis then shows real time, in the unit that
    /// reads best (ms, s, min or h), and its label says so.
    pub seconds_per_time_unit: Option<f64>,
}

/// The data on a real time axis, if it has a scale to seconds: (data, label).
fn in_real_time(data: &Figure15Data) -> Figure15Data {
    let Some(sec) = data
        .seconds_per_time_unit
        .filter(|s| s.is_finite() && *s > 0.0)
    else {
        return data.clone();
    };
    let end = data
        .t
        .iter()
        .chain(&data.action_potentials)
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |a, v| a.max(v.abs()))
        * sec;
    let (per_second, unit) = match end {
        e if e < 2.0 => (1e3, "ms"),
        e if e < 300.0 => (1.0, "s"),
        e if e < 18000.0 => (1.0 / 60.0, "min"),
        _ => (1.0 / 3600.0, "h"),
    };
    let k = sec * per_second;
    Figure15Data {
        t: data.t.iter().map(|t| t * k).collect(),
        action_potentials: data.action_potentials.iter().map(|t| t * k).collect(),
        time_label: format!("time ({unit})"),
        seconds_per_time_unit: None,
        ..data.clone()
    }
}

/// One named series of an [`xy_plot`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct XySeries {
    /// Legend entry.
    pub name: String,
    /// (x, y) points, drawn as markers joined by lines in the given order.
    pub points: Vec<(f64, f64)>,
    /// Optional (low, high) interval in y for each point (e.g. a 95% confidence interval),
    /// drawn as a bar with caps; must have one entry per point.
    pub y_intervals: Option<Vec<(f64, f64)>>,
}

/// Colours for series, in order (the "tab10" palette, which stays distinguishable for
/// common colour-vision deficiencies).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Writes `<stem>.png` and `<stem>.svg` showing Figure 15: vesicles remaining (left axis)
/// and mean normalized distance to the active zone (right axis) against time, with a
/// vertical mark at each action potential. Non-finite samples leave gaps in the curves.
/// Returns the two paths written.
pub fn figure15(path_stem: &Path, data: &Figure15Data) -> Result<Vec<PathBuf>, OutputError> {
    let data = &in_real_time(data);
    let n = data.t.len();
    if data.vesicles.len() != n || data.distance.len() != n {
        return Err(OutputError::new(
            path_stem,
            format!(
                "figure 15 series differ in length: t {}, vesicles {}, distance {}",
                n,
                data.vesicles.len(),
                data.distance.len()
            ),
        ));
    }
    let xs = data
        .t
        .iter()
        .chain(&data.action_potentials)
        .copied()
        .filter(|v| v.is_finite());
    let x = pad_linear(min_max(xs).ok_or_else(|| {
        OutputError::new(
            path_stem,
            "figure 15 has no finite sample or action potential time",
        )
    })?);
    // The vesicle axis spans its data (a fall of a few vesicles in 200 must show).
    let (vlo, vhi) = min_max(data.vesicles.iter().copied().filter(|v| v.is_finite()))
        .unwrap_or((0.0f64, 1.0f64));
    let pad = (0.15 * (vhi - vlo)).max(1.0);
    let vrange = (vlo - pad).max(0.0).floor()..(vhi + pad).ceil();
    let dmax = max_or(&data.distance, 1.0) * 1.12;
    let dmax = if dmax > 0.0 { dmax } else { 1.0 };
    let fx = |t: f64| (t - x.start) / (x.end - x.start);
    let tracks: Vec<Vec<(f64, f64)>> = segments(&data.t, &data.vesicles)
        .into_iter()
        .map(|s| {
            s.into_iter()
                .map(|(t, v)| (fx(t), (v - vrange.start) / (vrange.end - vrange.start)))
                .collect()
        })
        .chain(
            segments(&data.t, &data.distance)
                .into_iter()
                .map(|s| s.into_iter().map(|(t, d)| (fx(t), d / dmax)).collect()),
        )
        .collect();
    check_range(path_stem, "time", &x)?;
    check_range(path_stem, "vesicle", &vrange)?;
    check_range(path_stem, "distance", &(0.0..dmax))?;
    let corner = legend_corner(&tracks);
    render_both(path_stem, |root| {
        draw_figure15(root, data, x.clone(), vrange.clone(), dmax, corner.clone())
    })
}

/// Writes `<stem>.png` and `<stem>.svg` with one line-and-marker series per entry of
/// `series` and its intervals as bars; `log_x` / `log_y` make that axis logarithmic (then
/// every point must be positive on it; interval ends at or below zero are cut at the axis
/// edge). Returns the two paths written.
pub fn xy_plot(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[XySeries],
    log_x: bool,
    log_y: bool,
) -> Result<Vec<PathBuf>, OutputError> {
    let err = |reason: String| OutputError::new(path_stem, reason);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for s in series {
        if let Some(iv) = &s.y_intervals {
            if iv.len() != s.points.len() {
                return Err(err(format!(
                    "series {:?} has {} points but {} intervals",
                    s.name,
                    s.points.len(),
                    iv.len()
                )));
            }
        }
        for (i, &(x, y)) in s.points.iter().enumerate() {
            if (log_x && x <= 0.0) || (log_y && y <= 0.0) {
                return Err(err(format!(
                    "series {:?}, point {i} = ({x}, {y}) is not positive on a log axis",
                    s.name
                )));
            }
            if x.is_finite() && y.is_finite() {
                xs.push(x);
                ys.push(y);
                if let Some(iv) = &s.y_intervals {
                    let (lo, hi) = iv[i];
                    ys.extend(
                        [lo, hi]
                            .into_iter()
                            .filter(|v| v.is_finite() && (!log_y || *v > 0.0)),
                    );
                }
            }
        }
    }
    let x = min_max(xs.into_iter()).ok_or_else(|| err("plot has no finite point".into()))?;
    let y = min_max(ys.into_iter()).ok_or_else(|| err("plot has no finite point".into()))?;
    let x = if log_x { pad_log(x) } else { pad_linear(x) };
    let y = if log_y { pad_log(y) } else { pad_linear(y) };
    check_range(path_stem, "x", &x)?;
    check_range(path_stem, "y", &y)?;
    let frac = |v: f64, r: &Range<f64>, log: bool| {
        if log {
            (v.ln() - r.start.ln()) / (r.end.ln() - r.start.ln())
        } else {
            (v - r.start) / (r.end - r.start)
        }
    };
    let tracks: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|&(a, b)| (frac(a, &x, log_x), frac(b, &y, log_y)))
                .collect()
        })
        .collect();
    let labels = XyLabels {
        title,
        x_label,
        y_label,
        legend: legend_corner(&tracks),
    };
    // The coordinate types differ between linear and log axes, so each combination is its
    // own instantiation of the one generic drawing function.
    render_both(path_stem, |root| match (log_x, log_y) {
        (false, false) => draw_xy(root, x.clone(), y.clone(), &labels, series),
        (true, false) => draw_xy(root, x.clone().log_scale(), y.clone(), &labels, series),
        (false, true) => draw_xy(root, x.clone(), y.clone().log_scale(), &labels, series),
        (true, true) => draw_xy(
            root,
            x.clone().log_scale(),
            y.clone().log_scale(),
            &labels,
            series,
        ),
    })
}

struct XyLabels<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    legend: SeriesLabelPosition,
}

/// Renders `draw` to PNG and SVG and writes both next to `stem`.
fn render_both<F>(stem: &Path, draw: F) -> Result<Vec<PathBuf>, OutputError>
where
    F: Fn(AnyArea<'_, '_>) -> Result<(), String>,
{
    ensure_fonts().map_err(|e| OutputError::new(stem, e))?;
    let png_path = with_suffix(stem, "png");
    let svg_path = with_suffix(stem, "svg");
    let (w, h) = PLOT_SIZE;

    let mut rgb = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw(AnyArea::Bitmap(&root))
            .map_err(|e| OutputError::new(&png_path, format!("drawing plot: {e}")))?;
    }
    let png = encode_png(w, h, &rgb).map_err(|e| OutputError::new(&png_path, e))?;

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        draw(AnyArea::Svg(&root))
            .map_err(|e| OutputError::new(&svg_path, format!("drawing plot: {e}")))?;
    }

    write_atomic_bytes(&png_path, &png)?;
    write_atomic_bytes(&svg_path, svg.as_bytes())?;
    Ok(vec![png_path, svg_path])
}

/// The two concrete drawing areas a plot is rendered on.
enum AnyArea<'r, 'b> {
    Bitmap(&'r DrawingArea<BitMapBackend<'b>, Shift>),
    Svg(&'r DrawingArea<SVGBackend<'b>, Shift>),
}

/// Calls a backend-generic drawing function on whichever area this is.
macro_rules! on_area {
    ($area:expr, |$root:ident| $body:expr) => {
        match $area {
            AnyArea::Bitmap($root) => $body,
            AnyArea::Svg($root) => $body,
        }
    };
}

fn draw_figure15(
    area: AnyArea<'_, '_>,
    data: &Figure15Data,
    x: Range<f64>,
    v: Range<f64>,
    dmax: f64,
    legend: SeriesLabelPosition,
) -> Result<(), String> {
    on_area!(area, |root| figure15_on(
        root,
        data,
        x,
        v.clone(),
        dmax,
        legend
    ))
}

fn draw_xy<X, Y>(
    area: AnyArea<'_, '_>,
    x: X,
    y: Y,
    labels: &XyLabels<'_>,
    series: &[XySeries],
) -> Result<(), String>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    on_area!(area, |root| xy_on(root, x, y, labels, series))
}

fn figure15_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &Figure15Data,
    x: Range<f64>,
    v: Range<f64>,
    dmax: f64,
    legend: SeriesLabelPosition,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let vesicle_color = RGBColor(31, 119, 180);
    let distance_color = RGBColor(214, 39, 40);
    let ap_color = RGBColor(90, 90, 90);
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(root)
        .caption(
            "Vesicle depletion and distance to the active zone",
            (FAMILY, 24),
        )
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(76)
        .right_y_label_area_size(84)
        .build_cartesian_2d(x.clone(), v.clone())
        .map_err(e)?
        .set_secondary_coord(x, 0.0..dmax);
    chart
        .configure_mesh()
        .x_desc(data.time_label.as_str())
        .y_desc("vesicles remaining")
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 19))
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .light_line_style(WHITE)
        .bold_line_style(BLACK.mix(0.08))
        .draw()
        .map_err(e)?;
    chart
        .configure_secondary_axes()
        .y_desc("mean distance to active zone / compartment diameter")
        .label_style((FAMILY, 16).into_font().color(&distance_color))
        .axis_desc_style((FAMILY, 19).into_font().color(&distance_color))
        .y_label_formatter(&|v| tick_label(*v))
        .draw()
        .map_err(e)?;

    let aps: Vec<f64> = data
        .action_potentials
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    if !aps.is_empty() {
        let style = ap_color.mix(0.7).stroke_width(2);
        chart
            .draw_series(
                aps.iter()
                    .map(|&t| PathElement::new(vec![(t, v.start), (t, v.end)], style)),
            )
            .map_err(e)?
            .label("action potential")
            .legend(move |(x, y)| PathElement::new(vec![(x + 9, y - 8), (x + 9, y + 8)], style));
    }

    let vstyle = vesicle_color.stroke_width(3);
    let mut first = true;
    for seg in segments(&data.t, &data.vesicles) {
        let anno = chart.draw_series(LineSeries::new(seg, vstyle)).map_err(e)?;
        if std::mem::take(&mut first) {
            anno.label("vesicles remaining (left)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], vstyle));
        }
    }
    let dstyle = distance_color.stroke_width(2);
    let mut first = true;
    for seg in segments(&data.t, &data.distance) {
        let anno = chart
            .draw_secondary_series(LineSeries::new(seg, dstyle))
            .map_err(e)?;
        if std::mem::take(&mut first) {
            anno.label("mean distance to active zone (right)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], dstyle));
        }
    }
    chart
        .configure_series_labels()
        .position(legend)
        .label_font((FAMILY, 16))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.5))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

fn xy_on<DB, X, Y>(
    root: &DrawingArea<DB, Shift>,
    x: X,
    y: Y,
    labels: &XyLabels<'_>,
    series: &[XySeries],
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(root)
        .caption(labels.title, (FAMILY, 24))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(84)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(labels.x_label)
        .y_desc(labels.y_label)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 19))
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .light_line_style(BLACK.mix(0.04))
        .bold_line_style(BLACK.mix(0.1))
        .draw()
        .map_err(e)?;
    // Interval ends beyond the axis (e.g. <= 0 on a log axis) are cut at its edge.
    let (ylo, yhi) = {
        let r = chart.y_range();
        (r.start, r.end)
    };
    for (k, s) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let line = color.stroke_width(2);
        let finite: Vec<(usize, (f64, f64))> = s
            .points
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, (x, y))| x.is_finite() && y.is_finite())
            .collect();
        if let Some(iv) = &s.y_intervals {
            chart
                .draw_series(finite.iter().filter_map(|&(i, (x, y))| {
                    let (lo, hi) = iv[i];
                    if !(lo.is_finite() && hi.is_finite()) {
                        return None;
                    }
                    let lo = if lo > ylo { lo } else { ylo };
                    let hi = if hi < yhi { hi } else { yhi };
                    Some(ErrorBar::new_vertical(
                        x,
                        lo,
                        y,
                        hi,
                        color.mix(0.8).stroke_width(2),
                        10,
                    ))
                }))
                .map_err(e)?;
        }
        let xs: Vec<f64> = finite.iter().map(|p| p.1 .0).collect();
        let ys: Vec<f64> = finite.iter().map(|p| p.1 .1).collect();
        chart
            .draw_series(LineSeries::new(
                xs.iter().copied().zip(ys.iter().copied()),
                line,
            ))
            .map_err(e)?
            .label(s.name.as_str())
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (20, 0)], line)
                    + Circle::new((10, 0), 4, color.filled())
            });
        chart
            .draw_series(
                finite
                    .iter()
                    .map(|&(_, p)| Circle::new(p, 4, color.filled())),
            )
            .map_err(e)?;
    }
    if series.iter().any(|s| !s.name.is_empty()) {
        chart
            .configure_series_labels()
            .position(labels.legend.clone())
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.5))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)
}

/// The legend position whose region the data cross least, so the legend hides as little
/// as possible. `tracks` are polylines in axis fractions (0..1 on both axes); the lines
/// between points count too, sampled finely, since a legend over a line hides it as much
/// as one over a marker. Ties go to the earlier candidate (upper right first, as usual).
fn legend_corner(tracks: &[Vec<(f64, f64)>]) -> SeriesLabelPosition {
    use SeriesLabelPosition as P;
    // (position, x range, y range) of the area a legend of a few entries covers.
    let candidates = [
        (P::UpperRight, 0.55..=1.0, 0.72..=1.0),
        (P::UpperLeft, 0.0..=0.45, 0.72..=1.0),
        (P::LowerRight, 0.55..=1.0, 0.0..=0.28),
        (P::LowerLeft, 0.0..=0.45, 0.0..=0.28),
        (P::MiddleRight, 0.55..=1.0, 0.36..=0.64),
        (P::MiddleLeft, 0.0..=0.45, 0.36..=0.64),
        (P::UpperMiddle, 0.28..=0.72, 0.72..=1.0),
        (P::LowerMiddle, 0.28..=0.72, 0.0..=0.28),
    ];
    let mut samples = Vec::new();
    for t in tracks {
        if let [only] = t.as_slice() {
            samples.push(*only);
        }
        for w in t.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            for k in 0..=16 {
                let f = k as f64 / 16.0;
                samples.push((x0 + f * (x1 - x0), y0 + f * (y1 - y0)));
            }
        }
    }
    let mut best = (usize::MAX, P::UpperRight);
    for (pos, xr, yr) in candidates {
        let n = samples
            .iter()
            .filter(|(x, y)| xr.contains(x) && yr.contains(y))
            .count();
        if n < best.0 {
            best = (n, pos);
        }
    }
    best.1
}

/// `stem` with `.ext` appended (not substituted: a stem like `run.1/fig` or `sweep_0.5`
/// keeps its dots).
pub(crate) fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Encodes a packed RGB8 buffer as PNG bytes.
pub(crate) fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc
        .write_header()
        .map_err(|e| format!("encoding PNG header: {e}"))?;
    w.write_image_data(rgb)
        .map_err(|e| format!("encoding PNG data: {e}"))?;
    w.finish().map_err(|e| format!("finishing PNG: {e}"))?;
    Ok(out)
}

/// Consecutive runs of finite (x, y) points: a NaN sample (no data) breaks the line rather
/// than being bridged.
fn segments(xs: &[f64], ys: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![Vec::new()];
    for (&x, &y) in xs.iter().zip(ys) {
        if x.is_finite() && y.is_finite() {
            if let Some(last) = out.last_mut() {
                last.push((x, y));
            }
        } else if out.last().is_some_and(|s| !s.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

fn min_max(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

fn max_or(values: &[f64], default: f64) -> f64 {
    min_max(values.iter().copied()).map_or(default, |(_, hi)| hi)
}

/// Axis ranges must be finite and non-empty for plotters to map them; values near
/// `f64::MAX` would overflow the padding.
fn check_range(stem: &Path, axis: &str, r: &Range<f64>) -> Result<(), OutputError> {
    if r.start.is_finite() && r.end.is_finite() && r.end > r.start {
        Ok(())
    } else {
        Err(OutputError::new(
            stem,
            format!(
                "{axis} axis range {}..{} cannot be plotted (values too large?)",
                r.start, r.end
            ),
        ))
    }
}

/// A linear axis range with 4% room either side; a single value gets a unit-wide range
/// (plotters cannot map an empty range).
fn pad_linear((lo, hi): (f64, f64)) -> Range<f64> {
    let span = hi - lo;
    if span > 0.0 && span.is_finite() {
        (lo - 0.04 * span)..(hi + 0.04 * span)
    } else {
        let half = if lo != 0.0 { 0.5 * lo.abs() } else { 1.0 };
        (lo - half)..(hi + half)
    }
}

/// A log axis range with room either side (a factor 1.25, or a decade for a single value).
fn pad_log((lo, hi): (f64, f64)) -> Range<f64> {
    if hi > lo {
        (lo / 1.25)..(hi * 1.25)
    } else {
        (lo / 10.0)..(hi * 10.0)
    }
}

/// Tick labels: up to 4 significant digits without trailing zeros, so floating-point
/// noise in tick values (0.30000000000000004) never reaches the page; exponent form for
/// very large or small magnitudes.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.3e}");
        // "1.000e-4" -> "1e-4", "2.500e6" -> "2.5e6"
        if let Some((m, ex)) = s.split_once('e') {
            let m = trim_zeros(m);
            return format!("{m}e{ex}");
        }
        return s;
    }
    let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    trim_zeros(&format!("{v:.decimals$}")).to_string()
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testutil::{decode_png, keep, scratch_dir};

    /// A synthetic run shaped like the paper's: vesicles drop at each action potential,
    /// distance shrinks as the cluster forms and jumps up after each release.
    fn fig15_data() -> Figure15Data {
        let aps = vec![600.0, 1200.0, 1800.0];
        let mut d = Figure15Data {
            action_potentials: aps.clone(),
            time_label: "time (µs)".into(),
            ..Default::default()
        };
        for i in 0..=240 {
            let t = i as f64 * 10.0;
            let fired = aps.iter().filter(|&&a| a + 20.0 <= t).count() as f64;
            let since = aps
                .iter()
                .filter(|&&a| a <= t)
                .map(|a| t - a)
                .fold(f64::INFINITY, f64::min);
            let bump = if since.is_finite() {
                0.15 * (-since / 120.0).exp()
            } else {
                0.0
            };
            d.t.push(t);
            d.vesicles.push(200.0 - 6.0 * fired);
            d.distance.push(0.1 + 0.3 * (-t / 400.0).exp() + bump);
        }
        d
    }

    fn assert_png_ok(path: &Path) -> Vec<u8> {
        let (w, h, px) = decode_png(path);
        assert_eq!((w, h), PLOT_SIZE);
        assert!(px.chunks(3).any(|p| p != &px[0..3]), "PNG is one colour");
        px
    }

    fn count_colour(px: &[u8], want: [u8; 3], tol: i32) -> usize {
        px.chunks(3)
            .filter(|p| {
                p.iter()
                    .zip(want)
                    .all(|(&a, b)| (a as i32 - b as i32).abs() <= tol)
            })
            .count()
    }

    #[test]
    fn figure15_writes_png_and_svg() {
        let dir = scratch_dir("fig15");
        let paths = figure15(&dir.join("figure15"), &fig15_data()).unwrap();
        assert_eq!(
            paths,
            vec![dir.join("figure15.png"), dir.join("figure15.svg")]
        );
        let px = assert_png_ok(&paths[0]);
        // Both curves are drawn in their own colours.
        assert!(
            count_colour(&px, [31, 119, 180], 10) > 500,
            "no vesicle curve"
        );
        assert!(
            count_colour(&px, [214, 39, 40], 10) > 300,
            "no distance curve"
        );
        // Three vertical action potential marks, grey at 70% over white, about 500 px
        // tall each.
        let grey = count_colour(&px, [140, 140, 140], 8);
        assert!(grey > 1000, "action potential marks: {grey} px");
        let svg = std::fs::read_to_string(&paths[1]).unwrap();
        assert!(svg.contains("<svg"));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("time (µs)"), "axis label with unit in SVG");
        assert!(svg.contains("vesicles remaining"));
        assert!(svg.contains("action potential"));
        keep(&paths[0]);
        keep(&paths[1]);
    }

    #[test]
    fn figure15_png_text_is_drawn() {
        // Same data with and without labels: text pixels must make the images differ in the
        // label areas, which would not happen if the font were missing.
        let dir = scratch_dir("fig15-text");
        let mut d = fig15_data();
        let a = figure15(&dir.join("a"), &d).unwrap();
        d.time_label = "a much longer time axis label (ms)".into();
        let b = figure15(&dir.join("b"), &d).unwrap();
        let (_, _, pa) = decode_png(&a[0]);
        let (_, _, pb) = decode_png(&b[0]);
        let differing = pa
            .chunks(3)
            .zip(pb.chunks(3))
            .filter(|(x, y)| x != y)
            .count();
        assert!(differing > 200, "only {differing} pixels differ");
    }

    #[test]
    fn figure15_rejects_mismatched_series() {
        let dir = scratch_dir("fig15-bad");
        let mut d = fig15_data();
        d.distance.pop();
        let err = figure15(&dir.join("f"), &d).unwrap_err();
        assert!(err.reason().contains("differ in length"), "{err}");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        let err = figure15(&dir.join("f"), &Figure15Data::default()).unwrap_err();
        assert!(err.reason().contains("no finite"), "{err}");
    }

    #[test]
    fn figure15_survives_nan_gaps_and_flat_data() {
        let dir = scratch_dir("fig15-nan");
        let d = Figure15Data {
            t: vec![0.0, 1.0, 2.0, 3.0],
            vesicles: vec![5.0, f64::NAN, 5.0, 5.0],
            distance: vec![0.0, 0.0, f64::NAN, 0.0],
            action_potentials: vec![],
            time_label: "t".into(),
            seconds_per_time_unit: None,
        };
        let paths = figure15(&dir.join("f"), &d).unwrap();
        assert_png_ok(&paths[0]);
    }

    #[test]
    fn xy_plot_log_log_with_intervals() {
        let dir = scratch_dir("xy");
        let mk = |name: &str, k: f64| XySeries {
            name: name.into(),
            points: (0..6)
                .map(|i| {
                    let x = 10f64.powi(i - 3);
                    (x, k * x.powf(0.5))
                })
                .collect(),
            y_intervals: Some(
                (0..6)
                    .map(|i| {
                        let y = k * 10f64.powi(i - 3).powf(0.5);
                        // Lower end crosses zero: must be clipped, not fail.
                        (if i == 0 { -1.0 } else { y * 0.7 }, y * 1.4)
                    })
                    .collect(),
            ),
        };
        let series = [mk("loading on", 1.0), mk("loading off", 3.0)];
        let paths = xy_plot(
            &dir.join("work_precision"),
            "Work-precision",
            "run time (s)",
            "error vs. reference",
            &series,
            true,
            true,
        )
        .unwrap();
        let px = assert_png_ok(&paths[0]);
        assert!(count_colour(&px, [31, 119, 180], 10) > 100);
        assert!(count_colour(&px, [214, 39, 40], 10) > 100);
        let svg = std::fs::read_to_string(&paths[1]).unwrap();
        assert!(svg.contains("<svg") && svg.contains("loading off"));
        keep(&paths[0]);
    }

    #[test]
    fn xy_plot_linear_sweep() {
        let dir = scratch_dir("xy-lin");
        let s = XySeries {
            name: "released per AP".into(),
            points: vec![(0.1, 2.0), (0.3, 5.5), (0.5, 9.0), (0.7, 12.2), (0.9, 15.0)],
            y_intervals: Some(vec![
                (1.5, 2.5),
                (4.8, 6.1),
                (8.0, 10.0),
                (11.0, 13.5),
                (14.1, 16.0),
            ]),
        };
        let paths = xy_plot(
            &dir.join("sweep"),
            "Release probability sweep",
            "release probability",
            "vesicles released per action potential",
            &[s],
            false,
            false,
        )
        .unwrap();
        assert_png_ok(&paths[0]);
        keep(&paths[0]);
    }

    #[test]
    fn xy_plot_rejects_bad_input() {
        let dir = scratch_dir("xy-bad");
        let s = XySeries {
            name: "s".into(),
            points: vec![(0.0, 1.0), (1.0, 2.0)],
            y_intervals: None,
        };
        let err = xy_plot(
            &dir.join("p"),
            "",
            "x",
            "y",
            std::slice::from_ref(&s),
            true,
            false,
        )
        .unwrap_err();
        assert!(err.reason().contains("log axis"), "{err}");
        let mut s2 = s.clone();
        s2.y_intervals = Some(vec![(0.0, 1.0)]);
        let err = xy_plot(&dir.join("p"), "", "x", "y", &[s2], false, false).unwrap_err();
        assert!(err.reason().contains("intervals"), "{err}");
        let huge = XySeries {
            name: "huge".into(),
            points: vec![(0.0, -f64::MAX), (1.0, f64::MAX)],
            y_intervals: None,
        };
        let err = xy_plot(&dir.join("p"), "", "x", "y", &[huge], false, false).unwrap_err();
        assert!(err.reason().contains("y axis range"), "{err}");
        let err = xy_plot(&dir.join("p"), "", "x", "y", &[], false, false).unwrap_err();
        assert!(err.reason().contains("no finite point"), "{err}");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(1200.0), "1200");
        assert_eq!(tick_label(1e-4), "1e-4");
        assert_eq!(tick_label(2.5e6), "2.5e6");
        assert_eq!(tick_label(0.0), "0");
    }

    #[test]
    fn legend_avoids_the_data() {
        let rising = vec![(0.0, 0.0), (1.0, 1.0)];
        assert!(matches!(
            legend_corner(&[rising]),
            SeriesLabelPosition::UpperLeft
        ));
        let falling = vec![(0.0, 1.0), (1.0, 0.0)];
        assert!(matches!(
            legend_corner(&[falling]),
            SeriesLabelPosition::UpperRight
        ));
        let top_line = vec![(0.0, 0.9), (1.0, 0.9)];
        assert!(matches!(
            legend_corner(&[top_line]),
            SeriesLabelPosition::LowerRight
        ));
    }

    #[test]
    fn suffix_keeps_dots_in_stem() {
        assert_eq!(
            with_suffix(Path::new("out/p_0.5"), "png"),
            PathBuf::from("out/p_0.5.png")
        );
    }

    #[test]
    fn segments_break_at_nan() {
        let s = segments(
            &[0.0, 1.0, 2.0, 3.0, 4.0],
            &[1.0, f64::NAN, 2.0, 3.0, f64::NAN],
        );
        assert_eq!(s, vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]);
    }
}
