//! Drawing a [`Figure`] to PNG and SVG with one house style, from the same code for both.
//!
//! Text uses DejaVu Sans registered from the `dejavu` crate's bytes, so no system font or
//! fontconfig is needed. Files are written to a temporary name and renamed: whole or not at all.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::chart::SeriesAnno;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::register_font;
use thiserror::Error;

use super::figure::{Figure, HeatMap, LegendPosition, LineStyle, MarkerKind, Panel};

/// Errors while drawing or writing a figure.
#[derive(Debug, Error)]
pub enum PlotError {
    /// The drawing backend failed.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The file being drawn.
        path: PathBuf,
        /// What the backend said.
        message: String,
    },
    /// The figure description is unusable (e.g. a log axis with a non-positive end).
    #[error("figure {path}: {message}")]
    Invalid {
        /// The file being drawn.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The house palette (Okabe-Ito, safe for colour-blind readers), black first.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
];

/// The font family every figure uses.
const FONT: &str = "sans-serif";
/// Text sizes in pixels: figure title, panel title, axis titles, tick labels, legend.
const SIZES: (u32, u32, u32, u32, u32) = (30, 24, 22, 18, 18);
/// Line width of data series in pixels.
const LINE_WIDTH: u32 = 3;

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are compiled in and valid; a failure here would leave text unavailable and
        // be reported by the first drawing call, so it is not an error of its own.
        let _ = register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
        let _ = register_font(FONT, FontStyle::Italic, dejavu::sans::oblique());
    });
}

/// A figure drawn in both formats, in memory (the study writes the files).
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// The PNG file's bytes.
    pub png: Vec<u8>,
    /// The SVG file's text.
    pub svg: String,
}

/// Draws `figure` as PNG and SVG; `name` (the figure's file stem) is used in messages.
pub fn render(figure: &Figure, name: &Path) -> Result<Rendered, PlotError> {
    register_fonts();
    let png_name = name.with_extension("png");
    let svg_name = name.with_extension("svg");
    validate(figure, &png_name)?;
    let figure = &printable(figure);
    let (w, h) = figure.size;
    let mut rgb = vec![0u8; 3 * w as usize * h as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, figure.size).into_drawing_area();
        draw_figure(figure, root, &png_name)?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, figure.size).into_drawing_area();
        draw_figure(figure, root, &svg_name)?;
    }
    Ok(Rendered {
        png: encode_png(&rgb, figure.size, &png_name)?,
        svg,
    })
}

/// The figure with every text's control characters (which SVG, being XML, cannot hold, and
/// which draw as boxes in a PNG) replaced by spaces.
fn printable(figure: &Figure) -> Figure {
    let clean = |s: &mut String| {
        if s.chars().any(char::is_control) {
            *s = s
                .chars()
                .map(|c| if c.is_control() { ' ' } else { c })
                .collect();
        }
    };
    let mut f = figure.clone();
    clean(&mut f.title);
    for p in &mut f.panels {
        clean(&mut p.title);
        clean(&mut p.x.label);
        clean(&mut p.y.label);
        p.series
            .iter_mut()
            .filter_map(|s| s.label.as_mut())
            .for_each(clean);
        p.bars
            .iter_mut()
            .filter_map(|b| b.label.as_mut())
            .for_each(clean);
        if let Some(h) = p.heat_map.as_mut() {
            clean(&mut h.label);
        }
    }
    f
}

/// PNG bytes of an RGB buffer.
fn encode_png(rgb: &[u8], (w, h): (u32, u32), name: &Path) -> Result<Vec<u8>, PlotError> {
    let err = |e: png::EncodingError| PlotError::Draw {
        path: name.to_owned(),
        message: e.to_string(),
    };
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
        let mut writer = enc.write_header().map_err(err)?;
        writer.write_image_data(rgb).map_err(err)?;
    }
    Ok(bytes)
}

