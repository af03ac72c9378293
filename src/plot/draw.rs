//! Drawing the figures of `hybridc plot` with plotters, the same code onto a PNG file and an
//! SVG string (the report inlines the SVG).
//!
//! Input: a [`Figure`]: a raster of coloured cells (a value heatmap or a policy map) with its
//! colour bar or legend and an optional trajectory over it, or line charts (a one-variable
//! value, learning curves, a trajectory over time). Output: a PNG file or SVG text. Invariants:
//! text is drawn with the DejaVu Sans font committed under `assets/fonts` (registered once,
//! through plotters' `ab_glyph` feature: no system font library is needed); cell `k` of a
//! raster is column `k % xs.len()`, row `k / xs.len()` from the lowest `y` up, drawn centred on
//! its coordinates.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::sync::Once;

/// DejaVu Sans (Debian's fonts-dejavu-core; its licence, in `assets/fonts/DejaVuSans.LICENSE`,
/// permits redistribution), the font of every text of a figure.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The font family the figures name (the SVG text elements name it too).
const FAMILY: &str = "sans-serif";

/// Width and height of every figure, in pixels.
pub const SIZE: (u32, u32) = (960, 720);

/// Width of the side panel (colour bar or legend), in pixels.
const SIDE: u32 = 240;

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The committed font is a valid TrueType file; were it not, text would be missing
        // from the figures rather than the command failing.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// A colour, `(r, g, b)`.
pub type Rgb = (u8, u8, u8);

/// One entry of a legend: its colour and its name.
#[derive(Clone, Debug)]
pub struct Entry {
    /// The swatch's colour.
    pub colour: Rgb,
    /// What it means.
    pub name: String,
}

/// What stands beside a raster.
#[derive(Clone, Debug)]
pub enum Side {
    /// A continuous colour bar from `lo` to `hi` (colours from [`super::colours::value`]),
    /// labelled `label`, with entries below it for the cells it does not cover.
    ColourBar {
        lo: f64,
        hi: f64,
        label: String,
        extra: Vec<Entry>,
    },
    /// A categorical legend.
    Legend(Vec<Entry>),
}

/// Coloured cells over two axes.
#[derive(Clone, Debug)]
pub struct Raster {
    /// The title.
    pub title: String,
    /// The horizontal axis's name and coordinates.
    pub x_name: String,
    pub xs: Vec<f64>,
    /// The vertical axis's name and coordinates.
    pub y_name: String,
    pub ys: Vec<f64>,
    /// Names of the rows in place of numbers (the modes of a one-variable model's policy).
    pub y_labels: Option<Vec<String>>,
    /// Whether each axis holds integers only (ticks between them are not labelled).
    pub integer: (bool, bool),
    /// One colour per cell.
    pub cells: Vec<Rgb>,
    /// A text per cell, written on it where cells are large enough (a small grid's values).
    pub labels: Option<Vec<String>>,
    /// The side panel.
    pub side: Side,
    /// A path drawn over the cells (a trajectory), in pieces.
    pub path: Vec<Vec<(f64, f64)>>,
}

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Line {
    /// Its name in the legend.
    pub name: String,
    /// Its colour.
    pub colour: Rgb,
    /// Its points, in pieces (a gap between pieces where there is no finite value).
    pub pieces: Vec<Vec<(f64, f64)>>,
}

/// A shaded band between two curves over the same horizontal points (the spread of runs
/// around their mean), drawn translucent under the lines.
#[derive(Clone, Debug)]
pub struct Band {
    /// Its colour (that of its line).
    pub colour: Rgb,
    /// `(x, low, high)` at each point, in increasing `x`.
    pub points: Vec<(f64, f64, f64)>,
}

impl Band {
    /// The band's outline: along the low side, then back along the high side.
    fn outline(&self) -> Vec<(f64, f64)> {
        let low = self.points.iter().map(|p| (p.0, p.1));
        let high = self.points.iter().rev().map(|p| (p.0, p.2));
        low.chain(high).collect()
    }
}

