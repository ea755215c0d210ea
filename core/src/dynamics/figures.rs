//! The report's figures, drawn headless into RGB buffers by `plotters` (bitmap
//! backend) with the embedded DejaVu Sans (`assets/fonts`), so that every machine
//! draws the same PNGs and the workbench shows the same bytes the CLI writes:
//!
//! - `time_history.png`: the filtered histories of the largest-moving markers along the
//!   main axis;
//! - `spectrum.png`: the phase marker's amplitude spectrum (log), the excitation
//!   frequency and the largest peaks labelled;
//! - `shape.png`: the operating deflection shape along the beam (or by marker) with its
//!   2σ error bars and the fitted mode;
//! - `comparison.png` (with a reference): the overlay and the error.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::ReportError;
use super::analysis::DynamicsResult;

/// Size of every figure (px).
pub const FIGURE_SIZE: (u32, u32) = (960, 600);

/// A drawn figure: its file name and PNG bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name in the report folder.
    pub name: &'static str,
    /// Its title.
    pub title: String,
    /// Its x axis's label, with the unit.
    pub x_desc: String,
    /// RGB pixels, row-major, `FIGURE_SIZE`.
    pub rgb: Vec<u8>,
}

impl Figure {
    /// The figure as PNG bytes.
    pub fn png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, FIGURE_SIZE.0, FIGURE_SIZE.1);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().expect("PNG header into memory");
        writer
            .write_image_data(&self.rgb)
            .expect("PNG data into memory");
        drop(writer);
        out
    }
}

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans is a valid font"));
    });
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Draws `draw` into a new figure.
fn figure(
    name: &'static str,
    title: String,
    x_desc: &str,
    draw: impl FnOnce(&Area) -> DrawResult,
) -> Result<Figure, ReportError> {
    register_font();
    let (w, h) = FIGURE_SIZE;
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, FIGURE_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| drawing(name, &e))?;
        draw(&root).map_err(|e| drawing(name, e.as_ref()))?;
        root.present().map_err(|e| drawing(name, &e))?;
    }
    Ok(Figure {
        name,
        title,
        x_desc: x_desc.to_string(),
        rgb,
    })
}

fn drawing(name: &str, e: &dyn std::fmt::Display) -> ReportError {
    ReportError::Invalid {
        path: name.into(),
        what: format!("cannot be drawn: {e}"),
    }
}

/// Colours of the series, in order.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        lo.abs().max(1e-9) * 0.1
    };
    (lo - pad, hi + pad)
}

/// The series' legend, framed, on a light ground, in `size` px type.
fn legend<'a, 'b: 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    size: u32,
) -> DrawResult {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, size))
        .draw()?;
    Ok(())
}

/// Every figure of a result.
pub fn draw_figures(result: &DynamicsResult) -> Result<Vec<Figure>, ReportError> {
    let mut out = vec![time_history(result)?, spectrum(result)?, shape(result)?];
    if result.reference.is_some() {
        out.push(comparison(result)?);
    }
    Ok(out)
}

/// Writes every figure of `result` into `dir`.
pub fn write_figures(result: &DynamicsResult, dir: &Path) -> Result<Vec<Figure>, ReportError> {
    let figures = draw_figures(result)?;
    for f in &figures {
        let path = dir.join(f.name);
        crate::report::write_atomic(&path, &f.png()).map_err(|source| ReportError::Io {
            path: path.display().to_string(),
            source,
        })?;
    }
    Ok(figures)
}

/// Markers of the main axis to show: the largest-moving one and those nearest 2/3
/// and 1/3 of its amplitude (distinct), largest first.
fn shown_markers(result: &DynamicsResult) -> Vec<usize> {
    let axis = result.main_axis();
    let h: Vec<_> = result.harmonics.iter().filter(|h| h.axis == axis).collect();
    let Some(top) = h
        .iter()
        .max_by(|a, b| a.harmonic.amplitude.total_cmp(&b.harmonic.amplitude))
    else {
        return Vec::new();
    };
    let mut out = vec![top.marker];
    for fraction in [2.0 / 3.0, 1.0 / 3.0] {
        let goal = fraction * top.harmonic.amplitude;
        if let Some(near) = h
            .iter()
            .filter(|c| !out.contains(&c.marker))
            .min_by(|a, b| {
                (a.harmonic.amplitude - goal)
                    .abs()
                    .total_cmp(&(b.harmonic.amplitude - goal).abs())
            })
        {
            out.push(near.marker);
        }
    }
    out
}