fn validate(figure: &Figure, path: &Path) -> Result<(), PlotError> {
    let invalid = |message: String| PlotError::Invalid {
        path: path.to_owned(),
        message,
    };
    if figure.panels.len() > figure.grid.0 * figure.grid.1 {
        return Err(invalid("more panels than grid cells".into()));
    }
    for p in &figure.panels {
        for a in [&p.x, &p.y] {
            let ok = a.min.is_finite() && a.max.is_finite() && a.min < a.max;
            if !ok || (a.log && a.min <= 0.0) {
                return Err(invalid(format!(
                    "axis `{}` of panel `{}` has an unusable range [{}, {}]",
                    a.label, p.title, a.min, a.max
                )));
            }
        }
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(
    figure: &Figure,
    root: DrawingArea<DB, Shift>,
    path: &Path,
) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let area = if figure.title.is_empty() {
        root.clone()
    } else {
        root.titled(&figure.title, (FONT, SIZES.0).into_font())
            .map_err(|e| err(&e))?
    };
    let cells = area.split_evenly(figure.grid);
    let layouts: Vec<_> = figure
        .panels
        .iter()
        .zip(cells.iter())
        .map(|(panel, cell)| PanelLayout::new(panel, cell))
        .collect();
    let layouts = shared_y_axes(&figure.panels, layouts);
    for (panel, layout) in figure.panels.iter().zip(layouts) {
        draw_panel(panel, layout).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Tick label for an axis value: compact, without trailing zeros.
fn tick(v: f64) -> String {
    if v.abs() < 1e-10 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A panel's chart: data mapped to an internal linear coordinate on both axes.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Data to the chart's internal coordinate: log10 on a log axis, the value on a linear one, so
/// one code path serves the four scale combinations.
#[derive(Clone, Copy)]
struct Scale {
    x_log: bool,
    y_log: bool,
}

impl Scale {
    fn x(self, v: f64) -> f64 {
        if self.x_log {
            v.log10()
        } else {
            v
        }
    }

    fn y(self, v: f64) -> f64 {
        if self.y_log {
            v.log10()
        } else {
            v
        }
    }

    fn point(self, (a, b): (f64, f64)) -> (f64, f64) {
        (self.x(a), self.y(b))
    }

    /// True if the point can be drawn: finite, and positive on a log axis.
    fn shows(self, (a, b): (f64, f64)) -> bool {
        a.is_finite() && b.is_finite() && (!self.x_log || a > 0.0) && (!self.y_log || b > 0.0)
    }
}

/// Where a panel is drawn: its axes' area, the colour bar's beside a heat map, the legend's
/// corner and the y axis (raised where the legend needs headroom above the data).
struct PanelLayout<DB: DrawingBackend> {
    area: DrawingArea<DB, Shift>,
    bar: Option<DrawingArea<DB, Shift>>,
    legend: LegendPosition,
    y: super::figure::Axis,
}

impl<DB: DrawingBackend> PanelLayout<DB> {
    fn new(panel: &Panel, cell: &DrawingArea<DB, Shift>) -> Self {
        let (area, bar) = match panel.heat_map {
            Some(_) => {
                let w = cell.dim_in_pixel().0;
                let (a, b) = cell.split_horizontally(w.saturating_sub(150));
                (a, Some(b))
            }
            None => (cell.clone(), None),
        };
        let (legend, clear) = resolve_legend(panel, area.dim_in_pixel());
        let y = match clear {
            true => panel.y.clone(),
            false => with_legend_headroom(panel, legend, area.dim_in_pixel().1),
        };
        Self {
            area,
            bar,
            legend,
            y,
        }
    }
}

/// Panels drawn on the same axes stay on the same axes: where one is raised for its legend's
/// headroom, every panel whose x and y axes are equal to its own (labels, ranges and scales) is
/// raised as far, so that side-by-side maps stay comparable. `layouts[i]` is `panels[i]`'s.
fn shared_y_axes<DB: DrawingBackend>(
    panels: &[Panel],
    mut layouts: Vec<PanelLayout<DB>>,
) -> Vec<PanelLayout<DB>> {
    let same = |a: &Panel, b: &Panel| a.x == b.x && a.y == b.y;
    let n = panels.len().min(layouts.len());
    for i in 0..n {
        let top = (0..n)
            .filter(|&j| same(&panels[i], &panels[j]))
            .map(|j| layouts[j].y.max)
            .fold(layouts[i].y.max, f64::max);
        layouts[i].y.max = top;
    }
    layouts
}

fn draw_panel<DB: DrawingBackend>(panel: &Panel, layout: PanelLayout<DB>) -> DrawResult<DB> {
    let PanelLayout {
        area,
        bar,
        legend,
        y,
    } = layout;
    let x = &panel.x;
    let y = &y;
    let scale = Scale {
        x_log: x.log,
        y_log: y.log,
    };
    let mut chart = ChartBuilder::on(&area)
        .caption(&panel.title, (FONT, SIZES.1))
        .margin(14)
        .x_label_area_size(64)
        .y_label_area_size(96)
        .build_cartesian_2d(
            scale.x(x.min)..scale.x(x.max),
            scale.y(y.min)..scale.y(y.max),
        )?;
    draw_mesh(&mut chart, x, y)?;
    if let Some(h) = &panel.heat_map {
        draw_heat_map(&mut chart, h, scale)?;
    }
    let bounds = (
        scale.x(x.min),
        scale.x(x.max),
        scale.y(y.min),
        scale.y(y.max),
    );
    let bars_labelled = draw_bars(&mut chart, panel, scale)?;
    let labelled = draw_series(&mut chart, panel, scale, bounds)? || bars_labelled;
    draw_markers(&mut chart, panel, scale)?;
    draw_arrows(&chart, panel, scale)?;
    if labelled {
        draw_legend(&mut chart, legend)?;
    }
    if let (Some(h), Some(bar)) = (&panel.heat_map, bar) {
        draw_colour_bar(h, &bar)?;
    }
    Ok(())
}

/// A tick label: on a log axis the internal coordinate is log10(value), labelled at whole
/// decades only.
fn tick_label(log: bool, v: f64) -> String {
    if !log {
        tick(v)
    } else if (v - v.round()).abs() < 1e-6 {
        let e = v.round() as i32;
        if e.abs() >= 4 {
            format!("1e{e}")
        } else {
            tick(10f64.powi(e))
        }
    } else {
        String::new()
    }
}

/// The grid, the axes' labels and their ticks.
fn draw_mesh<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x: &super::figure::Axis,
    y: &super::figure::Axis,
) -> DrawResult<DB> {
    let xfmt = |v: &f64| tick_label(x.log, *v);
    let yfmt = |v: &f64| tick_label(y.log, *v);
    let count = |a: &super::figure::Axis| {
        if a.log {
            ((a.max.log10() - a.min.log10()).ceil() as usize + 1).max(2)
        } else {
            8
        }
    };
    chart
        .configure_mesh()
        .x_desc(&x.label)
        .y_desc(&y.label)
        .axis_desc_style((FONT, SIZES.2))
        .label_style((FONT, SIZES.3))
        .x_labels(count(x))
        .y_labels(count(y))
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
}

/// The heat map's finite cells as filled rectangles.
fn draw_heat_map<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    h: &HeatMap,
    scale: Scale,
) -> DrawResult<DB> {
    let (lo, hi) = value_range(h);
    for (j, row) in h.values.iter().enumerate() {
        for (i, &v) in row.iter().enumerate() {
            if !v.is_finite() || i + 1 >= h.x_edges.len() || j + 1 >= h.y_edges.len() {
                continue;
            }
            let corners = [
                scale.point((h.x_edges[i], h.y_edges[j])),
                scale.point((h.x_edges[i + 1], h.y_edges[j + 1])),
            ];
            let cell = Rectangle::new(corners, colour_map(v, lo, hi).filled());
            chart.draw_series(std::iter::once(cell))?;
        }
    }
    Ok(())
}

/// Every bar, clipped to the axes, with its legend entry (a filled swatch); true if any bar has
/// a label.
fn draw_bars<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    panel: &Panel,
    scale: Scale,
) -> Result<bool, DrawingAreaErrorKind<DB::ErrorType>> {
    let (x, y) = (&panel.x, &panel.y);
    let clamp = |v: f64, a: &super::figure::Axis| v.clamp(a.min, a.max);
    let mut labelled = false;
    for b in &panel.bars {
        let from = (clamp(b.x.0, x), clamp(b.y.0, y));
        let to = (clamp(b.x.1, x), clamp(b.y.1, y));
        if !(scale.shows(from) && scale.shows(to)) || from.0 == to.0 || from.1 == to.1 {
            continue;
        }
        let fill = colour(b.colour).filled();
        let rect = Rectangle::new([scale.point(from), scale.point(to)], fill);
        let anno = chart.draw_series(std::iter::once(rect))?;
        if let Some(label) = &b.label {
            labelled = true;
            anno.label(label)
                .legend(move |(px, py)| Rectangle::new([(px, py - 8), (px + 30, py + 8)], fill));
        }
    }
    Ok(labelled)
}

/// Every line, clipped to the axes, with its legend entry; true if any line has a label.
fn draw_series<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    panel: &Panel,
    scale: Scale,
    bounds: (f64, f64, f64, f64),
) -> Result<bool, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut labelled = false;
    for s in &panel.series {
        let style = colour(s.colour).stroke_width(LINE_WIDTH);
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|&&p| scale.shows(p))
            .map(|&p| scale.point(p))
            .collect();
        let mut last = None;
        for piece in clip(&pts, bounds) {
            last = Some(draw_line(chart, piece, s.style, style)?);
        }
        let anno = match last {
            Some(a) => a,
            None => chart.draw_series(LineSeries::new(Vec::new(), style))?,
        };
        if let Some(label) = &s.label {
            labelled = true;
            let (dash, gap) = match s.style {
                LineStyle::Solid => (30, 0),
                LineStyle::Dashed => (12, 8),
                LineStyle::Dotted => (3, 6),
            };
            anno.label(label).legend(move |(px, py)| {
                DashedPathElement::new(vec![(px, py), (px + 30, py)], dash, gap, style)
            });
        }
    }
    Ok(labelled)
}