/// Lines over two numeric axes.
#[derive(Clone, Debug)]
pub struct Chart {
    /// The title.
    pub title: String,
    /// The horizontal axis's name.
    pub x_name: String,
    /// Whether the horizontal axis counts (episodes: no ticks between integers).
    pub x_integer: bool,
    /// The vertical axis's name.
    pub y_name: String,
    /// Whether the vertical axis is logarithmic (every value positive).
    pub log_y: bool,
    /// The lines.
    pub lines: Vec<Line>,
    /// Bands drawn under the lines (not in the legend).
    pub bands: Vec<Band>,
    /// Points marked on the horizontal axis with a colour and a legend entry (the cells of a
    /// one-variable value whose value is infinite).
    pub marks: Vec<(f64, Entry)>,
}

/// A figure.
#[derive(Clone, Debug)]
pub enum Figure {
    /// Coloured cells (a heatmap or a policy map).
    Raster(Raster),
    /// Lines.
    Chart(Chart),
}

/// Writes the figure as a PNG file.
pub fn png(figure: &Figure, path: &std::path::Path) -> Result<(), String> {
    register_font();
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    draw(figure, &root)?;
    root.present().map_err(|e| e.to_string())
}

/// The figure as SVG text.
pub fn svg(figure: &Figure) -> Result<String, String> {
    register_font();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
        draw(figure, &root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    // Rectangles with crisp edges: a browser anti-aliases the seams between neighbouring
    // cells into faint lines otherwise.
    let crisp = "<style>rect{shape-rendering:crispEdges}</style>";
    Ok(match text.find('>') {
        Some(end) if text.starts_with("<svg") => {
            format!("{}{crisp}{}", &text[..=end], &text[end + 1..])
        }
        _ => text,
    })
}

fn draw<DB: DrawingBackend>(figure: &Figure, root: &DrawingArea<DB, Shift>) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    match figure {
        Figure::Raster(r) => raster(r, root).map_err(|e| e.to_string()),
        Figure::Chart(c) => chart(c, root).map_err(|e| e.to_string()),
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// The extent of cells centred on `values` (evenly spaced): each cell one spacing wide.
fn extent(values: &[f64]) -> (f64, f64, f64) {
    let step = if values.len() > 1 {
        (values[values.len() - 1] - values[0]) / (values.len() - 1) as f64
    } else {
        1.0
    };
    let step = if step > 0.0 { step } else { 1.0 };
    (
        values[0] - step / 2.0,
        values[values.len() - 1] + step / 2.0,
        step,
    )
}

/// A tick label: short decimals for numbers of any size.
fn tick(v: f64) -> String {
    // The ticks plotters computes carry rounding noise (`-5.55e-17` for 0).
    if v.abs() < 1e-12 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.2e}")
    }
}

fn raster<DB: DrawingBackend>(r: &Raster, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
    let (main, side) = root.split_horizontally(SIZE.0 - SIDE);
    let (x0, x1, dx) = extent(&r.xs);
    let (y0, y1, dy) = extent(&r.ys);
    let y_label_area = if r.y_labels.is_some() { 110 } else { 80 };
    let mut chart = ChartBuilder::on(&main)
        .caption(&r.title, (FAMILY, 22))
        .margin(16)
        .x_label_area_size(60)
        .y_label_area_size(y_label_area)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let labels = r.y_labels.clone();
    let ys = r.ys.clone();
    let y_int = r.integer.1;
    let y_fmt = move |v: &f64| match &labels {
        Some(l) => ys
            .iter()
            .position(|y| (y - v).abs() < 1e-9)
            .map(|k| l[k].clone())
            .unwrap_or_default(),
        None => integer_tick(*v, y_int),
    };
    let x_int = r.integer.0;
    let x_fmt = move |v: &f64| integer_tick(*v, x_int);
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh()
        .x_desc(&r.x_name)
        .y_desc(&r.y_name)
        .axis_desc_style((FAMILY, 18))
        .label_style((FAMILY, 15))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt);
    if r.y_labels.is_some() {
        mesh.y_labels(r.ys.len());
    }
    mesh.draw()?;
    chart.draw_series(runs(r).into_iter().map(|(j, i0, i1, c)| {
        let (y, xa, xb) = (r.ys[j], r.xs[i0], r.xs[i1]);
        Rectangle::new(
            [(xa - dx / 2.0, y - dy / 2.0), (xb + dx / 2.0, y + dy / 2.0)],
            rgb(c).filled(),
        )
    }))?;
    if let Some(labels) = &r.labels {
        cell_labels(&mut chart, r, labels, dx, dy)?;
    }
    for piece in &r.path {
        chart.draw_series(LineSeries::new(
            piece.iter().copied(),
            WHITE.stroke_width(5),
        ))?;
        chart.draw_series(LineSeries::new(
            piece.iter().copied(),
            BLACK.stroke_width(2),
        ))?;
    }
    if let Some(start) = r.path.first().and_then(|p| p.first()) {
        chart.draw_series(std::iter::once(Circle::new(*start, 6, BLACK.filled())))?;
    }
    match &r.side {
        Side::ColourBar {
            lo,
            hi,
            label,
            extra,
        } => colour_bar(&side, *lo, *hi, label, extra),
        Side::Legend(entries) => legend(&side, entries, 60),
    }
}

