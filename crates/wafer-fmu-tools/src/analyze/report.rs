//! What `wafer-fmu analyze` writes: the margins as a Markdown and a CSV table, the
//! frequency response as CSV, the transfer functions as TOML (for other tools, e.g.
//! python-control), Bode and Nyquist plots as PNG, and one self-contained HTML report with
//! the figures embedded.

use super::{hz, margins, pid_loop, Margins, Tf};
use crate::experiment::plots::{err, font, legend, COLORS, FONT};
use base64::Engine as _;
use num_complex::Complex64;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use wafer_core::control::pid::PidParams;

/// The analysis of the PID loop on its nominal model.
#[derive(Debug, Clone)]
pub struct Analysis {
    pub params: PidParams,
    pub controller: Tf,
    pub plant: Tf,
    pub open_loop: Tf,
    pub margins: Margins,
    /// The design's phase margin with 1.5 samples of dead time (`PidParams::phase_margin`).
    pub design_phase_margin: Option<f64>,
}

impl Analysis {
    pub fn of_pid(params: PidParams) -> Analysis {
        let (controller, plant, open_loop) = pid_loop(&params);
        let margins = margins(&open_loop);
        Analysis {
            params,
            controller,
            plant,
            open_loop,
            margins,
            design_phase_margin: params.phase_margin(1.5),
        }
    }

    /// (name, value, unit, what) rows of the figures.
    pub fn figures(&self) -> Vec<(&'static str, Option<f64>, &'static str, &'static str)> {
        let m = &self.margins;
        let pm = m.phase_margin();
        let gm = m.gain_margin();
        let sm = m.stability_margin();
        vec![
            (
                "crossover_frequency",
                pm.map(|c| hz(c.w)),
                "Hz",
                "where |L| = 1 (the crossover of the phase margin)",
            ),
            ("phase_margin", pm.map(|c| c.value), "deg", "180 deg + arg L at the crossover"),
            (
                "gain_margin",
                gm.map(|c| 20.0 * c.value.log10()),
                "dB",
                "-|L| in dB where L crosses the negative real axis (the crossing nearest to 0 dB)",
            ),
            ("phase_crossover_frequency", gm.map(|c| hz(c.w)), "Hz", "where arg L = -180 deg"),
            ("sensitivity_peak_ms", m.ms(), "-", "Ms = max |1/(1 + L)| = 1/min |1 + L|"),
            ("sensitivity_peak_frequency", sm.map(|c| hz(c.w)), "Hz", "where |1 + L| is smallest"),
            (
                "closed_loop_bandwidth",
                m.bandwidth.map(hz),
                "Hz",
                "the first frequency where |L/(1 + L)| = -3 dB",
            ),
            (
                "design_phase_margin",
                self.design_phase_margin,
                "deg",
                "the tuner's approximation: continuous plant, 1.5 samples of dead time",
            ),
        ]
    }