/// One clipped piece of a line in its style; returns the series' annotation handle.
fn draw_line<'c, 'a, DB: DrawingBackend>(
    chart: &'c mut Chart<'a, DB>,
    piece: Vec<(f64, f64)>,
    line: LineStyle,
    style: ShapeStyle,
) -> Result<&'c mut SeriesAnno<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    match line {
        LineStyle::Solid => {
            // The bitmap backend fills thick paths even-odd, so a path that retraces itself (a
            // conservative force loop) would cancel out: draw monotone runs, one series.
            let runs = monotone_runs(&piece);
            if runs.is_empty() {
                return chart.draw_series(LineSeries::new(Vec::new(), style));
            }
            let elements: Vec<PathElement<(f64, f64)>> = runs
                .into_iter()
                .map(|run| PathElement::new(run, style))
                .collect();
            chart.draw_series(elements)
        }
        LineStyle::Dashed => chart.draw_series(DashedLineSeries::new(piece, 12, 8, style)),
        LineStyle::Dotted => chart.draw_series(DashedLineSeries::new(piece, 3, 6, style)),
    }
}

/// The event markers, each kind its own shape.
fn draw_markers<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    panel: &Panel,
    scale: Scale,
) -> DrawResult<DB> {
    for m in &panel.markers {
        let c = colour(m.colour);
        let at = scale.point(m.at);
        if !(at.0.is_finite() && at.1.is_finite()) {
            continue;
        }
        match m.kind {
            MarkerKind::Fold => {
                chart.draw_series(std::iter::once(Circle::new(at, 7, c.filled())))?
            }
            MarkerKind::PeriodDoubling => {
                chart.draw_series(std::iter::once(TriangleMarker::new(at, 9, c.filled())))?
            }
            MarkerKind::NeimarkSacker => {
                chart.draw_series(std::iter::once(Cross::new(at, 8, c.stroke_width(3))))?
            }
            MarkerKind::BranchPoint => {
                chart.draw_series(std::iter::once(Circle::new(at, 8, c.stroke_width(3))))?
            }
            MarkerKind::DeadPoint => chart.draw_series(std::iter::once(
                EmptyElement::at(at) + Rectangle::new([(-7, -7), (7, 7)], c.filled()),
            ))?,
            MarkerKind::Point => {
                chart.draw_series(std::iter::once(Circle::new(at, 3, c.filled())))?
            }
        };
    }
    Ok(())
}