/// The raster's cells as runs of one colour along each row, `(row, first column, last column,
/// colour)`: one rectangle per run keeps an SVG of a large grid small.
fn runs(r: &Raster) -> Vec<(usize, usize, usize, Rgb)> {
    let w = r.xs.len();
    let mut out = Vec::new();
    for (j, row) in r.cells.chunks(w).enumerate() {
        let mut start = 0;
        for i in 1..=row.len() {
            if i == row.len() || row[i] != row[start] {
                out.push((j, start, i - 1, row[start]));
                start = i;
            }
        }
    }
    out
}

/// A tick label, or none between the integers of an integer axis.
fn integer_tick(v: f64, integer: bool) -> String {
    if !integer {
        tick(v)
    } else if (v - v.round()).abs() > 1e-9 {
        String::new()
    } else {
        format!("{}", v.round() as i64)
    }
}

/// Writes each cell's text on it, in black or white after the cell's lightness, where the
/// cells are wide and tall enough for it.
fn cell_labels<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    r: &Raster,
    labels: &[String],
    dx: f64,
    dy: f64,
) -> DrawResult<DB> {
    let w = r.xs.len();
    let (px0, py0) = chart.backend_coord(&(0.0, 0.0));
    let (px1, py1) = chart.backend_coord(&(dx, dy));
    let (cell_w, cell_h) = ((px1 - px0).abs(), (py1 - py0).abs());
    let widest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as i32;
    if cell_h < 22 || cell_w < widest * 9 + 8 {
        return Ok(());
    }
    let centre = Pos::new(HPos::Center, VPos::Center);
    chart.draw_series(labels.iter().enumerate().map(|(k, l)| {
        let (x, y) = (r.xs[k % w], r.ys[k / w]);
        let c = r.cells[k];
        let light = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64 > 140.0;
        let colour: &'static RGBColor = if light { &BLACK } else { &WHITE };
        let style = TextStyle::from((FAMILY, 15).into_font())
            .color(colour)
            .pos(centre);
        Text::new(l.clone(), (x, y), style)
    }))?;
    Ok(())
}

/// A vertical colour bar with its ticks, then `extra` legend entries below it.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lo: f64,
    hi: f64,
    label: &str,
    extra: &[Entry],
) -> DrawResult<DB> {
    let (top, bottom) = area.split_vertically(SIZE.1 - 200);
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let mut bar = ChartBuilder::on(&top)
        .margin_top(60)
        .margin_bottom(16)
        .margin_right(16)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .axis_desc_style((FAMILY, 18))
        .label_style((FAMILY, 15))
        .y_label_formatter(&|v| tick(*v))
        .draw()?;
    let steps = 200;
    bar.draw_series((0..steps).map(|i| {
        let a = lo + (hi - lo) * i as f64 / steps as f64;
        let b = lo + (hi - lo) * (i + 1) as f64 / steps as f64;
        let c = super::colours::value((i as f64 + 0.5) / steps as f64);
        Rectangle::new([(0.0, a), (1.0, b)], rgb(c).filled())
    }))?;
    legend(&bottom, extra, 10)
}

/// Swatches and names, one per line, from `top` pixels down; the entries that do not fit are
/// counted in a last line.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    top: i32,
) -> DrawResult<DB> {
    let line = 26;
    let room = ((area.dim_in_pixel().1 as i32 - top - 10) / line).max(1) as usize;
    let shown = if entries.len() > room {
        room - 1
    } else {
        entries.len()
    };
    let style = TextStyle::from((FAMILY, 15).into_font()).color(&BLACK);
    for (k, e) in entries.iter().take(shown).enumerate() {
        let y = top + k as i32 * line;
        area.draw(&Rectangle::new(
            [(12, y), (32, y + 18)],
            rgb(e.colour).filled(),
        ))?;
        area.draw(&Rectangle::new(
            [(12, y), (32, y + 18)],
            BLACK.stroke_width(1),
        ))?;
        area.draw(&Text::new(fit(&e.name), (40, y + 2), style.clone()))?;
    }
    if shown < entries.len() {
        let y = top + shown as i32 * line;
        let more = format!("... and {} more", entries.len() - shown);
        area.draw(&Text::new(more, (12, y + 2), style))?;
    }
    Ok(())
}

