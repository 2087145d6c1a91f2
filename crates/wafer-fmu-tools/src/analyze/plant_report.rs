//! What `wafer-fmu analyze --plant` (or `--linear-model`) writes: the margins of the PID
//! loop and of SMC's linear view on the user's plant beside those on the nominal model
//! (Markdown and CSV), the plant's modes, the responses as CSV (the measured lines with
//! their coherence), Bode and Nyquist plots with the nominal model's curves overlaid, and a
//! self-contained HTML report.

use super::measure::Measured;
use super::plant::{loop_margins, PlantResponse, Source, NO_LINEAR_VIEW};
use super::report::{bode_panel, html_head, in_nyquist_window, nyquist_chart, padded_range, unwrap};
use super::{hz, margins, pid_controller, pid_loop, smc_controller, Margins, Tf};
use crate::experiment::plots::{err, font, legend, COLORS, FONT};
use base64::Engine as _;
use num_complex::Complex64;
use plotters::prelude::*;
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use wafer_core::control::pid::PidParams;
use wafer_core::control::smc::SmcParams;

/// One loop's margins on the plant and on the nominal model.
#[derive(Debug, Clone)]
pub struct LoopResult {
    pub name: &'static str,
    pub controller: Tf,
    pub plant: Margins,
    pub nominal: Margins,
}

/// The analysis of the loops on a plant of the user's.
#[derive(Debug, Clone)]
pub struct PlantAnalysis {
    pub pid: PidParams,
    pub smc: SmcParams,
    pub response: PlantResponse,
    pub loops: Vec<LoopResult>,
}

/// (name, value, unit, what) rows of one loop's figures.
pub fn loop_figures(m: &Margins) -> Vec<(&'static str, Option<f64>, &'static str, &'static str)> {
    let pm = m.phase_margin();
    let gm = m.gain_margin();
    let sm = m.stability_margin();
    vec![
        ("crossover_frequency", pm.map(|c| hz(c.w)), "Hz", "where |L| = 1"),
        ("phase_margin", pm.map(|c| c.value), "deg", "180 deg + arg L at the crossover"),
        (
            "gain_margin",
            gm.map(|c| 20.0 * c.value.log10()),
            "dB",
            "-|L| where arg L = -180 deg (nearest 0 dB)",
        ),
        ("phase_crossover_frequency", gm.map(|c| hz(c.w)), "Hz", "where arg L = -180 deg"),
        ("sensitivity_peak_ms", m.ms(), "-", "max |1/(1 + L)|"),
        ("sensitivity_peak_frequency", sm.map(|c| hz(c.w)), "Hz", "where |1 + L| is smallest"),
        ("closed_loop_bandwidth", m.bandwidth.map(hz), "Hz", "first |L/(1 + L)| = -3 dB"),
    ]
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("none".to_string(), |x| format!("{x:.4}"))
}

impl PlantAnalysis {
    pub fn new(pid: PidParams, smc: SmcParams, response: PlantResponse) -> PlantAnalysis {
        let mut loops = vec![LoopResult {
            name: "PID",
            controller: pid_controller(&pid),
            plant: loop_margins(&pid_controller(&pid), &response),
            nominal: margins(&pid_loop(&pid).2),
        }];
        if let Some(c) = smc_controller(&smc) {
            let delay = Tf { num: vec![1.0], den: vec![1.0, 0.0], dt: c.dt };
            let nominal = delay.then(&c).then(&super::zoh_nominal_plant(
                smc.common.a_nominal,
                smc.common.b_nominal,
                smc.common.sample_period,
            ));
            loops.push(LoopResult {
                name: "SMC (linear inside its boundary layer)",
                plant: loop_margins(&c, &response),
                nominal: margins(&nominal),
                controller: c,
            });
        }
        PlantAnalysis { pid, smc, response, loops }
    }

    fn source_words(&self) -> &str {
        match &self.response.source {
            Source::Linear { short, .. } => short,
            Source::Measured { .. } => "measured",
        }
    }

    fn modes_line(&self) -> String {
        let modes = self.response.modes();
        if modes.is_empty() {
            return "Modes of the plant: none (no lightly damped pair / no peak of |P| in the band)".into();
        }
        let list: Vec<String> = modes
            .iter()
            .map(|m| match m.damping {
                Some(z) => format!(
                    "{:.2} Hz (damping {:.4}, |P| {:.1} dB)",
                    m.frequency,
                    z,
                    20.0 * m.magnitude.log10()
                ),
                None => format!("{:.2} Hz (peak of |P|, {:.1} dB)", m.frequency, 20.0 * m.magnitude.log10()),
            })
            .collect();
        format!("Modes of the plant: {}", list.join(", "))
    }