/// The arrows, drawn in pixels so that their heads keep their shape on any scale.
fn draw_arrows<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    panel: &Panel,
    scale: Scale,
) -> DrawResult<DB> {
    for a in &panel.arrows {
        let c = colour(a.colour).stroke_width(LINE_WIDTH);
        let (p, q) = (
            chart.backend_coord(&scale.point(a.from)),
            chart.backend_coord(&scale.point(a.to)),
        );
        let base = chart.plotting_area().get_base_pixel();
        let (p, q) = ((p.0 - base.0, p.1 - base.1), (q.0 - base.0, q.1 - base.1));
        let plot = chart.plotting_area().strip_coord_spec();
        plot.draw(&PathElement::new(vec![p, q], c))?;
        let (dx, dy) = ((q.0 - p.0) as f64, (q.1 - p.1) as f64);
        let len = dx.hypot(dy).max(1.0);
        let (ux, uy) = (dx / len, dy / len);
        let head = |s: f64| {
            (
                q.0 - (14.0 * ux - s * 7.0 * uy).round() as i32,
                q.1 - (14.0 * uy + s * 7.0 * ux).round() as i32,
            )
        };
        plot.draw(&Polygon::new(
            vec![q, head(1.0), head(-1.0)],
            colour(a.colour).filled(),
        ))?;
    }
    Ok(())
}