/// Most characters of a legend entry that fit beside its swatch.
const LEGEND_CHARS: usize = 24;

/// A legend entry's name, cut to [`LEGEND_CHARS`] with an ellipsis.
fn fit(name: &str) -> String {
    if name.chars().count() <= LEGEND_CHARS {
        name.to_string()
    } else {
        let cut: String = name.chars().take(LEGEND_CHARS - 1).collect();
        format!("{cut}…")
    }
}

/// The range of the lines' finite values, widened when it is one point.
fn y_range(c: &Chart) -> (f64, f64) {
    let values = c
        .lines
        .iter()
        .flat_map(|l| l.pieces.iter().flatten().map(|p| p.1))
        .chain(
            c.bands
                .iter()
                .flat_map(|b| b.points.iter().flat_map(|p| [p.1, p.2])),
        );
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if c.log_y {
        return (lo / 1.5, hi * 1.5);
    }
    let pad = if hi > lo { (hi - lo) * 0.05 } else { 0.5 };
    (lo - pad, hi + pad)
}

fn x_range(c: &Chart) -> (f64, f64) {
    let xs = c
        .lines
        .iter()
        .flat_map(|l| l.pieces.iter().flatten().map(|p| p.0))
        .chain(c.marks.iter().map(|m| m.0));
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    }
}

fn chart<DB: DrawingBackend>(c: &Chart, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>
where
    DB::ErrorType: 'static,
{
    let (main, side) = root.split_horizontally(SIZE.0 - SIDE);
    let x_fmt = |v: &f64| integer_tick(*v, c.x_integer);
    let (x0, x1) = x_range(c);
    let (y0, y1) = y_range(c);
    let mut builder = ChartBuilder::on(&main);
    builder
        .caption(&c.title, (FAMILY, 22))
        .margin(16)
        .x_label_area_size(60)
        .y_label_area_size(90);
    if c.log_y {
        let mut chart = builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(&c.x_name)
            .y_desc(&c.y_name)
            .axis_desc_style((FAMILY, 18))
            .label_style((FAMILY, 15))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&|v| tick(*v))
            .draw()?;
        for b in &c.bands {
            chart.draw_series(std::iter::once(Polygon::new(
                b.outline(),
                rgb(b.colour).mix(0.25).filled(),
            )))?;
        }
        for l in &c.lines {
            for p in &l.pieces {
                chart.draw_series(LineSeries::new(
                    p.iter().copied(),
                    rgb(l.colour).stroke_width(2),
                ))?;
            }
        }
    } else {
        let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&c.x_name)
            .y_desc(&c.y_name)
            .axis_desc_style((FAMILY, 18))
            .label_style((FAMILY, 15))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&|v| tick(*v))
            .draw()?;
        for b in &c.bands {
            chart.draw_series(std::iter::once(Polygon::new(
                b.outline(),
                rgb(b.colour).mix(0.25).filled(),
            )))?;
        }
        for l in &c.lines {
            for p in &l.pieces {
                chart.draw_series(LineSeries::new(
                    p.iter().copied(),
                    rgb(l.colour).stroke_width(2),
                ))?;
            }
        }
        let h = (y1 - y0) * 0.03;
        let w = (x1 - x0) / 400.0;
        chart.draw_series(c.marks.iter().map(|(x, e)| {
            Rectangle::new([(x - w, y0), (x + w, y0 + h)], rgb(e.colour).filled())
        }))?;
    }
    let mut entries: Vec<Entry> = c
        .lines
        .iter()
        .map(|l| Entry {
            colour: l.colour,
            name: l.name.clone(),
        })
        .collect();
    for (_, e) in &c.marks {
        if !entries.iter().any(|x| x.name == e.name) {
            entries.push(e.clone());
        }
    }
    legend(&side, &entries, 60)
}
