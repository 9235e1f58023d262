//! Drawing results: plain figure descriptions and one renderer for PNG and SVG.
//! This room knows nothing of solvers: studies hand it numbers.
//!
//! ```
//! use crank_inerter::plot::{render, Axis, Figure, LineStyle, Panel};
//!
//! let points: Vec<(f64, f64)> = (0..50).map(|i| (i as f64 / 10.0, (i as f64 / 10.0).sin())).collect();
//! let panel = Panel::new("sine", Axis::linear("x", 0.0, 5.0), Axis::fit("y", points.iter().map(|p| p.1)))
//!     .line(Some("sin x"), 0, LineStyle::Solid, points);
//! let figure = Figure { title: String::new(), panels: vec![panel], grid: (1, 1), size: (400, 300) };
//! let drawn = render(&figure, "sine".as_ref()).unwrap();
//! assert!(drawn.png.starts_with(b"\x89PNG") && drawn.svg.contains("<svg"));
//! ```

pub mod figure;
pub mod render;

pub use figure::{
    cell_edges, Arrow, Axis, Bar, Figure, HeatMap, LegendPosition, LineStyle, Marker, MarkerKind,
    Panel, Series,
};
pub use render::{render, PlotError, Rendered, PALETTE};
