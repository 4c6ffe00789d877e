//! Figures, written as PNG (at twice the size) and SVG through plotters: grouped bars with
//! standard-error bars in panels, lines on a log axis for sizes and steps with bands for the
//! baselines that do not depend on it, the paper's values as markers, and a legend outside the
//! data; heatmaps; and curves.

use anyhow::{anyhow, Result};
use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One bar: a mean, its standard error and how many values it averages.
#[derive(Clone, Copy, Debug)]
pub struct Bar {
    pub mean: f64,
    pub stderr: f64,
    pub count: usize,
}

/// A panel: bars grouped by category (x), one colour per series. Where the categories are
/// numbers (sizes, steps), it is drawn as lines with error bars on a log x axis instead, with the
/// series in `baselines` (those that do not vary with x) as horizontal bands.
pub struct Panel {
    pub title: String,
    pub categories: Vec<String>,
    pub series: Vec<String>,
    /// `bars[series][category]`; `None` where the sweep has no such run.
    pub bars: Vec<Vec<Option<Bar>>>,
    /// Each category's number, for a log axis; `None` for named categories.
    pub x_values: Option<Vec<f64>>,
    /// The series that are the same at every x.
    pub baselines: Vec<String>,
    /// The paper's values: (series, category, value), each drawn as a marker beside idx's.
    pub paper: Vec<(String, String, f64)>,
}

impl Panel {
    /// A panel of named categories.
    pub fn bars(
        title: String,
        categories: Vec<String>,
        series: Vec<String>,
        bars: Vec<Vec<Option<Bar>>>,
    ) -> Panel {
        Panel {
            title,
            categories,
            series,
            bars,
            x_values: None,
            baselines: Vec::new(),
            paper: Vec::new(),
        }
    }

    /// The x values where the panel is drawn as lines: numeric, positive, at least two.
    fn as_lines(&self) -> Option<&[f64]> {
        let xs = self.x_values.as_deref()?;
        (xs.len() >= 2 && xs.iter().all(|&x| x > 0.0)).then_some(xs)
    }

    fn paper_value(&self, series: &str, category: &str) -> Option<f64> {
        (self.paper.iter())
            .find(|(s, c, _)| s == series && c == category)
            .map(|p| p.2)
    }
}

pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub panels: Vec<Panel>,
}

impl Chart {
    /// The y axis's top: 1.05 for rates, else a little above the largest bar.
    fn y_max(&self) -> f64 {
        let highest = self
            .panels
            .iter()
            .flat_map(|p| p.bars.iter().flatten().flatten())
            .map(|b| b.mean + b.stderr)
            .fold(0.0, f64::max);
        if highest <= 1.0 {
            1.05
        } else {
            highest * 1.1
        }
    }

    /// Every series name in the order first seen: one colour per name in every panel.
    fn series_names(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for name in self.panels.iter().flat_map(|p| &p.series) {
            if !names.contains(name) {
                names.push(name.clone());
            }
        }
        names
    }

    fn color_of(&self, name: &str) -> RGBColor {
        let at = self.series_names().iter().position(|n| n == name);
        PALETTE[at.unwrap_or(0) % PALETTE.len()]
    }
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// The PNG is drawn at this many times the SVG's size, for screens and print.
pub const PNG_SCALE: u32 = 2;
/// The light grid's colour.
const GRID: RGBColor = RGBColor(230, 230, 230);
/// The legend's column right of the panels, in SVG units.
const LEGEND_WIDTH: u32 = 150;

/// A font of `size` SVG units, drawn at `scale`.
fn font(size: f64, scale: f64) -> (&'static str, f64) {
    ("sans-serif", size * scale)
}

/// A figure that draws itself on any plotters backend, at a scale of its SVG size.
pub trait Figure {
    /// The SVG's size; the PNG is [`PNG_SCALE`] times it.
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, scale: f64) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// Writes `<stem>.png` (at [`PNG_SCALE`] times the size) and `<stem>.svg`.
pub fn write(figure: &impl Figure, stem: &Path) -> Result<()> {
    let (w, h) = figure.size();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let bitmap = BitMapBackend::new(&png, (w * PNG_SCALE, h * PNG_SCALE));
    figure.draw(bitmap.into_drawing_area(), PNG_SCALE as f64)?;
    figure.draw(SVGBackend::new(&svg, (w, h)).into_drawing_area(), 1.0)
}

impl Figure for Chart {
    fn size(&self) -> (u32, u32) {
        let width = 400 * self.panels.len().max(1) as u32 + LEGEND_WIDTH;
        (width.max(560), 360)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, scale: f64) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw(root, self, scale)
    }
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, chart: &Chart, scale: f64) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {}: {e:?}", chart.title);
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&chart.title, font(18.0, scale)).map_err(err)?;
    let legend_width = (LEGEND_WIDTH as f64 * scale) as u32;
    let (plots, legend) =
        root.split_horizontally(root.dim_in_pixel().0.saturating_sub(legend_width));
    let panels = plots.split_evenly((1, chart.panels.len().max(1)));
    for (area, panel) in panels.iter().zip(&chart.panels) {
        match panel.as_lines() {
            Some(xs) => draw_line_panel(area, panel, xs, chart, scale),
            None => draw_bar_panel(area, panel, chart, scale),
        }
        .map_err(err)?;
    }
    draw_legend(&legend, chart, scale).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The legend in its own column, outside the data: a swatch and a name per series, and the