    fn smc_caveat(&self) -> String {
        format!(
            "SMC's margins hold only inside its boundary layer, |s| < phi = {} m/s with the current below its limit: \
             there sat(s/phi) = s/phi and the law is the PD u = -(k_p + k_d (z - 1)/(T z)) y; outside it the switching \
             term is a constant and no margin applies. {}",
            self.smc.boundary_layer,
            if self.smc.boundary_layer > 0.0 { "" } else { "With phi = 0 (the sign function) there is no linear region." }
        )
    }

    /// The table as Markdown (what `analyze --plant` prints).
    pub fn markdown(&self) -> String {
        let p = &self.pid;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Loops on the plant {} ({}), T = {} s, PID design crossover {} Hz, Kp = {:.6} A/m\n",
            self.response.plant,
            self.source_words(),
            p.common.sample_period,
            p.crossover_frequency,
            p.kp()
        );
        s.push_str("| loop | figure | plant | nominal model | unit |\n|---|---|---|---|---|\n");
        for l in &self.loops {
            for ((name, v, unit, _), (_, n, _, _)) in
                loop_figures(&l.plant).into_iter().zip(loop_figures(&l.nominal))
            {
                let _ = writeln!(s, "| {} | {name} | {} | {} | {unit} |", l.name, fmt(v), fmt(n));
            }
        }
        let _ = writeln!(s, "\n{}", self.modes_line());
        if let Source::Measured { at_period, fine } = &self.response.source {
            let min = |m: &Measured| m.coherence.iter().copied().fold(1.0, f64::min);
            let _ = writeln!(
                s,
                "Measured at {}: {} lines at T = {} s (coherence >= {:.6}), {} lines at h = {} s (coherence >= {:.6})",
                at_period.data.operating_point.describe(),
                at_period.data.w.len(),
                at_period.data.step,
                min(&at_period.data),
                fine.data.w.len(),
                fine.data.step,
                min(&fine.data)
            );
        }
        s.push_str("FOSTA, ANN-FSA: no linear view (see report.html)\n");
        s
    }

    /// The figures as CSV (`loop,name,plant,nominal,unit`), full precision.
    pub fn csv(&self) -> String {
        let mut s = String::from("loop,name,plant,nominal,unit\n");
        for (l, key) in self.loops.iter().zip(["pid", "smc"]) {
            for ((name, v, unit, _), (_, n, _, _)) in
                loop_figures(&l.plant).into_iter().zip(loop_figures(&l.nominal))
            {
                let e = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:e}"));
                let _ = writeln!(s, "{key},{name},{},{},{unit}", e(v), e(n));
            }
        }
        for m in self.response.modes() {
            let _ = writeln!(s, "plant,mode_frequency,{:e},,Hz", m.frequency);
        }
        s
    }

    /// The grid of the loop's response [rad/s]: 400 points over the loop's band (measured:
    /// the lines' band; linear: 0.1 Hz to 0.98 times the Nyquist frequency).
    fn loop_grid(&self) -> Vec<f64> {
        let (lo, hi) = match &self.response.source {
            Source::Measured { at_period, .. } => at_period.band(),
            Source::Linear { .. } => (2.0 * PI * 0.1, 0.98 * PI / self.response.dt),
        };
        (0..400).map(|i| lo * (hi / lo).powf(f64::from(i) / 399.0)).collect()
    }

    fn plant_grid(&self) -> Vec<f64> {
        let (lo, hi) = self.response.continuous_band();
        (0..600).map(|i| lo * (hi / lo).powf(f64::from(i) / 599.0)).collect()
    }

    fn open_loop(&self, c: &Tf, w: f64, nominal: bool) -> Complex64 {
        let p = if nominal {
            self.response.nominal.zoh(self.response.dt).at(w)
        } else {
            self.response.sampled(w)
        };
        Complex64::from_polar(1.0, -w * c.dt) * c.at(w) * p
    }

    /// The loop's responses: plant P_d and nominal P_d at T, the PID's L and sensitivity on both.
    pub fn response_csv(&self) -> String {
        let mut s = String::from(
            "f_hz,plant_db,plant_deg,nominal_db,nominal_deg,loop_db,loop_deg,nominal_loop_db,nominal_loop_deg,sensitivity_db\n",
        );
        let nominal = self.response.nominal.zoh(self.response.dt);
        let c = &self.loops[0].controller;
        let db = |z: Complex64| 20.0 * z.norm().log10();
        let deg = |z: Complex64| z.arg().to_degrees();
        for w in self.loop_grid() {
            let (p, n) = (self.response.sampled(w), nominal.at(w));
            let (l, ln) = (self.open_loop(c, w, false), self.open_loop(c, w, true));
            let _ = writeln!(
                s,
                "{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
                hz(w),
                db(p),
                deg(p),
                db(n),
                deg(n),
                db(l),
                deg(l),
                db(ln),
                deg(ln),
                db(Complex64::new(1.0, 0.0) / (l + 1.0))
            );
        }
        s
    }

    /// The measured lines of both runs: step, frequency, P, coherence.
    pub fn measured_csv(&self) -> Option<String> {
        let Source::Measured { at_period, fine } = &self.response.source else { return None };
        let mut s = String::from("step_s,f_hz,re,im,db,deg,coherence\n");
        for m in [&at_period.data, &fine.data] {
            for ((w, p), c) in m.w.iter().zip(&m.p).zip(&m.coherence) {
                let _ = writeln!(
                    s,
                    "{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
                    m.step,
                    hz(*w),
                    p.re,
                    p.im,
                    20.0 * p.norm().log10(),
                    p.arg().to_degrees(),
                    c
                );
            }
        }
        Some(s)
    }

    /// The controllers' transfer functions, and the linear plant's matrices (for
    /// python-control).
    pub fn transfer_functions_toml(&self) -> String {
        let list = |c: &[f64]| c.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(", ");
        let mut s = format!(
            "# The loops of `wafer-fmu analyze --plant`: L(z) = z^-1 C(z) P_d(z), descending powers of z.\nsample_period = {:e}\n",
            self.response.dt
        );
        for (l, key) in self.loops.iter().zip(["pid_controller", "smc_controller"]) {
            let _ = write!(
                s,
                "\n[{key}]\nnum = [{}]\nden = [{}]\n",
                list(&l.controller.num),
                list(&l.controller.den)
            );
        }
        if let Source::Linear { model, .. } = &self.response.source {
            let rows: Vec<String> = (0..model.order())
                .map(|i| format!("[{}]", list(&model.a.row(i).iter().copied().collect::<Vec<_>>())))
                .collect();
            let _ = write!(
                s,
                "\n[plant]\na = [{}]\nb = [{}]\nc = [{}]\nd = {:e}\n",
                rows.join(", "),
                list(model.b.as_slice()),
                list(model.c.as_slice()),
                model.d
            );
        }
        s
    }

    /// Bode plot: the plant and the nominal model (continuous), the PID's loop on both
    /// (sampled), and for a measured plant its coherence.
    pub fn bode(&self, path: &Path) -> Result<(), String> {
        font()?;
        let (wp, wl) = (self.plant_grid(), self.loop_grid());
        let c = &self.loops[0].controller;
        let series: Vec<(String, &Vec<f64>, Vec<Complex64>)> = vec![
            (
                format!("plant P ({})", self.source_words()),
                &wp,
                wp.iter().map(|&w| self.response.continuous(w)).collect(),
            ),
            (
                "nominal model".to_string(),
                &wp,
                wp.iter().map(|&w| self.response.nominal.continuous(w)).collect(),
            ),
            (
                "PID loop L on the plant".to_string(),
                &wl,
                wl.iter().map(|&w| self.open_loop(c, w, false)).collect(),
            ),
            (
                "PID loop L on the nominal model".to_string(),
                &wl,
                wl.iter().map(|&w| self.open_loop(c, w, true)).collect(),
            ),
        ];
        let measured = match &self.response.source {
            Source::Measured { at_period, fine } => Some((at_period, fine)),
            Source::Linear { .. } => None,
        };
        let height = if measured.is_some() { 1000 } else { 800 };
        let root = BitMapBackend::new(path, (1100, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(&format!("Bode plot: {} and the PID loop on it", self.response.plant), (FONT, 24))
            .map_err(err)?;
        let (top, rest) = root.split_vertically(380);
        let (middle, bottom) =
            if measured.is_some() { rest.split_vertically(330) } else { rest.split_vertically(height) };
        let f0 = hz(wp[0].min(wl[0]));
        let f1 = hz(wp.last().expect("grid").max(*wl.last().expect("grid")));
        let mags: Vec<Vec<f64>> =
            series.iter().map(|(_, _, v)| v.iter().map(|z| 20.0 * z.norm().log10()).collect()).collect();
        let phases: Vec<Vec<f64>> = series
            .iter()
            .map(|(_, _, v)| unwrap(&v.iter().map(|z| z.arg().to_degrees()).collect::<Vec<_>>()))
            .collect();
        for (area, data, label) in [(&top, &mags, "magnitude [dB]"), (&middle, &phases, "phase [deg]")] {
            let (lo, hi) = padded_range(data);
            let mut chart = bode_panel(area, (f0, f1), (lo, hi), label)?;
            for (i, ((name, ws, _), y)) in series.iter().zip(data).enumerate() {
                let color = COLORS[i % COLORS.len()];
                let style = if i % 2 == 1 { color.mix(0.6).stroke_width(1) } else { color.stroke_width(2) };
                chart
                    .draw_series(LineSeries::new(
                        ws.iter().map(|&w| hz(w)).zip(y.iter().copied()).filter(|(_, v)| v.is_finite()),
                        style,
                    ))
                    .map_err(err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
            legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        if let Some((a, f)) = measured {
            let mut chart = bode_panel(&bottom, (f0, f1), (0.0, 1.05), "coherence")?;
            for (i, m) in [&a.data, &f.data].into_iter().enumerate() {
                let color = COLORS[(i + 4) % COLORS.len()];
                chart
                    .draw_series(LineSeries::new(
                        m.w.iter().map(|&w| hz(w)).zip(m.coherence.iter().copied()),
                        color.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(format!("coherence, step {} s", m.step))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
            legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        root.present().map_err(err)
    }

    /// Nyquist plot near -1 of the PID's loop on the plant and on the nominal model.
    pub fn nyquist(&self, path: &Path) -> Result<(), String> {
        font()?;
        let c = &self.loops[0].controller;
        let ws = self.loop_grid();
        let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = nyquist_chart(&root, "Nyquist plot of the PID loop near -1")?;
        let circle = (0..=360).map(|k| {
            let a = f64::from(k).to_radians();
            (a.cos(), a.sin())
        });
        chart.draw_series(LineSeries::new(circle, BLACK.mix(0.3))).map_err(err)?;
        for (i, (name, nominal)) in
            [("on the plant", false), ("on the nominal model", true)].into_iter().enumerate()
        {
            let color = COLORS[2 + i];
            let pts: Vec<(f64, f64)> = ws
                .iter()
                .map(|&w| self.open_loop(c, w, nominal))
                .map(|z| (z.re, z.im))
                .filter(in_nyquist_window)
                .collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(err)?
                .label(format!("L {name}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart.draw_series([Cross::new((-1.0, 0.0), 6, BLACK.stroke_width(2))]).map_err(err)?;
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        root.present().map_err(err)
    }

    /// The self-contained HTML report.
    pub fn html(&self, bode_png: &[u8], nyquist_png: &[u8]) -> String {
        let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
        let esc = |t: &str| t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
        let mut s = html_head("Loops on the plant: frequency response and margins");
        let _ = writeln!(
            s,
            "<h1>Loops on the plant {}: frequency response and margins</h1>",
            esc(&self.response.plant)
        );
        let op = match &self.response.source {
            Source::Measured { at_period, .. } => at_period.data.operating_point.describe(),
            Source::Linear { point: Some(p), .. } => p.clone(),
            Source::Linear { point: None, .. } => "the linear model's (linear: any)".into(),
        };
        let _ = writeln!(
            s,
            "<p>Operating point: {}. How the response was obtained: {}.</p>",
            esc(&op),
            esc(&self.response.how())
        );
        s.push_str(
            "<pre>L(z) = z^-1 C(z) P_d(z),  z = exp(j w T)\nC(z): the controller's linear view (PID: its Tustin discretisation)\n\
             P_d: the plant's sampled-data response (ZOH at T)\nz^-1: the one-sample computational delay</pre>\n",
        );
        s.push_str("<h2 id=\"figures\">Figures</h2>\n<table>\n<tr><th>loop</th><th>figure</th><th>plant</th><th>nominal model</th><th>unit</th><th>what</th></tr>\n");
        for l in &self.loops {
            for ((name, v, unit, what), (_, n, _, _)) in
                loop_figures(&l.plant).into_iter().zip(loop_figures(&l.nominal))
            {
                let _ = writeln!(
                    s,
                    "<tr><td>{}</td><td>{name}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{unit}</td><td>{what}</td></tr>",
                    l.name,
                    fmt(v),
                    fmt(n)
                );
            }
        }
        s.push_str("</table>\n");
        let _ = writeln!(s, "<p>{}.</p>", esc(&self.modes_line()));
        let _ = writeln!(s, "<p>{}</p>", esc(&self.smc_caveat()));
        let _ = writeln!(s, "<p>{}.</p>", esc(NO_LINEAR_VIEW));
        let _ = writeln!(
            s,
            "<h2 id=\"bode\">Bode plot</h2>\n<img alt=\"Bode plot\" src=\"data:image/png;base64,{}\" />",
            b64(bode_png)
        );
        let _ = writeln!(
            s,
            "<h2 id=\"nyquist\">Nyquist plot</h2>\n<img alt=\"Nyquist plot\" src=\"data:image/png;base64,{}\" />",
            b64(nyquist_png)
        );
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
        let mut files = vec![
            ("analysis.md", self.markdown()),
            ("analysis.csv", self.csv()),
            ("response.csv", self.response_csv()),
            ("transfer_functions.toml", self.transfer_functions_toml()),
            ("report.html", html),
        ];
        if let Some(m) = self.measured_csv() {
            files.push(("measured.csv", m));
        }
        for (name, text) in files {
            let path = out.join(name);
            std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            written.push(path);
        }
        Ok(written)
    }
}
