//! PNG plots of a simulation run, after the paper's figures: joint positions with their safety
//! thresholds (its Figs. 5–6), manipulability with its threshold (Figs. 10–11), executed vs
//! desired path (Figs. 7, 12), and the activation timeline coloured as its generic set-based
//! task figure (Fig. 3: magenta = active, yellow = inactive).

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;
use plotters::style::FontStyle;
use setik::simulation::SimRecord;

const W: u32 = 1200;
const SAFETY: RGBColor = RGBColor(220, 30, 30);
const ACTIVATION: RGBColor = RGBColor(30, 160, 60);
const ACTIVE: RGBColor = RGBColor(230, 60, 230);
const INACTIVE: RGBColor = RGBColor(250, 230, 120);

pub(crate) fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded DejaVu Sans: text without any system font library.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

fn e<E: std::fmt::Display>(err: E) -> anyhow::Error {
    anyhow!("plot: {err}")
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-6);
    (lo - pad, hi + pad)
}

/// Active intervals [t0, t1) of a 0/1 column.
fn intervals(t: &[f64], active: &[f64], dt: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start = None;
    for (ti, a) in t.iter().zip(active) {
        match (start, *a > 0.5) {
            (None, true) => start = Some(*ti),
            (Some(s), false) => {
                out.push((s, *ti));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, t.last().copied().unwrap_or(s) + dt));
    }
    out
}

struct Series {
    t: Vec<f64>,
}

impl Series {
    fn col(r: &SimRecord, name: &str) -> Vec<f64> {
        r.column(name).unwrap_or_default()
    }
}

/// One panel: a value over time with optional thresholds and active shading.
#[allow(clippy::too_many_arguments)]
fn panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    t: &[f64],
    y: &[f64],
    safety: &[f64],
    activation: &[f64],
    active: &[(f64, f64)],
    log_y: bool,
) -> Result<()> {
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
    let mut all: Vec<f64> = y.to_vec();
    all.extend_from_slice(safety);
    all.extend_from_slice(activation);
    let (lo, hi) = range(all.into_iter());
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(caption, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(64);
    if log_y {
        // A log axis needs a positive range: from half the smallest positive value shown.
        let positive_min = |v: &[f64]| {
            v.iter()
                .cloned()
                .filter(|x| *x > 0.0)
                .fold(f64::INFINITY, f64::min)
        };
        let lo = positive_min(y).min(positive_min(safety));
        let lo = if lo.is_finite() { lo * 0.5 } else { 1e-6 };
        let hi = hi.max(lo * 10.0);
        let chart = builder
            .build_cartesian_2d(0.0..t_end, (lo..hi).log_scale())
            .map_err(e)?;
        // Only positive samples exist on a log axis.
        let points: Vec<(f64, f64)> = t
            .iter()
            .zip(y)
            .filter(|(_, v)| **v > 0.0)
            .map(|(a, b)| (*a, *b))
            .collect();
        return draw_panel(
            chart,
            y_desc,
            (lo, hi),
            t_end,
            &points,
            safety,
            activation,
            active,
        );
    }
    let chart = builder.build_cartesian_2d(0.0..t_end, lo..hi).map_err(e)?;
    let points: Vec<(f64, f64)> = t.iter().zip(y).map(|(a, b)| (*a, *b)).collect();
    draw_panel(
        chart,
        y_desc,
        (lo, hi),
        t_end,
        &points,
        safety,
        activation,
        active,
    )
}

/// The contents of a panel, for either a linear or a log value axis.
#[allow(clippy::too_many_arguments)]
fn draw_panel<Y>(
    mut chart: ChartContext<
        '_,
        BitMapBackend<'_>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, Y>,
    >,
    y_desc: &str,
    (lo, hi): (f64, f64),
    t_end: f64,
    points: &[(f64, f64)],
    safety: &[f64],
    activation: &[f64],
    active: &[(f64, f64)],
) -> Result<()>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_desc)
        .draw()
        .map_err(e)?;
    for &(a, b) in active {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, lo), (b, hi)],
                ACTIVE.mix(0.25).filled(),
            )))
            .map_err(e)?;
    }
    for (v, c) in safety
        .iter()
        .map(|v| (v, SAFETY))
        .chain(activation.iter().map(|v| (v, ACTIVATION)))
    {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, *v), (t_end, *v)],
                8,
                6,
                c.stroke_width(2),
            ))
            .map_err(e)?;
    }
    chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            BLUE.stroke_width(2),
        ))
        .map_err(e)?;
    Ok(())
}

/// A grid of panels, `columns` wide, each a value over time (caption, values, its set-based
/// level) with the level's thresholds and active intervals; returns the file's path.
fn threshold_grid(
    record: &SimRecord,
    t: &[f64],
    path: &Path,
    title: &str,
    y_desc: &str,
    columns: usize,
    panels: &[(String, Vec<f64>, &String)],
) -> Result<PathBuf> {
    let rows = panels.len().div_ceil(columns);
    let root = BitMapBackend::new(path, (W, 260 * rows as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 20)).map_err(e)?;
    let areas = body.split_evenly((rows, columns));
    for (area, (caption, y, level)) in areas.iter().zip(panels) {
        let th = &record.thresholds[*level];
        let act = intervals(
            t,
            &Series::col(record, &format!("active.{level}")),
            record.dt,
        );
        panel(
            area,
            caption,
            y_desc,
            t,
            y,
            &th.safety,
            &th.activation,
            &act,
            false,
        )?;
    }
    root.present().map_err(e)?;
    Ok(path.to_path_buf())
}