/// paper's marker where a panel has the paper's values.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &Chart,
    scale: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let px = |v: f64| (v * scale) as i32;
    let style = font(12.0, scale).into_font();
    let mut y = px(44.0);
    for name in chart.series_names() {
        let swatch = [(px(8.0), y - px(5.0)), (px(20.0), y + px(5.0))];
        area.draw(&Rectangle::new(swatch, chart.color_of(&name).filled()))?;
        area.draw(&Text::new(name, (px(26.0), y - px(7.0)), style.clone()))?;
        y += px(20.0);
    }
    if chart.panels.iter().any(|p| !p.paper.is_empty()) {
        area.draw(&paper_mark((px(14.0), y), RGBColor(60, 60, 60), scale))?;
        area.draw(&Text::new("the paper (×)", (px(26.0), y - px(7.0)), style))?;
    }
    Ok(())
}

fn stroke(color: RGBColor, scale: f64) -> ShapeStyle {
    ShapeStyle::from(&color).stroke_width(scale.round().max(1.0) as u32)
}

/// The paper's value at `at`: a cross in the series' colour, a fixed size on screen.
fn paper_mark<C>(at: C, color: RGBColor, scale: f64) -> Cross<C, i32> {
    Cross::new(at, (5.0 * scale) as i32, stroke(color, scale * 2.0))
}

fn style_mesh<'a, DB: DrawingBackend, X: Ranged, Y: Ranged>(
    mesh: &mut MeshStyle<'a, '_, X, Y, DB>,
    spec: &'a Chart,
    scale: f64,
) {
    mesh.y_desc(spec.y_label.as_str())
        .x_desc(spec.x_label.as_str())
        .label_style(font(11.0, scale))
        .axis_desc_style(font(12.0, scale))
        .bold_line_style(stroke(GRID, scale))
        .light_line_style(TRANSPARENT)
        .axis_style(stroke(RGBColor(90, 90, 90), scale))
        .y_labels(6);
}

fn draw_bar_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    spec: &Chart,
    scale: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let groups = panel.categories.len().max(1) as f64;
    let y_max = spec.y_max();
    let px = |v: f64| (v * scale) as u32;
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, font(13.0, scale))
        .margin(px(8.0))
        .x_label_area_size(px(36.0))
        .y_label_area_size(px(46.0))
        .build_cartesian_2d(0f64..groups, 0f64..y_max)?;
    let categories = panel.categories.clone();
    let label = |x: &f64| {
        let i = x.floor() as usize;
        match (x - x.floor() - 0.5).abs() < 1e-6 {
            true => categories.get(i).cloned().unwrap_or_default(),
            false => String::new(),
        }
    };
    let mut mesh = chart.configure_mesh();
    style_mesh(&mut mesh, spec, scale);
    mesh.disable_x_mesh()
        .x_labels(panel.categories.len() * 2 + 1)
        .x_label_formatter(&label)
        .draw()?;
    let series = panel.series.len().max(1) as f64;
    let width = 0.8 / series;
    for (s, name) in panel.series.iter().enumerate() {
        let color = spec.color_of(name);
        for (c, bar) in panel.bars[s].iter().enumerate() {
            let left = c as f64 + 0.1 + s as f64 * width;
            let mid = left + width * 0.45;
            if let Some(bar) = bar {
                let rect = Rectangle::new(
                    [(left, 0.0), (left + width * 0.9, bar.mean)],
                    color.filled(),
                );
                chart.draw_series(std::iter::once(rect))?;
                let (low, high) = (
                    (bar.mean - bar.stderr).max(0.0),
                    (bar.mean + bar.stderr).min(y_max),
                );
                let cap = width * 0.06;
                let whisker = vec![
                    vec![(mid, low), (mid, high)],
                    vec![(mid - cap, low), (mid + cap, low)],
                    vec![(mid - cap, high), (mid + cap, high)],
                ];
                chart.draw_series(
                    whisker
                        .into_iter()
                        .map(|p| PathElement::new(p, stroke(BLACK, scale))),
                )?;
            }
            if let Some(value) = panel.paper_value(name, &panel.categories[c]) {
                chart.draw_series(std::iter::once(paper_mark((mid, value), color, scale)))?;
            }
        }
    }
    Ok(())
}

