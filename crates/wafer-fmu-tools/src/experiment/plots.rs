//! PNG figures of the experiment, drawn with plotters and an embedded DejaVu Sans font
//! (no system font libraries): the reference (the paper's Fig. 5), the tracking errors of
//! the four controllers in Case 1 and Case 2 (Figs. 6-7), and a bar chart of Table 1.

use super::{Row, PAPER_TABLE1};
use crate::master::Trace;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::Once;

pub(crate) const FONT: &str = "sans-serif";
pub(crate) const COLORS: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

pub(crate) fn font() -> Result<(), String> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "the embedded DejaVu Sans font cannot be registered".to_string());
    });
    result
}

pub(crate) fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("drawing failed: {e:?}")
}

/// Every chart's legend: the series' labels in a white box with a black border at
/// `position`.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(err)
}

/// Plots `series` (label, x, y) in panels stacked vertically, one panel per entry of
/// `panels`: (title, y label, indices into `series`).
fn stacked(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, &[f64], Vec<f64>)],
    panels: &[(String, String, Vec<usize>)],
) -> Result<(), String> {
    font()?;
    let height = 260 * panels.len() as u32 + 60;
    let root = BitMapBackend::new(path, (1200, height)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FONT, 26)).map_err(err)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, (ptitle, ylabel, idx)) in areas.iter().zip(panels) {
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &i in idx {
            let (_, x, y) = &series[i];
            for (&a, &b) in x.iter().zip(y) {
                xmin = xmin.min(a);
                xmax = xmax.max(a);
                ymin = ymin.min(b);
                ymax = ymax.max(b);
            }
        }
        if !(xmin < xmax) {
            xmax = xmin + 1.0;
        }
        let pad = ((ymax - ymin) * 0.05).max(1e-12);
        let mut chart = ChartBuilder::on(area)
            .caption(ptitle, (FONT, 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(xmin..xmax, (ymin - pad)..(ymax + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(ylabel.as_str())
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(err)?;
        for (k, &i) in idx.iter().enumerate() {
            let (label, x, y) = &series[i];
            let color = COLORS[i % COLORS.len()];
            let _ = k;
            chart
                .draw_series(LineSeries::new(x.iter().copied().zip(y.iter().copied()), color.stroke_width(2)))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    root.present().map_err(err)
}

/// The reference position, velocity and acceleration (Fig. 5).
pub fn reference(path: &Path, trace: &Trace, acceleration: &[f64]) -> Result<(), String> {
    let t = &trace.time;
    let series = vec![
        ("r [mm]".to_string(), t.as_slice(), trace.reference.iter().map(|x| x * 1e3).collect()),
        ("r' [mm/s]".to_string(), t.as_slice(), trace.reference_velocity.iter().map(|x| x * 1e3).collect()),
        ("r'' [m/s²]".to_string(), t.as_slice(), acceleration.to_vec()),
    ];
    let panels = vec![
        ("Reference position".to_string(), "position [mm]".to_string(), vec![0]),
        ("Reference velocity".to_string(), "velocity [mm/s]".to_string(), vec![1]),
        ("Reference acceleration".to_string(), "acceleration [m/s²]".to_string(), vec![2]),
    ];
    stacked(path, "Scan reference (0 → 40 mm → 0, twice)", "time [s]", &series, &panels)
}

/// Tracking errors of the controllers in one case (Figs. 6-7), one panel each.
pub fn errors(path: &Path, case: u8, traces: &[(&str, &Trace)]) -> Result<(), String> {
    let series: Vec<(String, &[f64], Vec<f64>)> = traces
        .iter()
        .map(|(name, tr)| (name.to_string(), tr.time.as_slice(), tr.error.iter().map(|e| e * 1e6).collect()))
        .collect();
    let panels: Vec<(String, String, Vec<usize>)> = traces
        .iter()
        .enumerate()
        .map(|(i, (name, _))| (format!("{name}"), "error [µm]".to_string(), vec![i]))
        .collect();
    let what = if case == 1 { "no extra disturbance" } else { "1 Hz, 0.03 m/s² disturbance" };
    stacked(path, &format!("Tracking error e = y − r, Case {case} ({what})"), "time [s]", &series, &panels)
}

/// Table 1 as grouped bars: simulated Case 1 and 2 (mean over seeds) beside the paper's.
pub fn table_bars(path: &Path, rows: &[Row]) -> Result<(), String> {
    font()?;
    let root = BitMapBackend::new(path, (1100, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let groups: Vec<&str> = PAPER_TABLE1.iter().map(|p| p.0).collect();
    let mut values = vec![]; // (group, bar, value)
    for (g, (name, p1, p2)) in PAPER_TABLE1.iter().enumerate() {
        let sim =
            |case| rows.iter().find(|r| r.controller == *name && r.case == case).map(|r| r.rms_mean * 1e6);
        values.push((g, 0usize, sim(1).unwrap_or(0.0)));
        values.push((g, 1, sim(2).unwrap_or(0.0)));
        values.push((g, 2, *p1));
        values.push((g, 3, *p2));
    }
    let ymax = values.iter().map(|v| v.2).fold(0.0, f64::max) * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption("RMS tracking error: simulation (mean over seeds) and the paper's Table 1", (FONT, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..groups.len() as f64, 0.0..ymax.max(1e-9))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(groups.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 0.01 && i < groups.len() {
                groups[i].to_string()
            } else {
                String::new()
            }
        })
        .y_desc("RMS error [µm]")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(err)?;
    let labels = ["simulation, Case 1", "simulation, Case 2", "paper, Case 1", "paper, Case 2"];
    for bar in 0..4 {
        let color = COLORS[bar % 2];
        let style = if bar < 2 { color.filled() } else { color.mix(0.35).filled() };
        chart
            .draw_series(values.iter().filter(|v| v.1 == bar).map(|&(g, b, v)| {
                let x0 = g as f64 + 0.1 + 0.2 * b as f64;
                Rectangle::new([(x0, 0.0), (x0 + 0.18, v)], style)
            }))
            .map_err(err)?
            .label(labels[bar])
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], style));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    root.present().map_err(err)
}