/// Write every plot; returns their paths.
pub(crate) fn all(record: &SimRecord, out: &Path, title: &str) -> Result<Vec<PathBuf>> {
    fonts();
    let s = Series {
        t: Series::col(record, "t"),
    };
    let mut paths = Vec::new();
    let cfg_levels = &record.levels;
    let set_based: Vec<&String> = cfg_levels
        .iter()
        .filter(|n| record.header.iter().any(|h| *h == format!("active.{n}")))
        .filter(|n| record.thresholds.contains_key(*n))
        .collect();

    // 1. Joint positions with safety (red) and activation (green) thresholds.
    let joint_levels: Vec<&&String> = set_based
        .iter()
        .filter(|n| record.thresholds[**n].joint.is_some())
        .collect();
    if !joint_levels.is_empty() {
        let panels: Vec<(String, Vec<f64>, &String)> = joint_levels
            .iter()
            .map(|name| {
                let joint = record.thresholds[**name].joint.clone().unwrap_or_default();
                let q = Series::col(record, &format!("q.{joint}"));
                (joint, q, **name)
            })
            .collect();
        paths.push(threshold_grid(
            record,
            &s.t,
            &out.join("joints.png"),
            &format!("{title}: joint positions, safety (red) and activation (green) thresholds, active (magenta)"),
            "q [rad]",
            2,
            &panels,
        )?);
    }

    // 2. Manipulability with its threshold.
    if let Some(w) = record
        .column("manipulability")
        .filter(|w| w.iter().any(|v| v.is_finite()))
    {
        let path = out.join("manipulability.png");
        let root = BitMapBackend::new(&path, (W, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let manip = set_based
            .iter()
            .find(|n| record.thresholds[**n].task == "manipulability");
        let (safety, activation, act) = match manip {
            Some(n) => {
                let th = &record.thresholds[*n];
                (
                    th.safety.clone(),
                    th.activation.clone(),
                    intervals(
                        &s.t,
                        &Series::col(record, &format!("active.{n}")),
                        record.dt,
                    ),
                )
            }
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        panel(
            &root,
            &format!("{title}: manipulability w = sqrt(det(J Jᵀ)), safety threshold (red)"),
            "w",
            &s.t,
            &w,
            &safety,
            &activation,
            &act,
            true,
        )?;
        root.present().map_err(e)?;
        paths.push(path.clone());
    }

    // 3. Distance tasks: the true closest distance (σ is its soft lower bound) against the
    // safety and activation thresholds.
    let distance_levels: Vec<&&String> = set_based
        .iter()
        .filter(|n| record.header.iter().any(|h| *h == format!("distance.{n}")))
        .collect();
    if !distance_levels.is_empty() {
        let panels: Vec<(String, Vec<f64>, &String)> = distance_levels
            .iter()
            .map(|name| {
                let d = Series::col(record, &format!("distance.{name}"));
                (
                    format!("{name} ({})", record.thresholds[**name].task),
                    d,
                    **name,
                )
            })
            .collect();
        paths.push(threshold_grid(
            record,
            &s.t,
            &out.join("distances.png"),
            &format!("{title}: closest distances, safety (red) and activation (green) thresholds, active (magenta)"),
            "distance [m]",
            1,
            &panels,
        )?);
    }

    // 4. Executed vs desired path: y–z and x–y projections.
    paths.push(path_plot(record, out, title)?);
    // 5. Activation timeline.
    if !set_based.is_empty() {
        paths.push(activation_plot(record, &s.t, out, title, &set_based)?);
    }
    Ok(paths)
}

/// The executed path against the desired one, y–z and x–y, at equal scales.
fn path_plot(record: &SimRecord, out: &Path, title: &str) -> Result<PathBuf> {
    let path = out.join("path.png");
    let root = BitMapBackend::new(&path, (W, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.titled(
        &format!("{title}: executed (blue) vs desired (red dashed) end-effector path"),
        ("sans-serif", 20),
    )
    .map_err(e)?;
    let panels = body.split_evenly((1, 2));
    for (area, (a, b)) in panels.iter().zip([("y", "z"), ("x", "y")]) {
        let da = Series::col(record, &format!("desired.{a}"));
        let db = Series::col(record, &format!("desired.{b}"));
        let xa = Series::col(record, &format!("actual.{a}"));
        let xb = Series::col(record, &format!("actual.{b}"));
        let (alo, ahi) = range(da.iter().chain(&xa).cloned());
        let (blo, bhi) = range(db.iter().chain(&xb).cloned());
        // Equal scales on both axes, so a square looks square.
        let span = (ahi - alo).max(bhi - blo);
        let (ac, bc) = (0.5 * (alo + ahi), 0.5 * (blo + bhi));
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(32)
            .y_label_area_size(64)
            .build_cartesian_2d(
                ac - span / 2.0..ac + span / 2.0,
                bc - span / 2.0..bc + span / 2.0,
            )
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(format!("{a} [m]"))
            .y_desc(format!("{b} [m]"))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(DashedLineSeries::new(
                da.iter().zip(&db).map(|(x, y)| (*x, *y)),
                6,
                4,
                SAFETY.stroke_width(2),
            ))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                xa.iter().zip(&xb).map(|(x, y)| (*x, *y)),
                BLUE.stroke_width(2),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    // The drawing areas borrow `path` until the end of the function.
    Ok(path.clone())
}

/// When each set-based task was active, one row per task.
fn activation_plot(
    record: &SimRecord,
    t: &[f64],
    out: &Path,
    title: &str,
    set_based: &[&String],
) -> Result<PathBuf> {
    let path = out.join("activation.png");
    let h = 60 + 34 * set_based.len() as u32;
    let root = BitMapBackend::new(&path, (W, h.max(160))).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
    let n = set_based.len();
    let labels: Vec<String> = set_based.iter().map(|s| s.to_string()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{title}: activation of the set-based tasks (magenta active, yellow inactive)"),
            ("sans-serif", 18),
        )
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(300)
        .build_cartesian_2d(0.0..t_end, 0.0..n as f64)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(n)
        .y_label_formatter(&|v| {
            let i = v.floor() as usize;
            labels
                .get(
                    n.saturating_sub(1)
                        .saturating_sub(i)
                        .min(n.saturating_sub(1)),
                )
                .cloned()
                .unwrap_or_default()
        })
        .x_desc("t [s]")
        .draw()
        .map_err(e)?;
    for (i, name) in set_based.iter().enumerate() {
        let row = (n - 1 - i) as f64;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, row + 0.15), (t_end, row + 0.85)],
                INACTIVE.filled(),
            )))
            .map_err(e)?;
        for (a, b) in intervals(
            t,
            &Series::col(record, &format!("active.{name}")),
            record.dt,
        ) {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, row + 0.15), (b, row + 0.85)],
                    ACTIVE.filled(),
                )))
                .map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    // The drawing areas borrow `path` until the end of the function.
    Ok(path.clone())
}