/// The legend box in its corner.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    legend: LegendPosition,
) -> DrawResult<DB> {
    let pos = match legend {
        LegendPosition::UpperLeft => SeriesLabelPosition::UpperLeft,
        LegendPosition::UpperRight | LegendPosition::Clear => SeriesLabelPosition::UpperRight,
        LegendPosition::LowerLeft => SeriesLabelPosition::LowerLeft,
        LegendPosition::LowerRight => SeriesLabelPosition::LowerRight,
    };
    chart
        .configure_series_labels()
        .position(pos)
        .margin(12)
        .legend_area_size(40)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(150, 150, 150))
        .label_font((FONT, SIZES.4))
        .draw()
}

/// Pixel height of one legend row and of the legend's margins.
const LEGEND_ROW: u32 = 30;

/// The y axis raised so that a legend in an upper corner sits above the data, which the axis was
/// fitted to: no legend hides data.
fn with_legend_headroom(
    panel: &Panel,
    legend: LegendPosition,
    area_height: u32,
) -> super::figure::Axis {
    let rows = (panel.series.iter().filter(|s| s.label.is_some()).count()
        + panel.bars.iter().filter(|b| b.label.is_some()).count()) as u32;
    let upper = matches!(
        legend,
        LegendPosition::UpperLeft | LegendPosition::UpperRight
    );
    let mut y = panel.y.clone();
    if rows == 0 || !upper {
        return y;
    }
    let plot_px = f64::from(area_height.saturating_sub(40 + 64 + 28).max(100));
    let legend_px = f64::from(rows * LEGEND_ROW + 40);
    let f = (legend_px / plot_px).min(0.6);
    if y.log {
        let (lo, hi) = (y.min.log10(), y.max.log10());
        y.max = 10f64.powf(hi + (hi - lo) * f / (1.0 - f));
    } else {
        y.max += (y.max - y.min) * f / (1.0 - f);
    }
    y
}