/// Cycles of the excitation the time history shows at most.
const SHOWN_CYCLES: f64 = 10.0;

fn time_history(result: &DynamicsResult) -> Result<Figure, ReportError> {
    let axis = result.main_axis();
    let name = result.axis_names[axis];
    let u = result.unit;
    let traj = &result.filtered;
    let markers = shown_markers(result);
    let t_end = traj.t_s[0] + SHOWN_CYCLES / result.freq_hz;
    let series: Vec<(usize, Vec<(f64, f64)>)> = markers
        .iter()
        .map(|&j| {
            let rest = result.rest[j].map_or(0.0, |r| r[axis]);
            let points = (0..traj.frames())
                .take_while(|&f| traj.t_s[f] <= t_end)
                .filter_map(|f| traj.get(f, j).map(|p| (traj.t_s[f], p[axis] - rest)))
                .collect();
            (j, points)
        })
        .collect();
    let t = span(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let y = span(series.iter().flat_map(|s| s.1.iter().map(|p| p.1)));
    let title = format!(
        "Displacement {name} about the mean ({u}), first {:.3} s",
        t_end.min(traj.t_s[traj.frames() - 1]) - traj.t_s[0]
    );
    let x_desc = "time (s)";
    figure("time_history.png", title.clone(), x_desc, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(&title, (FONT, 24))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(80)
            .build_cartesian_2d(t.0..t.1, y.0..y.1)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(format!("{name} ({u})"))
            .label_style((FONT, 15))
            .draw()?;
        for (k, (j, points)) in series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    colour.stroke_width(1),
                ))?
                .label(format!("marker {j}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        legend(&mut chart, 15)?;
        Ok(())
    })
}

fn spectrum(result: &DynamicsResult) -> Result<Figure, ReportError> {
    let axis = result.main_axis();
    let name = result.axis_names[axis];
    let u = result.unit;
    let marker = result.phase_marker;
    let s = result
        .spectra
        .iter()
        .find(|(j, a, _)| *j == marker && *a == axis)
        .or_else(|| result.spectra.iter().find(|(_, a, _)| *a == axis))
        .map(|(j, _, s)| (*j, s.clone()));
    let title = match &s {
        Some((j, _)) => format!(
            "Amplitude spectrum, marker {j} {name} ({}); excitation {:.4} Hz",
            result.settings.window.name(),
            result.freq_hz
        ),
        None => "Amplitude spectrum: no series without gaps".to_string(),
    };
    let freq = result.freq_hz;
    let x_desc = "frequency (Hz)";
    figure("spectrum.png", title.clone(), x_desc, |root| {
        let Some((_, s)) = &s else {
            root.draw(&Text::new(title.clone(), (40, 40), (FONT, 22)))?;
            return Ok(());
        };
        let top = s
            .values
            .iter()
            .skip(1)
            .cloned()
            .fold(0.0, f64::max)
            .max(1e-12);
        let floor = top * 1e-6;
        let f_max = *s.freq_hz.last().unwrap_or(&1.0);
        let mut chart = ChartBuilder::on(root)
            .caption(&title, (FONT, 22))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..f_max, (floor..top * 3.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(format!("amplitude ({u})"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style((FONT, 15))
            .draw()?;
        chart.draw_series(LineSeries::new(
            s.freq_hz
                .iter()
                .zip(&s.values)
                .map(|(f, v)| (*f, v.max(floor))),
            PALETTE[0].stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(freq, floor), (freq, top * 3.0)],
            PALETTE[1].mix(0.6).stroke_width(1),
        )))?;
        for (f, v) in super::spectrum::largest_peaks(s, 3) {
            chart.draw_series(std::iter::once(Text::new(
                format!("{f:.2} Hz, {v:.3e} {u}"),
                (f, v * 1.3),
                (FONT, 14),
            )))?;
        }
        Ok(())
    })
}

fn shape(result: &DynamicsResult) -> Result<Figure, ReportError> {
    let axis = result.main_axis();
    let name = result.axis_names[axis];
    let u = result.unit;
    // Along the structure, in its unit: never the marker index.
    let (along, x_desc) = result.shape_abscissa(super::analysis::ShapeAbscissa::Structure);
    let points: Vec<(f64, f64, f64)> = result
        .harmonics
        .iter()
        .filter(|h| h.axis == axis)
        .filter_map(|h| {
            Some((
                along.get(h.marker).copied().flatten()?,
                h.signed_amp,
                2.0 * h.amp_std(),
            ))
        })
        .collect();
    let fit = result.modes.iter().find(|m| m.axis == axis).copied();
    let title = match fit {
        Some(m) => format!(
            "Deflection shape {name} at {:.4} Hz; mode {} fitted, MAC {:.5}",
            result.freq_hz, m.fit.mode, m.fit.mac
        ),
        None => format!("Deflection shape {name} at {:.4} Hz", result.freq_hz),
    };
    let x = match result.beam {
        Some(b) => (0.0, b.length_mm * 1.02),
        None => span(points.iter().map(|p| p.0)),
    };
    let curve: Vec<(f64, f64)> = match (fit, result.beam) {
        (Some(m), Some(b)) => (0..=200)
            .map(|k| {
                let s = b.length_mm * k as f64 / 200.0;
                let phi = super::shapes::cantilever_mode(m.fit.mode, s, b.length_mm).0;
                (s, m.fit.scale * phi)
            })
            .collect(),
        _ => Vec::new(),
    };
    let y = span(
        points
            .iter()
            .flat_map(|p| [p.1 - p.2, p.1 + p.2, 0.0])
            .chain(curve.iter().map(|c| c.1)),
    );
    figure("shape.png", title.clone(), &x_desc, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(&title, (FONT, 22))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(80)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
        chart
            .configure_mesh()
            .x_desc(x_desc.as_str())
            .y_desc(format!("signed amplitude ({u})"))
            .label_style((FONT, 15))
            .draw()?;
        if let Some(m) = fit.filter(|_| !curve.is_empty()) {
            chart
                .draw_series(LineSeries::new(
                    curve.iter().copied(),
                    PALETTE[1].stroke_width(2),
                ))?
                .label(format!("mode {} × {:.4} {u}", m.fit.mode, m.fit.scale))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[1]));
        }
        chart.draw_series(points.iter().map(|&(px, py, e)| {
            PathElement::new(vec![(px, py - e), (px, py + e)], BLACK.stroke_width(1))
        }))?;
        chart
            .draw_series(
                points
                    .iter()
                    .map(|&(px, py, _)| Circle::new((px, py), 4, PALETTE[0].filled())),
            )?
            .label("measured (bars: 2σ)")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, PALETTE[0].filled()));
        legend(&mut chart, 15)?;
        Ok(())
    })
}