/// One joint over time in two runs of the same path, with its safety and activation
/// thresholds and its physical limit: the braking envelope's run (`braked`) against a plain
/// rate limit's (`plain`). Returns the file's path.
pub(crate) fn braking_comparison(
    braked: &SimRecord,
    plain: &SimRecord,
    joint: &str,
    (physical, safety, activation): (f64, f64, f64),
    path: &Path,
) -> Result<PathBuf> {
    fonts();
    let column = format!("q.{joint}");
    let t = Series::col(braked, "t");
    let (b, p) = (Series::col(braked, &column), Series::col(plain, &column));
    let tp = Series::col(plain, "t");
    // From shortly before either run first comes within 6 cm of the activation threshold to
    // 1.5 s after, between the physical limit and there: where the two part.
    let near = activation + 0.06;
    let first = |t: &[f64], y: &[f64]| {
        t.iter()
            .zip(y)
            .find(|(_, y)| **y <= near)
            .map_or(f64::INFINITY, |(t, _)| *t)
    };
    let t0 = (first(&t, &b).min(first(&tp, &p)) - 0.3).max(0.0);
    let t1 = t0 + 1.8;
    let window = |t: &[f64], y: &[f64]| -> Vec<(f64, f64)> {
        t.iter()
            .zip(y)
            .filter(|(t, _)| (t0..=t1).contains(*t))
            .map(|(t, y)| (*t, *y))
            .collect()
    };
    let (wb, wp) = (window(&t, &b), window(&tp, &p));
    let (lo, hi) = (physical - 0.01, near);
    let root = BitMapBackend::new(path, (W, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{joint}: the braking envelope against a plain rate limit (same path, a = 4 rad/s²)"),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(72)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(format!("{joint} [rad]"))
        .draw()
        .map_err(e)?;
    for (v, c, label) in [
        (physical, BLACK, "physical limit"),
        (safety, SAFETY, "safety threshold σ_s"),
        (activation, ACTIVATION, "activation threshold σ_a"),
    ] {
        chart
            .draw_series(DashedLineSeries::new(
                [(t0, v), (t1, v)],
                8,
                6,
                c.stroke_width(2),
            ))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .draw_series(LineSeries::new(wp, RGBColor(230, 120, 0).stroke_width(3)))
        .map_err(e)?
        .label("plain rate limit: passes σ_s")
        .legend(|(x, y)| {
            PathElement::new([(x, y), (x + 20, y)], RGBColor(230, 120, 0).stroke_width(3))
        });
    chart
        .draw_series(LineSeries::new(wb, BLUE.stroke_width(3)))
        .map_err(e)?
        .label("braking envelope: brakes before σ_a, holds σ_s")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(3)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(path.to_path_buf())
}