/// The corner a [`LegendPosition::Clear`] legend goes to (any other position as given): the
/// legend's box is estimated in pixels (rows of [`LEGEND_ROW`], the longest label's width) and
/// tested, in the axes' unit square, against every line segment and marker. True with it if
/// the corner was found clear of data (no headroom needed).
fn resolve_legend(panel: &Panel, (w, h): (u32, u32)) -> (LegendPosition, bool) {
    if panel.legend != LegendPosition::Clear {
        return (panel.legend, false);
    }
    // A heat map fills every corner and bars are not tested: the legend goes upper right,
    // with headroom above the map or the bars.
    if panel.heat_map.is_some() || !panel.bars.is_empty() {
        return (LegendPosition::UpperRight, false);
    }
    let labels: Vec<&String> = panel
        .series
        .iter()
        .filter_map(|s| s.label.as_ref())
        .collect();
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let plot_w = f64::from(w.saturating_sub(96 + 28).max(100));
    let plot_h = f64::from(h.saturating_sub(40 + 64 + 28).max(100));
    // Margin 12, swatch 30 and gap, about 10 px a character at the legend's size, border; and
    // the largest marker's half-size (9 px) with the line width around it.
    let reach = 9.0 + f64::from(LINE_WIDTH);
    let box_w = (12.0 + 46.0 + 10.0 * chars as f64 + 12.0 + reach) / plot_w;
    let box_h = (12.0 + f64::from(LEGEND_ROW) * labels.len() as f64 + 12.0 + reach) / plot_h;
    let unit = |a: &super::figure::Axis, v: f64| {
        if a.log {
            (v.log10() - a.min.log10()) / (a.max.log10() - a.min.log10())
        } else {
            (v - a.min) / (a.max - a.min)
        }
    };
    let to_unit = |p: (f64, f64)| (unit(&panel.x, p.0), unit(&panel.y, p.1));
    let corners = [
        (
            LegendPosition::UpperRight,
            (1.0 - box_w, 1.0),
            (1.0 - box_h, 1.0),
        ),
        (LegendPosition::UpperLeft, (0.0, box_w), (1.0 - box_h, 1.0)),
        (LegendPosition::LowerLeft, (0.0, box_w), (0.0, box_h)),
        (LegendPosition::LowerRight, (1.0 - box_w, 1.0), (0.0, box_h)),
    ];
    let covers = |(bx, by): ((f64, f64), (f64, f64))| {
        let inside = |(u, v): (f64, f64)| u >= bx.0 && u <= bx.1 && v >= by.0 && v <= by.1;
        let line_hits = panel.series.iter().any(|s| {
            // The points drawn (finite, positive on a log axis), joined as they are drawn.
            let shows = |p: &(f64, f64)| {
                p.0.is_finite()
                    && p.1.is_finite()
                    && (!panel.x.log || p.0 > 0.0)
                    && (!panel.y.log || p.1 > 0.0)
            };
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| shows(p))
                .map(|&p| to_unit(p))
                .collect();
            pts.windows(2).any(|seg| {
                let (p, q) = (seg[0], seg[1]);
                // Sampled finely enough for a box a few hundredths of the axes wide.
                let n = ((q.0 - p.0).hypot(q.1 - p.1) / 0.005)
                    .ceil()
                    .clamp(1.0, 400.0) as usize;
                (0..=n).any(|i| {
                    let t = i as f64 / n as f64;
                    inside((p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)))
                })
            }) || pts.iter().any(|&p| inside(p))
        });
        line_hits || panel.markers.iter().any(|m| inside(to_unit(m.at)))
    };
    corners
        .into_iter()
        .find(|&(_, bx, by)| !covers((bx, by)))
        .map_or((LegendPosition::UpperRight, false), |(pos, _, _)| {
            (pos, true)
        })
}

