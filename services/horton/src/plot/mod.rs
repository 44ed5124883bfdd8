//! `horton plot LOG.hlog --out fig.png [--svg]`: the paper's Fig. 4 from a
//! recording. (a) each limb's bending angle (solid) and setpoint (dashed);
//! (b) the ten thermocouple readings, T_max, and shaded in the wire's colour
//! the intervals where its bound cut the request; (c) the duty each wire
//! was asked for (dashed) and got (solid), in percent. A legend beside each
//! panel names the limbs and wires.
//!
//! Text is drawn with the bundled DejaVu Sans (services/horton/fonts/, its
//! licence beside it), so the picture does not depend on the machine's fonts.

pub mod series;

use crate::recorded_run::RecordedRun;
use horton_msgs::{LIMB_NAMES, SMA_COUNT, SMA_NAMES};
use plotters::coord::Shift;
use plotters::prelude::*;
use series::{Figure, Series, thin};
use std::path::Path;

const FONT: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../../fonts/DejaVuSans.ttf");

/// Picture size in pixels.
pub const SIZE: (u32, u32) = (1600, 1500);
const LEGEND_W: u32 = 250;
/// At most about twice this many points per line.
const BUCKETS: usize = 1500;

/// Ten colours that stay apart (the common "tab10" set), wire order.
const WIRE_COLOURS: [RGBColor; SMA_COUNT] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn limb_colour(j: usize) -> RGBColor {
    WIRE_COLOURS[2 * j]
}

fn register_font() -> Result<(), String> {
    plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS)
        .map_err(|_| "the bundled DejaVu Sans does not load".to_string())
}

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("drawing failed: {e:?}")
}

/// The value range of some series, padded by 5 %, or `fallback` if empty.
fn range<'a>(
    all: impl Iterator<Item = &'a Series>,
    extra: &[f64],
    fallback: (f64, f64),
) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in all
        .flat_map(|s| s.iter().map(|p| p.1))
        .chain(extra.iter().copied())
    {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return fallback;
    }
    let pad = ((hi - lo) * 0.05).max(0.5);
    (lo - pad, hi + pad)
}

/// A legend: one line sample and a label per entry, `dashed` entries dashed.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor, bool)],
) -> Result<(), String> {
    let text = (FONT, 17).into_font().color(&BLACK);
    for (k, (label, colour, dashed)) in entries.iter().enumerate() {
        let y = 50 + 24 * k as i32;
        if *dashed {
            for x in [10, 24] {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 9, y)],
                    colour.stroke_width(3),
                ))
                .map_err(err)?;
            }
        } else {
            area.draw(&PathElement::new(
                vec![(10, y), (43, y)],
                colour.stroke_width(3),
            ))
            .map_err(err)?;
        }
        area.draw_text(label, &text, (52, y - 9)).map_err(err)?;
    }
    Ok(())
}