    /// The margins table as Markdown.
    pub fn markdown(&self) -> String {
        let p = &self.params;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "PID loop on the nominal model (A_bar = {}, B_bar = {}), T = {} s, design crossover {} Hz, Kp = {:.6} A/m\n",
            p.common.a_nominal,
            p.common.b_nominal,
            p.common.sample_period,
            p.crossover_frequency,
            p.kp()
        );
        s.push_str("| figure | value | unit | what |\n|---|---|---|---|\n");
        for (name, value, unit, what) in self.figures() {
            let v = value.map_or("none".to_string(), |x| format!("{x:.4}"));
            let _ = writeln!(s, "| {name} | {v} | {unit} | {} |", what.replace('|', "\\|"));
        }
        s
    }

    /// The figures as CSV (`name,value,unit`), every value in full precision.
    pub fn csv(&self) -> String {
        let mut s = String::from("name,value,unit\n");
        for (name, value, unit, _) in self.figures() {
            let v = value.map_or(String::new(), |x| format!("{x:e}"));
            let _ = writeln!(s, "{name},{v},{unit}");
        }
        s
    }

    /// Frequencies of the response table [rad/s]: 400 points from 0.1 Hz to 0.98 times the
    /// Nyquist frequency (the Tustin and hold zeros sit at z = -1, the Nyquist frequency).
    fn response_grid(&self) -> Vec<f64> {
        super::grid(2.0 * std::f64::consts::PI * 0.1, self.params.common.sample_period / 0.98, 400)
    }

    /// The frequency response: controller, plant, open loop, sensitivity and complementary
    /// sensitivity, magnitude [dB] and phase [deg].
    pub fn response_csv(&self) -> String {
        let mut s = String::from(
            "f_hz,plant_db,plant_deg,controller_db,controller_deg,loop_db,loop_deg,sensitivity_db,complementary_db\n",
        );
        for w in self.response_grid() {
            let (c, p, l) = (self.controller.at(w), self.plant.at(w), self.open_loop.at(w));
            let db = |z: Complex64| 20.0 * z.norm().log10();
            let deg = |z: Complex64| z.arg().to_degrees();
            let one = Complex64::new(1.0, 0.0);
            let _ = writeln!(
                s,
                "{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
                hz(w),
                db(p),
                deg(p),
                db(c),
                deg(c),
                db(l),
                deg(l),
                db(one / (one + l)),
                db(l / (one + l))
            );
        }
        s
    }

    /// The transfer functions as TOML: coefficients in descending powers of z.
    pub fn transfer_functions_toml(&self) -> String {
        let row = |name: &str, tf: &Tf| {
            let list = |c: &[f64]| c.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(", ");
            format!("[{name}]\nnum = [{}]\nden = [{}]\n", list(&tf.num), list(&tf.den))
        };
        format!(
            "# The PID loop of `wafer-fmu analyze`, in descending powers of z.\nsample_period = {:e}\n\n{}\n{}\n{}",
            self.params.common.sample_period,
            row("controller", &self.controller),
            row("plant", &self.plant),
            row("open_loop", &self.open_loop)
        )
    }

    /// The Bode plot of the plant, the controller and the open loop.
    pub fn bode(&self, path: &Path) -> Result<(), String> {
        font()?;
        let ws = self.response_grid();
        let series = [
            ("plant P_d (nominal)", &self.plant),
            ("controller C", &self.controller),
            ("open loop L", &self.open_loop),
        ];
        let root = BitMapBackend::new(path, (1100, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled("Bode plot of the PID loop (nominal model, sampled at T)", (FONT, 24))
            .map_err(err)?;
        let (top, bottom) = root.split_vertically(400);
        let f0 = hz(ws[0]);
        let f1 = hz(*ws.last().expect("a grid"));
        let mags: Vec<Vec<f64>> = series
            .iter()
            .map(|(_, tf)| ws.iter().map(|&w| 20.0 * tf.at(w).norm().log10()).collect())
            .collect();
        let phases: Vec<Vec<f64>> = series
            .iter()
            .map(|(_, tf)| {
                let raw: Vec<f64> = ws.iter().map(|&w| tf.at(w).arg().to_degrees()).collect();
                unwrap(&raw)
            })
            .collect();
        for (area, data, label) in [(&top, &mags, "magnitude [dB]"), (&bottom, &phases, "phase [deg]")] {
            let (lo, hi) = padded_range(data);
            let mut chart = bode_panel(area, (f0, f1), (lo, hi), label)?;
            for (i, ((name, _), y)) in series.iter().zip(data).enumerate() {
                let color = COLORS[i % COLORS.len()];
                chart
                    .draw_series(LineSeries::new(
                        ws.iter().map(|&w| hz(w)).zip(y.iter().copied()),
                        color.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(*name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
            if let Some(c) = self.margins.phase_margin() {
                let x = hz(c.w);
                chart.draw_series(LineSeries::new([(x, lo), (x, hi)], BLACK.mix(0.4))).map_err(err)?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        root.present().map_err(err)
    }

    /// The Nyquist plot of the open loop near -1, with the unit circle and the circle
    /// |1 + L| = 1/Ms.
    pub fn nyquist(&self, path: &Path) -> Result<(), String> {
        font()?;
        let ws = super::grid(2.0 * std::f64::consts::PI * 0.5, self.params.common.sample_period, 4000);
        let pts: Vec<(f64, f64)> = ws.iter().map(|&w| self.open_loop.at(w)).map(|z| (z.re, z.im)).collect();
        let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = nyquist_chart(&root, "Nyquist plot of L near -1")?;
        let circle = |cx: f64, r: f64| {
            (0..=360).map(move |k| {
                let a = f64::from(k).to_radians();
                (cx + r * a.cos(), r * a.sin())
            })
        };
        chart
            .draw_series(LineSeries::new(circle(0.0, 1.0), BLACK.mix(0.3)))
            .map_err(err)?
            .label("unit circle")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.3)));
        if let Some(sm) = self.margins.stability_margin() {
            let color = COLORS[3];
            chart
                .draw_series(LineSeries::new(circle(-1.0, sm.value), color.stroke_width(1)))
                .map_err(err)?
                .label("|1 + L| = 1/Ms")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        let inside: Vec<(f64, f64)> = pts.into_iter().filter(in_nyquist_window).collect();
        let color = COLORS[2];
        chart
            .draw_series(LineSeries::new(inside, color.stroke_width(2)))
            .map_err(err)?
            .label("L(exp(j w T)), 0.5 Hz to Nyquist")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        chart.draw_series([Cross::new((-1.0, 0.0), 6, BLACK.stroke_width(2))]).map_err(err)?;
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        root.present().map_err(err)
    }

    /// The self-contained HTML report (inline CSS, figures as data URIs).
    pub fn html(&self, bode_png: &[u8], nyquist_png: &[u8]) -> String {
        let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
        let mut s = html_head("PID loop: frequency response and margins");
        let p = &self.params;
        s.push_str("<h1>PID loop: frequency response and margins</h1>\n");
        let _ = writeln!(
            s,
            "<p>Sampled-data loop of the PID (design crossover {} Hz, Kp = {:.6} A/m, T = {} s) on the nominal \
             model P(s) = B_bar/(s (s - A_bar)), A_bar = {}, B_bar = {}. Operating point: any (the nominal model is \
             linear). How the response was obtained: from the transfer functions below, evaluated on \
             z = exp(j w T) up to the Nyquist frequency {} Hz.</p>",
            p.crossover_frequency,
            p.kp(),
            p.common.sample_period,
            p.common.a_nominal,
            p.common.b_nominal,
            0.5 / p.common.sample_period
        );
        s.push_str("<pre>L(z) = z^-1 C(z) P_d(z)\nC(z): the PID's Tustin discretisation, as the controller runs it\nP_d(z): the zero-order-hold equivalent of the nominal model\nz^-1: the one-sample computational delay</pre>\n");
        s.push_str("<h2 id=\"figures\">Figures</h2>\n<table>\n<tr><th>figure</th><th>value</th><th>unit</th><th>what</th></tr>\n");
        for (name, value, unit, what) in self.figures() {
            let v = value.map_or("none".to_string(), |x| format!("{x:.4}"));
            let _ = writeln!(
                s,
                "<tr><td>{name}</td><td class=\"num\">{v}</td><td>{unit}</td><td>{what}</td></tr>"
            );
        }
        s.push_str("</table>\n");
        s.push_str("<p>SMC, FOSTA and ANN-FSA switch, saturate and adapt: they have no transfer function, so no margins are given for them.</p>\n");
        let _ = writeln!(
            s,
            "<h2 id=\"bode\">Bode plot</h2>\n<img alt=\"Bode plot\" src=\"data:image/png;base64,{}\" />",
            b64(bode_png)
        );
        let _ = writeln!(s, "<h2 id=\"nyquist\">Nyquist plot</h2>\n<img alt=\"Nyquist plot\" src=\"data:image/png;base64,{}\" />", b64(nyquist_png));
        s.push_str("</body>\n</html>\n");
        s
    }

    /// Writes every file into `out` and returns their paths.
    pub fn write(&self, out: &Path) -> Result<Vec<PathBuf>, String> {
        std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        let bode = out.join("bode.png");
        let nyquist = out.join("nyquist.png");
        self.bode(&bode)?;
        self.nyquist(&nyquist)?;
        let read = |p: &Path| std::fs::read(p).map_err(|e| format!("cannot read {}: {e}", p.display()));
        let html = self.html(&read(&bode)?, &read(&nyquist)?);
        let mut written = vec![bode, nyquist];
        for (name, text) in [
            ("analysis.md", self.markdown()),
            ("analysis.csv", self.csv()),
            ("response.csv", self.response_csv()),
            ("transfer_functions.toml", self.transfer_functions_toml()),
            ("report.html", html),
        ] {
            let path = out.join(name);
            std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            written.push(path);
        }
        Ok(written)
    }
}

/// The head of a self-contained report page (inline CSS) and the opening body tag.
pub(super) fn html_head(title: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\" />\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\" />\n\
         <title>{title}</title>\n<style>\n\
         body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; padding: 0 1em; color: #1b1b1b; line-height: 1.45; }}\n\
         table {{ border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }}\n\
         th, td {{ border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }}\n\
         th {{ background: #f0f0f0; }}\n\
         td.num {{ font-family: ui-monospace, monospace; white-space: nowrap; }}\n\
         img {{ max-width: 100%; height: auto; display: block; margin: 1em 0; }}\n\
         pre {{ background: #f6f6f6; border: 1px solid #ddd; padding: 0.7em; white-space: pre-wrap; overflow-wrap: anywhere; font-family: ui-monospace, monospace; }}\n\
         </style>\n</head>\n<body>\n"
    )
}

/// The vertical range of a Bode panel: the finite values of `v`, widened by 5 % of their
/// span on each side.
pub(super) fn padded_range(v: &[Vec<f64>]) -> (f64, f64) {
    let lo = v.iter().flatten().copied().filter(|x| x.is_finite()).fold(f64::INFINITY, f64::min);
    let hi = v.iter().flatten().copied().filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
}

/// One panel of a Bode plot on `area`: the frequency `f0..f1` [Hz] on a logarithmic axis,
/// `y` on a linear one labelled `label`, with the mesh drawn.
pub(super) fn bode_panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, plotters::coord::Shift>,
    (f0, f1): (f64, f64),
    (lo, hi): (f64, f64),
    label: &str,
) -> Result<ChartContext<'a, DB, Cartesian2d<LogCoord<f64>, RangedCoordf64>>, String> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((f0..f1).log_scale(), lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("frequency [Hz]")
        .y_desc(label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// The window of a Nyquist plot near -1: Re L in -3..1, Im L in -2.5..1.5.
const NYQUIST_RE: std::ops::RangeInclusive<f64> = -3.0..=1.0;
const NYQUIST_IM: std::ops::RangeInclusive<f64> = -2.5..=1.5;

/// Whether the point `(Re L, Im L)` lies in the window of [`nyquist_chart`] (the points
/// outside are left out of the curves).
pub(super) fn in_nyquist_window(&(x, y): &(f64, f64)) -> bool {
    NYQUIST_RE.contains(&x) && NYQUIST_IM.contains(&y)
}

/// The axes of a Nyquist plot near -1 on `root` (the window of [`in_nyquist_window`]) with
/// its `caption` and the mesh drawn.
pub(super) fn nyquist_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FONT, 24))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(*NYQUIST_RE.start()..*NYQUIST_RE.end(), *NYQUIST_IM.start()..*NYQUIST_IM.end())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("Re L")
        .y_desc("Im L")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// Phase unwrapped [deg]: steps of more than 180 deg between neighbours taken out, from
/// the lowest frequency up, the first value in (-270, 90] (so a double integrator starts near
/// -180 deg, not +180).
pub(super) fn unwrap(raw: &[f64]) -> Vec<f64> {
    let mut out = raw.to_vec();
    for i in 1..out.len() {
        let mut d = out[i] - out[i - 1];
        while d > 180.0 {
            out[i] -= 360.0;
            d -= 360.0;
        }
        while d < -180.0 {
            out[i] += 360.0;
            d += 360.0;
        }
    }
    if let Some(&first) = out.first() {
        let shift = 360.0 * ((first - 90.0) / 360.0).ceil();
        for x in &mut out {
            *x -= shift;
        }
    }
    out
}