/// Clips a polyline to the box (x0, x1, y0, y1): the visible pieces, cut where they leave it.
fn clip(pts: &[(f64, f64)], b: (f64, f64, f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: (f64, f64)| p.0 >= b.0 && p.0 <= b.1 && p.1 >= b.2 && p.1 <= b.3;
    // Liang-Barsky: the part of segment p-q inside the box, if any.
    let segment = |p: (f64, f64), q: (f64, f64)| -> Option<((f64, f64), (f64, f64))> {
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (pk, qk) in [
            (-dx, p.0 - b.0),
            (dx, b.1 - p.0),
            (-dy, p.1 - b.2),
            (dy, b.3 - p.1),
        ] {
            if pk == 0.0 {
                if qk < 0.0 {
                    return None;
                }
            } else {
                let t = qk / pk;
                if pk < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        (t0 <= t1).then_some({
            (
                (p.0 + t0 * dx, p.1 + t0 * dy),
                (p.0 + t1 * dx, p.1 + t1 * dy),
            )
        })
    };
    if pts.len() == 1 {
        return if inside(pts[0]) {
            vec![pts.to_vec()]
        } else {
            Vec::new()
        };
    }
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for w in pts.windows(2) {
        match segment(w[0], w[1]) {
            Some((a, c)) => {
                if cur.is_empty() {
                    cur.push(a);
                }
                cur.push(c);
                if !inside(w[1]) {
                    out.push(std::mem::take(&mut cur));
                }
            }
            None => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Splits a polyline where its x direction reverses; consecutive runs share their end point.
fn monotone_runs(pts: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut dir = 0.0f64;
    for &p in pts {
        if let Some(&q) = run.last() {
            let d = (p.0 - q.0).signum();
            if d != 0.0 && dir != 0.0 && d != dir {
                runs.push(std::mem::replace(&mut run, vec![q]));
            }
            if d != 0.0 {
                dir = d;
            }
        }
        run.push(p);
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

fn value_range(h: &HeatMap) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in h.values.iter().flatten().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi <= lo {
        hi = lo + 1.0;
    }
    (lo, hi)
}

fn draw_colour_bar<DB: DrawingBackend>(
    h: &HeatMap,
    area: &DrawingArea<DB, Shift>,
) -> DrawResult<DB> {
    let (lo, hi) = value_range(h);
    let mut chart = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(78)
        .margin_right(10)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc(&h.label)
        .axis_desc_style((FONT, SIZES.3))
        .label_style((FONT, SIZES.3))
        .y_labels(6)
        .y_label_formatter(&|v| tick(*v))
        .draw()?;
    let n = 100;
    for k in 0..n {
        let (a, b) = (
            lo + (hi - lo) * k as f64 / n as f64,
            lo + (hi - lo) * (k + 1) as f64 / n as f64,
        );
        chart.draw_series(std::iter::once(Rectangle::new(
            [(0.0, a), (1.0, b)],
            colour_map(a + 0.5 * (b - a), lo, hi).filled(),
        )))?;
    }
    Ok(())
}

/// The house colour map: a diverging blue-white-red map centred on zero for signed data,
/// viridis otherwise.
fn colour_map(v: f64, lo: f64, hi: f64) -> RGBColor {
    if lo < 0.0 && hi > 0.0 {
        let m = lo.abs().max(hi);
        let t = (v / m).clamp(-1.0, 1.0);
        let (end, w) = if t < 0.0 {
            ((33.0, 102.0, 172.0), -t)
        } else {
            ((178.0, 24.0, 43.0), t)
        };
        let mix = |e: f64| (247.0 + w * (e - 247.0)).round() as u8;
        RGBColor(mix(end.0), mix(end.1), mix(end.2))
    } else {
        viridis((v - lo) / (hi - lo))
    }
}

/// The viridis colour map at t in [0, 1] (piecewise-linear through eight anchors).
fn viridis(t: f64) -> RGBColor {
    const ANCHORS: [(u8, u8, u8); 8] = [
        (68, 1, 84),
        (70, 50, 126),
        (54, 92, 141),
        (39, 127, 142),
        (31, 161, 135),
        (74, 193, 109),
        (160, 218, 57),
        (253, 231, 37),
    ];
    let t = t.clamp(0.0, 1.0) * (ANCHORS.len() - 1) as f64;
    let i = (t.floor() as usize).min(ANCHORS.len() - 2);
    let f = t - i as f64;
    let mix = |a: u8, b: u8| (f64::from(a) + f * (f64::from(b) - f64::from(a))).round() as u8;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel_with(lines: Vec<Vec<(f64, f64)>>) -> Panel {
        let mut p = Panel::new(
            "t",
            crate::plot::Axis::linear("x", 0.0, 1.0),
            crate::plot::Axis::linear("y", 0.0, 1.0),
        );
        p.legend = LegendPosition::Clear;
        for (i, l) in lines.into_iter().enumerate() {
            p.add_line(Some("a label"), i, LineStyle::Solid, l);
        }
        p
    }

    #[test]
    fn a_clear_legend_goes_to_the_first_corner_no_line_crosses() {
        // A rising diagonal crosses the lower-left and upper-right corners only.
        let p = panel_with(vec![vec![(0.0, 0.0), (1.0, 1.0)]]);
        assert_eq!(
            resolve_legend(&p, (900, 700)),
            (LegendPosition::UpperLeft, true)
        );
        // A segment passing through the upper-left box between two far points is seen too.
        let p = panel_with(vec![
            vec![(0.0, 0.0), (1.0, 1.0)],
            vec![(-0.5, 0.9), (0.5, 0.9)],
        ]);
        assert_eq!(
            resolve_legend(&p, (900, 700)),
            (LegendPosition::LowerRight, true)
        );
    }

    #[test]
    fn a_heat_maps_legend_sits_above_the_map_and_its_twin_panel_is_raised_as_far() {
        let map = HeatMap {
            x_edges: vec![0.0, 0.5, 1.0],
            y_edges: vec![0.0, 0.5, 1.0],
            values: vec![vec![1.0, 2.0], vec![3.0, 4.0]],
            label: "v".into(),
        };
        let mut a = panel_with(vec![vec![(0.0, 0.5), (1.0, 0.5)]]);
        a.heat_map = Some(map.clone());
        // The twin shows another map on the same axes, without a legend of its own.
        let mut b = panel_with(vec![]);
        b.heat_map = Some(map);
        let mut buffer = vec![0u8; 3 * 1800 * 700];
        let root = BitMapBackend::with_buffer(&mut buffer, (1800, 700)).into_drawing_area();
        let cells = root.split_evenly((1, 2));
        let layouts = vec![
            PanelLayout::new(&a, &cells[0]),
            PanelLayout::new(&b, &cells[1]),
        ];
        assert_eq!(layouts[1].y.max, 1.0, "no legend, no headroom of its own");
        let layouts = shared_y_axes(&[a.clone(), b.clone()], layouts);
        assert!(layouts[0].y.max > 1.0, "the legend is above the map");
        assert_eq!(layouts[0].y.max, layouts[1].y.max);
        // A panel on other axes keeps its own: another y range, or the same y over another x.
        let mut c = b.clone();
        b.y = crate::plot::Axis::linear("y", 0.0, 2.0);
        c.x = crate::plot::Axis::linear("x", 0.0, 3.0);
        let layouts = vec![
            PanelLayout::new(&a, &cells[0]),
            PanelLayout::new(&b, &cells[1]),
            PanelLayout::new(&c, &cells[1]),
        ];
        let layouts = shared_y_axes(&[a, b, c], layouts);
        assert_eq!(layouts[1].y.max, 2.0);
        assert_eq!(layouts[2].y.max, 1.0);
    }

    #[test]
    fn a_clear_legend_with_every_corner_taken_sits_above_the_data() {
        let p = panel_with(vec![
            vec![(0.0, 0.0), (1.0, 1.0)],
            vec![(0.0, 1.0), (1.0, 0.0)],
        ]);
        let (pos, clear) = resolve_legend(&p, (900, 700));
        assert_eq!((pos, clear), (LegendPosition::UpperRight, false));
        assert!(with_legend_headroom(&p, pos, 700).max > 1.0);
        // A given corner is kept as given.
        let mut q = p.clone();
        q.legend = LegendPosition::LowerLeft;
        assert_eq!(
            resolve_legend(&q, (900, 700)),
            (LegendPosition::LowerLeft, false)
        );
    }

    #[test]
    fn cell_edges_bound_every_centre_half_a_spacing_either_side() {
        use crate::plot::cell_edges;
        assert_eq!(cell_edges(&[1.0, 2.0, 3.0]), vec![0.5, 1.5, 2.5, 3.5]);
        assert_eq!(cell_edges(&[2.0]), vec![1.9, 2.1]);
        assert_eq!(cell_edges(&[0.0]), vec![-0.5, 0.5]);
        assert!(cell_edges(&[]).is_empty());
    }

    #[test]
    fn tick_labels_are_compact() {
        assert_eq!(tick(0.1), "0.1");
        assert_eq!(tick(10.0), "10");
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(1e-6), "1e-6");
    }

    #[test]
    fn control_characters_in_any_text_never_reach_the_svg() {
        let nasty = "a\u{1}b\u{1b}[31mc\td\ne";
        let ax = || crate::plot::Axis::linear(nasty, 0.0, 1.0);
        let mut p = Panel::new(nasty, ax(), ax());
        p.add_line(
            Some(nasty),
            1,
            LineStyle::Solid,
            vec![(0.0, 0.0), (1.0, 1.0)],
        );
        let fig = Figure {
            title: nasty.into(),
            panels: vec![p],
            grid: (1, 1),
            size: (400, 300),
        };
        let r = render(&fig, Path::new("t")).unwrap();
        // XML 1.0 allows no control character but tab, newline and carriage return, which
        // plotters itself writes between elements.
        let bad: Vec<char> = r
            .svg
            .chars()
            .filter(|c| c.is_control() && !matches!(c, '\t' | '\n' | '\r'))
            .collect();
        assert!(bad.is_empty(), "{bad:?}");
        assert!(r.svg.contains("a b [31mc d e"), "the text is kept, spaced");
    }
}
