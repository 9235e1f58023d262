//! Plain descriptions of figures: panels, axes, series, markers, arrows and heat maps.
//!
//! Studies build these from their results; [`super::render()`] draws them. Nothing here knows how
//! the numbers were computed.

use serde::{Deserialize, Serialize};

/// How a line is stroked: solid for stable responses, dashed for unstable ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LineStyle {
    /// A solid line (stable responses, measured or prescribed data).
    Solid,
    /// A dashed line (unstable responses).
    Dashed,
    /// A dotted line (references, asymptotes).
    Dotted,
}

/// The marker drawn for an event, one per bifurcation kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MarkerKind {
    /// Saddle-node fold (a multiplier through +1): filled circle.
    Fold,
    /// Period doubling (a multiplier through -1): filled triangle.
    PeriodDoubling,
    /// Neimark-Sacker (a complex pair leaving the unit circle): cross.
    NeimarkSacker,
    /// Simple branch point: hollow circle.
    BranchPoint,
    /// The response reached the dead-point margin: filled square.
    DeadPoint,
    /// A plain data point: small dot.
    Point,
}

/// One line on a panel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Legend text; `None` keeps the series out of the legend.
    pub label: Option<String>,
    /// Index into the house palette.
    pub colour: usize,
    /// Stroke.
    pub style: LineStyle,
    /// The points, in data coordinates.
    pub points: Vec<(f64, f64)>,
}

/// One event marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Position in data coordinates.
    pub at: (f64, f64),
    /// Which marker.
    pub kind: MarkerKind,
    /// Index into the house palette.
    pub colour: usize,
}

/// An arrow in data coordinates (sweep directions, jumps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arrow {
    /// Tail.
    pub from: (f64, f64),
    /// Head.
    pub to: (f64, f64),
    /// Index into the house palette.
    pub colour: usize,
}

/// One axis: its label (with units) and range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// Axis title, with units in brackets where there are any.
    pub label: String,
    /// Lower end of the axis.
    pub min: f64,
    /// Upper end of the axis.
    pub max: f64,
    /// Logarithmic scale (both ends must then be positive).
    pub log: bool,
}

impl Axis {
    /// A linear axis.
    pub fn linear(label: impl Into<String>, min: f64, max: f64) -> Self {
        Self {
            label: label.into(),
            min,
            max,
            log: false,
        }
    }

    /// A logarithmic axis.
    pub fn log(label: impl Into<String>, min: f64, max: f64) -> Self {
        Self {
            label: label.into(),
            min,
            max,
            log: true,
        }
    }

    /// A linear axis fitted to the data with 5 % padding.
    pub fn fit(label: impl Into<String>, values: impl IntoIterator<Item = f64>) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.into_iter().filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
        Self::linear(label, lo - pad, hi + pad)
    }
}

/// Where a panel's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LegendPosition {
    /// Upper left corner.
    UpperLeft,
    /// Upper right corner.
    UpperRight,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
    /// The first corner (upper right, upper left, lower left, lower right) where the legend's
    /// box covers no line and no marker; upper right, above the data, when every corner is
    /// taken.
    Clear,
}

/// The edges of equally spaced cells centred at `centres`: the heat map's `x_edges` or
/// `y_edges` for a grid known by its cell centres. A single cell spans 5 % of its centre either
/// side (0.5 at zero); no centres, no edges.
pub fn cell_edges(centres: &[f64]) -> Vec<f64> {
    let h = match centres {
        [] => return Vec::new(),
        [c] if *c == 0.0 => 0.5,
        [c] => 0.05 * c.abs(),
        [a, b, ..] => 0.5 * (b - a),
    };
    let mut e: Vec<f64> = centres.iter().map(|v| v - h).collect();
    e.push(centres[centres.len() - 1] + h);
    e
}

/// A filled rectangle in data coordinates (a bar or one layer of a stacked bar).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bar {
    /// Legend text; `None` keeps the bar out of the legend (label one bar of each colour).
    pub label: Option<String>,
    /// Index into the house palette.
    pub colour: usize,
    /// Its extent along x (from, to).
    pub x: (f64, f64),
    /// Its extent along y (from, to).
    pub y: (f64, f64),
}

/// A gridded field drawn as colours, with a colour bar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeatMap {
    /// Cell edges along x (n + 1 values).
    pub x_edges: Vec<f64>,
    /// Cell edges along y (m + 1 values).
    pub y_edges: Vec<f64>,
    /// Values, `values[j][i]` for the cell (x_i, y_j); non-finite cells are left blank.
    pub values: Vec<Vec<f64>>,
    /// Colour-bar title with units.
    pub label: String,
}

/// One panel (a set of axes) of a figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Panel {
    /// Panel title, e.g. "(a) force against time".
    pub title: String,
    /// The x axis.
    pub x: Axis,
    /// The y axis.
    pub y: Axis,
    /// Lines, drawn in order.
    pub series: Vec<Series>,
    /// Filled bars, drawn under the lines.
    #[serde(default)]
    pub bars: Vec<Bar>,
    /// Event markers.
    pub markers: Vec<Marker>,
    /// Arrows.
    pub arrows: Vec<Arrow>,
    /// An optional heat map drawn under the lines.
    pub heat_map: Option<HeatMap>,
    /// Legend position.
    pub legend: LegendPosition,
}

impl Panel {
    /// An empty panel with the given title and axes, legend upper right.
    pub fn new(title: impl Into<String>, x: Axis, y: Axis) -> Self {
        Self {
            title: title.into(),
            x,
            y,
            series: Vec::new(),
            bars: Vec::new(),
            markers: Vec::new(),
            arrows: Vec::new(),
            heat_map: None,
            legend: LegendPosition::UpperRight,
        }
    }

    /// Adds a line and returns the panel.
    pub fn line(
        mut self,
        label: Option<&str>,
        colour: usize,
        style: LineStyle,
        points: Vec<(f64, f64)>,
    ) -> Self {
        self.add_line(label, colour, style, points);
        self
    }

    /// Adds a line.
    pub fn add_line(
        &mut self,
        label: Option<&str>,
        colour: usize,
        style: LineStyle,
        points: Vec<(f64, f64)>,
    ) {
        self.series.push(Series {
            label: label.map(str::to_owned),
            colour,
            style,
            points,
        });
    }
}

/// A whole figure: panels laid out in a grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// Figure title drawn above the panels (empty for none).
    pub title: String,
    /// The panels, row by row.
    pub panels: Vec<Panel>,
    /// Grid layout (rows, columns).
    pub grid: (usize, usize),
    /// Size in pixels (width, height), the same for PNG and SVG.
    pub size: (u32, u32),
}