fn comparison(result: &DynamicsResult) -> Result<Figure, ReportError> {
    let r = result.reference.as_ref().expect("called with a reference");
    let u = result.unit;
    let c = &r.comparison;
    let title = format!(
        "Marker {} {} against {}: RMSE {:.4} {u}, NRMSE {:.3} %, offset {:.3} ms",
        r.sensor.marker,
        r.sensor.axis,
        r.sensor
            .file
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        c.rmse,
        100.0 * c.nrmse,
        1e3 * c.offset_s
    );
    let t = span(r.overlay.iter().map(|p| p[0]));
    let y = span(r.overlay.iter().flat_map(|p| [p[1], p[2]]));
    let e = span(r.overlay.iter().map(|p| p[1] - p[2]));
    let x_desc = "time (s)";
    figure("comparison.png", title.clone(), x_desc, |root| {
        let root = root.titled(&title, (FONT, 20))?;
        let (upper, lower) = root.split_vertically(FIGURE_SIZE.1 as i32 * 6 / 10);
        let mut top = ChartBuilder::on(&upper)
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(80)
            .build_cartesian_2d(t.0..t.1, y.0..y.1)?;
        top.configure_mesh()
            .y_desc(format!("displacement ({u})"))
            .label_style((FONT, 14))
            .draw()?;
        for (k, label) in [(1usize, "camera"), (2, "reference")] {
            let colour = PALETTE[k - 1];
            top.draw_series(LineSeries::new(
                r.overlay.iter().map(|p| (p[0], p[k])),
                colour.stroke_width(1),
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        legend(&mut top, 14)?;
        let mut bottom = ChartBuilder::on(&lower)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t.0..t.1, e.0..e.1)?;
        bottom
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(format!("error ({u})"))
            .label_style((FONT, 14))
            .draw()?;
        bottom.draw_series(LineSeries::new(
            r.overlay.iter().map(|p| (p[0], p[1] - p[2])),
            PALETTE[2].stroke_width(1),
        ))?;
        Ok(())
    })
}
