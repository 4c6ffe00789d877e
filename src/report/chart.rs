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