/// A log axis's tick: whole numbers as such, small ones to three significant digits.
fn axis_number(x: f64) -> String {
    match x >= 1.0 {
        true => format!("{x:.0}"),
        false => format!("{x:.3}").trim_end_matches('0').to_string(),
    }
}

fn draw_line_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    xs: &[f64],
    spec: &Chart,
    scale: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let y_max = spec.y_max();
    let px = |v: f64| (v * scale) as u32;
    let (lo, hi) = xs
        .iter()
        .fold((f64::INFINITY, 0f64), |(l, h), &x| (l.min(x), h.max(x)));
    let (x_lo, x_hi) = (lo / 1.5, hi * 1.5);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, font(13.0, scale))
        .margin(px(8.0))
        .x_label_area_size(px(36.0))
        .y_label_area_size(px(46.0))
        .build_cartesian_2d((x_lo..x_hi).log_scale(), 0f64..y_max)?;
    let mut mesh = chart.configure_mesh();
    style_mesh(&mut mesh, spec, scale);
    mesh.x_label_formatter(&|x| axis_number(*x)).draw()?;
    for (s, name) in panel.series.iter().enumerate() {
        let color = spec.color_of(name);
        let points: Vec<(f64, Bar)> = (xs.iter().zip(&panel.bars[s]))
            .filter_map(|(&x, bar)| bar.map(|b| (x, b)))
            .collect();
        if panel.baselines.contains(name) {
            // The same at every x: a band of mean ± standard error across the axis.
            if let Some(&(_, b)) = points.first() {
                let band = Rectangle::new(
                    [
                        (x_lo, (b.mean - b.stderr).max(0.0)),
                        (x_hi, (b.mean + b.stderr).min(y_max)),
                    ],
                    color.mix(0.18).filled(),
                );
                chart.draw_series(std::iter::once(band))?;
                let line = vec![(x_lo, b.mean), (x_hi, b.mean)];
                chart.draw_series(DashedLineSeries::new(
                    line,
                    px(6.0),
                    px(4.0),
                    stroke(color, scale * 1.5),
                ))?;
            }
            continue;
        }
        let line: Vec<(f64, f64)> = points.iter().map(|(x, b)| (*x, b.mean)).collect();
        chart.draw_series(LineSeries::new(line.clone(), stroke(color, scale * 2.0)))?;
        chart.draw_series(
            line.iter()
                .map(|&p| Circle::new(p, px(3.5), color.filled())),
        )?;
        let cap = 1.04;
        for (x, b) in &points {
            let (low, high) = ((b.mean - b.stderr).max(0.0), (b.mean + b.stderr).min(y_max));
            let whisker = vec![
                vec![(*x, low), (*x, high)],
                vec![(x / cap, low), (x * cap, low)],
                vec![(x / cap, high), (x * cap, high)],
            ];
            chart.draw_series(
                whisker
                    .into_iter()
                    .map(|p| PathElement::new(p, stroke(color, scale))),
            )?;
        }
    }
    for name in &panel.series {
        let color = spec.color_of(name);
        for (c, &x) in xs.iter().enumerate() {
            if let Some(value) = panel.paper_value(name, &panel.categories[c]) {
                let mark = paper_mark((x * 1.06, value), color, scale);
                chart.draw_series(std::iter::once(mark))?;
            }
        }
    }
    Ok(())
}

/// One matrix of a heatmap: `values[row][column]`, `None` where there is no value.
pub struct Matrix {
    pub title: String,
    pub rows: Vec<String>,
    pub columns: Vec<String>,
    pub values: Vec<Vec<Option<f64>>>,
}

/// Matrices drawn as coloured cells with their numbers, one panel each.
pub struct Heatmap {
    pub title: String,
    pub panels: Vec<Matrix>,
}

impl Figure for Heatmap {
    fn size(&self) -> (u32, u32) {
        ((460 * self.panels.len().max(1)) as u32, 440)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, scale: f64) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw_heatmap(root, self, scale)
    }
}

