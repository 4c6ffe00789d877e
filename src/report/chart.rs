//! Grouped bar charts with standard-error bars, in panels, written as PNG and SVG (plotters).

use anyhow::{anyhow, Result};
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

/// A panel: bars grouped by category (x), one colour per series.
pub struct Panel {
    pub title: String,
    pub categories: Vec<String>,
    pub series: Vec<String>,
    /// `bars[series][category]`; `None` where the sweep has no such run.
    pub bars: Vec<Vec<Option<Bar>>>,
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

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn write(chart: &Chart, stem: &Path) -> Result<()> {
    let width = 420 * chart.panels.len().max(1) as u32;
    let size = (width.max(520), 380);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(BitMapBackend::new(&png, size).into_drawing_area(), chart)?;
    draw(SVGBackend::new(&svg, size).into_drawing_area(), chart)?;
    Ok(())
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, chart: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {}: {e:?}", chart.title);
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&chart.title, ("sans-serif", 20)).map_err(err)?;
    let panels = root.split_evenly((1, chart.panels.len().max(1)));
    for (area, panel) in panels.iter().zip(&chart.panels) {
        draw_panel(area, panel, chart).map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    chart_spec: &Chart,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let groups = panel.categories.len().max(1) as f64;
    let y_max = chart_spec.y_max();
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(0f64..groups, 0f64..y_max)?;
    let categories = panel.categories.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(categories.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            match (x - x.floor() - 0.5).abs() < 1e-6 {
                true => categories.get(i).cloned().unwrap_or_default(),
                false => String::new(),
            }
        })
        .y_desc(chart_spec.y_label.as_str())
        .x_desc(chart_spec.x_label.as_str())
        .draw()?;
    let series = panel.series.len().max(1) as f64;
    let width = 0.8 / series;
    for (s, name) in panel.series.iter().enumerate() {
        let color = PALETTE[s % PALETTE.len()];
        let mut bars = Vec::new();
        let mut whiskers = Vec::new();
        for (c, bar) in panel.bars[s].iter().enumerate() {
            let Some(bar) = bar else { continue };
            let left = c as f64 + 0.1 + s as f64 * width;
            bars.push(Rectangle::new(
                [(left, 0.0), (left + width * 0.9, bar.mean)],
                color.filled(),
            ));
            let mid = left + width * 0.45;
            let (low, high) = (bar.mean - bar.stderr, (bar.mean + bar.stderr).min(y_max));
            whiskers.push(PathElement::new(
                vec![(mid, low.max(0.0)), (mid, high)],
                BLACK,
            ));
        }
        chart
            .draw_series(bars)?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], color.filled()));
        chart.draw_series(whiskers)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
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

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn write_heatmap(heatmap: &Heatmap, stem: &Path) -> Result<()> {
    let size = ((460 * heatmap.panels.len().max(1)) as u32, 440);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw_heatmap(BitMapBackend::new(&png, size).into_drawing_area(), heatmap)?;
    draw_heatmap(SVGBackend::new(&svg, size).into_drawing_area(), heatmap)?;
    Ok(())
}

fn draw_heatmap<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, heatmap: &Heatmap) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {}: {e:?}", heatmap.title);
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(&heatmap.title, ("sans-serif", 18))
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
            .caption(title, ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(60)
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
                    ("sans-serif", 13).into_font(),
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

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn write_lines(lines: &Lines, stem: &Path) -> Result<()> {
    let size = (900, 600);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw_lines(BitMapBackend::new(&png, size).into_drawing_area(), lines)?;
    draw_lines(SVGBackend::new(&svg, size).into_drawing_area(), lines)?;
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, spec: &Lines) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing {}: {e:?}", spec.title);
    root.fill(&WHITE).map_err(err)?;
    let points = || spec.lines.iter().flat_map(|l| l.points.iter());
    let x_max = points().map(|p| p.0).fold(1.0, f64::max);
    // Headroom above the curves for the legend.
    let y_max = points().map(|p| p.1).fold(1e-3, f64::max) * 1.6;
    let mut chart = ChartBuilder::on(&root)
        .caption(&spec.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d(0f64..x_max, 0f64..y_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(spec.x_label.as_str())
        .y_desc(spec.y_label.as_str())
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
        let style = ShapeStyle::from(&color).stroke_width(if line.dashed { 1 } else { 2 });
        let series = match line.dashed {
            true => chart.draw_series(DashedLineSeries::new(line.points.clone(), 6, 4, style)),
            false => chart.draw_series(LineSeries::new(line.points.clone(), style)),
        };
        series
            .map_err(err)?
            .label(line.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], color));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
