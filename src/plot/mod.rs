//! Drawing results: plain figure descriptions and one renderer for PNG and SVG.
//! This room knows nothing of solvers: studies hand it numbers.

pub mod figure;
pub mod render;

pub use figure::{
    Arrow, Axis, Figure, HeatMap, LegendPosition, LineStyle, Marker, MarkerKind, Panel, Series,
};
pub use render::{render, PlotError, Rendered, PALETTE};