fn draw_heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    heatmap: &Heatmap,
    scale: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let px = |v: f64| (v * scale) as u32;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {}: {e:?}", heatmap.title);
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(&heatmap.title, font(18.0, scale))
        .map_err(err)?;
    let areas = root.split_evenly((1, heatmap.panels.len().max(1)));
    for (area, matrix) in areas.iter().zip(&heatmap.panels) {
        let Matrix {
            title,
            rows,
            columns,
            values,
        } = matrix;
        let (nr, nc) = (rows.len().max(1) as f64, columns.len().max(1) as f64);
        let mut chart = ChartBuilder::on(area)
            .caption(title, font(14.0, scale))
            .margin(px(8.0))
            .x_label_area_size(px(40.0))
            .y_label_area_size(px(60.0))
            .build_cartesian_2d(0f64..nc, 0f64..nr)
            .map_err(err)?;
        let (rows_c, columns_c) = (rows.clone(), columns.clone());
        let label = |labels: Vec<String>| {
            move |x: &f64| match (x - x.floor() - 0.5).abs() < 1e-6 {
                true => labels.get(x.floor() as usize).cloned().unwrap_or_default(),
                false => String::new(),
            }
        };
        let (x_label, y_label) = (
            label(columns_c),
            label(rows_c.iter().rev().cloned().collect()),
        );
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(columns.len() * 2 + 1)
            .y_labels(rows.len() * 2 + 1)
            .x_label_formatter(&x_label)
            .y_label_formatter(&y_label)
            .x_desc("target")
            .y_desc("source")
            .label_style(font(11.0, scale))
            .axis_desc_style(font(12.0, scale))
            .draw()
            .map_err(err)?;
        let finite: Vec<f64> = values.iter().flatten().flatten().copied().collect();
        let (low, high) = finite
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        let span = (high - low).max(1e-12);
        for (r, row) in values.iter().enumerate() {
            for (c, value) in row.iter().enumerate() {
                let Some(value) = value else { continue };
                let y = nr - 1.0 - r as f64;
                // Low loss (well predicted) is dark blue, high loss pale.
                let shade = (value - low) / span;
                let color = RGBColor(
                    (30.0 + 200.0 * shade) as u8,
                    (80.0 + 160.0 * shade) as u8,
                    (180.0 + 70.0 * shade) as u8,
                );
                let cell =
                    Rectangle::new([(c as f64, y), (c as f64 + 1.0, y + 1.0)], color.filled());
                chart.draw_series(std::iter::once(cell)).map_err(err)?;
                let text = Text::new(
                    format!("{value:.2}"),
                    (c as f64 + 0.3, y + 0.55),
                    font(13.0, scale).into_font(),
                );
                chart.draw_series(std::iter::once(text)).map_err(err)?;
            }
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// One curve: (x, y) points; dashed for reference levels.
pub struct Line {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

/// Curves on one pair of axes.
pub struct Lines {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<Line>,
}

const GREYS: [RGBColor; 4] = [
    RGBColor(0, 0, 0),
    RGBColor(90, 90, 90),
    RGBColor(150, 150, 150),
    RGBColor(200, 200, 200),
];

impl Figure for Lines {
    fn size(&self) -> (u32, u32) {
        (900, 600)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, scale: f64) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw_lines(root, self, scale)
    }
}

fn draw_lines<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    spec: &Lines,
    scale: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let px = |v: f64| (v * scale) as u32;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {}: {e:?}", spec.title);
    root.fill(&WHITE).map_err(err)?;
    let points = || spec.lines.iter().flat_map(|l| l.points.iter());
    let x_max = points().map(|p| p.0).fold(1.0, f64::max);
    // Headroom above the curves for the legend.
    let y_max = points().map(|p| p.1).fold(1e-3, f64::max) * 1.6;
    let mut chart = ChartBuilder::on(&root)
        .caption(&spec.title, font(18.0, scale))
        .margin(px(10.0))
        .x_label_area_size(px(36.0))
        .y_label_area_size(px(52.0))
        .build_cartesian_2d(0f64..x_max, 0f64..y_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(spec.x_label.as_str())
        .y_desc(spec.y_label.as_str())
        .label_style(font(11.0, scale))
        .axis_desc_style(font(12.0, scale))
        .bold_line_style(stroke(GRID, scale))
        .light_line_style(TRANSPARENT)
        .draw()
        .map_err(err)?;
    let (mut solid, mut dashed) = (0, 0);
    for line in &spec.lines {
        // Curves take the palette in turn; reference levels take greys, darkest first.
        let color = match line.dashed {
            false => {
                solid += 1;
                PALETTE[(solid - 1) % PALETTE.len()]
            }
            true => {
                dashed += 1;
                GREYS[(dashed - 1) % GREYS.len()]
            }
        };
        let style = stroke(color, scale * if line.dashed { 1.0 } else { 2.0 });
        let series = match line.dashed {
            true => chart.draw_series(DashedLineSeries::new(
                line.points.clone(),
                px(6.0),
                px(4.0),
                style,
            )),
            false => chart.draw_series(LineSeries::new(line.points.clone(), style)),
        };
        series
            .map_err(err)?
            .label(line.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], color));
    }
    chart
        .configure_series_labels()
        .label_font(font(12.0, scale))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