/// Draws the figure on any plotters backend.
pub fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    title: &str,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(title, (FONT, 24).into_font().color(&BLACK))
        .map_err(err)?;
    let rows = root.split_evenly((3, 1));
    let (w, _) = rows[0].dim_in_pixel();
    let x_end = fig.end_s.max(1.0);
    let caption = (FONT, 21).into_font().color(&BLACK);
    let axis_label = (FONT, 18).into_font().color(&BLACK);
    let tick = (FONT, 15).into_font().color(&BLACK);

    // (a) angles and setpoints.
    let (plot, key) = rows[0].split_horizontally(w - LEGEND_W);
    let (lo, hi) = range(
        fig.angle_deg.iter().chain(&fig.setpoint_deg),
        &[],
        (-10.0, 10.0),
    );
    let mut chart = ChartBuilder::on(&plot)
        .caption("(a) limb bending angles and setpoints", caption.clone())
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_end, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("bending angle θ (deg)")
        .axis_desc_style(axis_label.clone())
        .label_style(tick.clone())
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    let mut entries = Vec::new();
    for (j, limb) in LIMB_NAMES.iter().enumerate() {
        let c = limb_colour(j);
        chart
            .draw_series(LineSeries::new(
                thin(&fig.angle_deg[j], BUCKETS),
                c.stroke_width(2),
            ))
            .map_err(err)?;
        chart
            .draw_series(DashedLineSeries::new(
                thin(&fig.setpoint_deg[j], BUCKETS),
                8,
                6,
                c.stroke_width(2),
            ))
            .map_err(err)?;
        entries.push((format!("{limb} angle"), c, false));
        entries.push((format!("{limb} setpoint"), c, true));
    }
    legend(&key, &entries)?;

    // (b) temperatures, T_max, the bound's active intervals.
    let (plot, key) = rows[1].split_horizontally(w - LEGEND_W);
    let (lo, hi) = range(fig.temperature_c.iter(), &[fig.t_max_c], (20.0, 100.0));
    let mut chart = ChartBuilder::on(&plot)
        .caption(
            "(b) SMA temperatures (readings); shaded: the supervisor's bound active",
            caption.clone(),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_end, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("temperature (°C)")
        .axis_desc_style(axis_label.clone())
        .label_style(tick.clone())
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for (intervals, c) in fig.limited_s.iter().zip(WIRE_COLOURS) {
        chart
            .draw_series(
                intervals
                    .iter()
                    .map(|&(a, b)| Rectangle::new([(a, lo), (b, hi)], c.mix(0.18).filled())),
            )
            .map_err(err)?;
    }
    let mut entries = Vec::new();
    for i in 0..SMA_COUNT {
        let c = WIRE_COLOURS[i];
        chart
            .draw_series(LineSeries::new(
                thin(&fig.temperature_c[i], BUCKETS),
                c.stroke_width(2),
            ))
            .map_err(err)?;
        let limited: f64 = fig.limited_s[i].iter().map(|(a, b)| b - a).sum();
        let label = if limited > 0.0 {
            format!("{} (bound {:.0} s)", SMA_NAMES[i], limited)
        } else {
            SMA_NAMES[i].to_string()
        };
        entries.push((label, c, false));
    }
    chart
        .draw_series(DashedLineSeries::new(
            vec![(0.0, fig.t_max_c), (x_end, fig.t_max_c)],
            12,
            6,
            BLACK.stroke_width(2),
        ))
        .map_err(err)?;
    entries.push((format!("T_max {:.0} °C", fig.t_max_c), BLACK, true));
    legend(&key, &entries)?;

    // (c) duties requested and applied.
    let (plot, key) = rows[2].split_horizontally(w - LEGEND_W);
    let mut chart = ChartBuilder::on(&plot)
        .caption(
            "(c) PWM duty: requested (dashed) and applied (solid)",
            caption,
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_end, -2.0..102.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("duty (%)")
        .axis_desc_style(axis_label)
        .label_style(tick)
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    let mut entries = Vec::new();
    for i in 0..SMA_COUNT {
        let c = WIRE_COLOURS[i];
        chart
            .draw_series(DashedLineSeries::new(
                thin(&fig.requested_pct[i], BUCKETS),
                6,
                5,
                c.mix(0.8).stroke_width(1),
            ))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                thin(&fig.applied_pct[i], BUCKETS),
                c.stroke_width(2),
            ))
            .map_err(err)?;
        entries.push((SMA_NAMES[i].to_string(), c, false));
    }
    entries.push(("requested".to_string(), BLACK, true));
    entries.push(("applied".to_string(), BLACK, false));
    legend(&key, &entries)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Reads the log and writes the picture.
pub fn write(logfile: &Path, out: &Path, svg: bool) -> Result<(), String> {
    let run = RecordedRun::read(logfile)?;
    let config = run.config()?;
    let fig = series::figure(
        &run,
        config.supervisor.t_max_c,
        config.robot.period_s(),
        run.start_ns(),
    );
    let title = format!(
        "Horton run {}: {} samples over {:.1} s",
        logfile.parent().and_then(|p| p.file_name()).map_or_else(
            || logfile.display().to_string(),
            |n| n.to_string_lossy().into_owned()
        ),
        run.sensors.len(),
        fig.end_s
    );
    register_font()?;
    // An `.svg` name is an SVG without `--svg` (the bitmap backend cannot
    // write one; any other name is a bitmap of the format its extension names).
    let svg = svg
        || out
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    if svg {
        let root = SVGBackend::new(out, SIZE).into_drawing_area();
        draw(&root, &fig, &title)
    } else {
        let root = BitMapBackend::new(out, SIZE).into_drawing_area();
        draw(&root, &fig, &title)
    }
}

/// `horton plot`: the exit code.
pub fn run(logfile: &Path, out: &Path, svg: bool) -> u8 {
    match write(logfile, out, svg) {
        Ok(()) => {
            println!("{}", out.display());
            horton_exit::OK
        }
        Err(e) => {
            eprintln!("horton plot: {e}");
            horton_exit::VERIFY_FAILED
        }
    }
}
