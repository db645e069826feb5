//! Figures of an evaluation, as PNG and SVG (plotters): per scenario, the
//! distribution of debris visited for each planner (box plot with the mean
//! marked, like the study's figures 3–5); compute time per case per planner on a
//! log axis (figure 6); and a mission timeline of one case per planner.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::eval::report::first_seen;
use crate::eval::{CaseResult, SummaryRow, TraceRow};

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

fn init_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn perr<E: std::fmt::Display>(e: E) -> Error {
    Error::Other(format!("plot: {e}"))
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn box_series<
    DB: DrawingBackend,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
>(
    c: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    groups: &[(String, Vec<f64>)],
    fmt_x: &dyn Fn(&f64) -> String,
    y_label: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    c.configure_mesh()
        .x_labels(groups.len() * 2 + 1)
        .x_label_formatter(&fmt_x)
        .y_desc(y_label)
        .disable_x_mesh()
        .draw()
        .map_err(perr)?;
    for (i, (_, vals)) in groups.iter().enumerate() {
        let mut v: Vec<f64> = vals.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let x = i as f64;
        let col = COLORS[i % COLORS.len()];
        let (q1, q2, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
        let (mn, mx) = (v[0], v[v.len() - 1]);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        c.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.3, q1), (x + 0.3, q3)],
            col.mix(0.3).filled(),
        )))
        .map_err(perr)?;
        c.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.3, q1), (x + 0.3, q3)],
            col.stroke_width(2),
        )))
        .map_err(perr)?;
        c.draw_series(std::iter::once(PathElement::new(
            vec![(x - 0.3, q2), (x + 0.3, q2)],
            BLACK.stroke_width(2),
        )))
        .map_err(perr)?;
        for (a, b) in [(mn, q1), (q3, mx)] {
            c.draw_series(std::iter::once(PathElement::new(
                vec![(x, a), (x, b)],
                col.stroke_width(1),
            )))
            .map_err(perr)?;
        }
        for w in [mn, mx] {
            c.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.12, w), (x + 0.12, w)],
                col.stroke_width(1),
            )))
            .map_err(perr)?;
        }
        c.draw_series(std::iter::once(Cross::new(
            (x, mean),
            7,
            RED.stroke_width(2),
        )))
        .map_err(perr)?;
    }
    Ok(())
}

/// Draw a box plot of `groups` (label, values) on `root`.
fn draw_boxes<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_label: &str,
    groups: &[(String, Vec<f64>)],
    log_y: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(perr)?;
    let n = groups.len().max(1) as f64;
    let all: Vec<f64> = groups
        .iter()
        .flat_map(|g| g.1.iter().copied())
        .filter(|v| v.is_finite())
        .collect();
    let (mut lo, mut hi) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let labels: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    let fmt_x = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
            labels[i as usize].clone()
        } else {
            String::new()
        }
    };
    let mut chart = ChartBuilder::on(root);
    chart
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(70);
    if log_y {
        let lo = (lo * 0.5).max(1e-7);
        let hi = hi * 2.0;
        let mut c = chart
            .build_cartesian_2d(-0.5..n - 0.5, (lo..hi).log_scale())
            .map_err(perr)?;
        box_series(&mut c, groups, &fmt_x, y_label)?;
    } else {
        let pad = ((hi - lo) * 0.1).max(1.0);
        let mut c = chart
            .build_cartesian_2d(-0.5..n - 0.5, (lo - pad).max(0.0)..hi + pad)
            .map_err(perr)?;
        box_series(&mut c, groups, &fmt_x, y_label)?;
    }
    root.present().map_err(perr)?;
    Ok(())
}

macro_rules! draw_both {
    ($dir:expr, $stem:expr, $size:expr, |$root:ident| $body:expr) => {{
        init_font();
        std::fs::create_dir_all($dir).map_err(|e| Error::io($dir, e))?;
        {
            let png = $dir.join(format!("{}.png", $stem));
            let $root = BitMapBackend::new(&png, $size).into_drawing_area();
            $body?;
        }
        {
            let svg = $dir.join(format!("{}.svg", $stem));
            let $root = SVGBackend::new(&svg, $size).into_drawing_area();
            $body?;
        }
    }};
}

/// Write `visits_<scenario>.{png,svg}` for each scenario and `seconds_per_case.{png,svg}` under `dir/plots`.
///
/// # Errors
/// I/O or drawing errors.
pub fn write_all(dir: &Path, results: &[CaseResult]) -> Result<()> {
    let pdir = dir.join("plots");
    let scen = first_seen(results.iter().map(|r| r.scenario.as_str()));
    let plan = first_seen(results.iter().map(|r| r.planner.as_str()));
    for s in &scen {
        let groups: Vec<(String, Vec<f64>)> = plan
            .iter()
            .map(|p| {
                (
                    p.clone(),
                    results
                        .iter()
                        .filter(|r| &r.scenario == s && &r.planner == p)
                        .map(|r| r.visits as f64)
                        .collect(),
                )
            })
            .collect();
        let title = format!("Debris visited, {s} scenario (box: quartiles, x: mean)");
        draw_both!(
            &pdir,
            format!("visits_{s}"),
            (1280, 560),
            |root| draw_boxes(&root, &title, "debris visited", &groups, false)
        );
    }
    let groups: Vec<(String, Vec<f64>)> = plan
        .iter()
        .map(|p| {
            (
                p.clone(),
                results
                    .iter()
                    .filter(|r| &r.planner == p)
                    .map(|r| r.seconds.max(1e-7))
                    .collect(),
            )
        })
        .collect();
    draw_both!(&pdir, "seconds_per_case", (1280, 560), |root| draw_boxes(
        &root,
        "Compute time per case (all scenarios)",
        "seconds per case (log)",
        &groups,
        true
    ));
    Ok(())
}

/// Draw one case's mission timeline: debris visited and Δv left over mission time, refuels marked.
fn draw_timeline<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    series: &[(String, Vec<&TraceRow>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(perr)?;
    let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 * 11 / 20);
    let t_max = series
        .iter()
        .flat_map(|s| s.1.iter().map(|r| r.step.t_s / 3600.0))
        .fold(1.0f64, f64::max);
    let v_max = series
        .iter()
        .map(|s| s.1.iter().filter(|r| r.step.reward > 0.0).count())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let dv_max = series
        .iter()
        .flat_map(|s| s.1.iter().map(|r| r.step.dv_left_m_s))
        .fold(1.0f64, f64::max);
    let mut c1 = ChartBuilder::on(&top)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max * 1.02, 0.0..v_max + 1.0)
        .map_err(perr)?;
    c1.configure_mesh()
        .y_desc("debris visited")
        .draw()
        .map_err(perr)?;
    let mut c2 = ChartBuilder::on(&bottom)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max * 1.02, 0.0..dv_max * 1.05)
        .map_err(perr)?;
    c2.configure_mesh()
        .x_desc("mission time (h)")
        .y_desc("Δv left (m/s)")
        .draw()
        .map_err(perr)?;
    for (i, (label, rows)) in series.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        let mut pts = vec![(0.0, 0.0)];
        let mut dv = vec![];
        let mut visits = 0.0;
        for r in rows {
            let t = r.step.t_s / 3600.0;
            pts.push((t, visits));
            if r.step.reward > 0.0 {
                visits += 1.0;
            }
            pts.push((t, visits));
            dv.push((t, r.step.dv_left_m_s));
        }
        c1.draw_series(LineSeries::new(pts, col.stroke_width(2)))
            .map_err(perr)?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        c2.draw_series(LineSeries::new(dv.clone(), col.stroke_width(2)))
            .map_err(perr)?;
        let refuels: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.step.reward < 0.0)
            .map(|r| (r.step.t_s / 3600.0, r.step.dv_left_m_s))
            .collect();
        c2.draw_series(
            refuels
                .into_iter()
                .map(|p| TriangleMarker::new(p, 8, col.filled())),
        )
        .map_err(perr)?;
    }
    c1.configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(perr)?;
    root.present().map_err(perr)?;
    Ok(())
}

/// Write `timeline_<scenario>_<case>.{png,svg}` for the first case of each scenario in the trace.
///
/// # Errors
/// I/O or drawing errors.
pub fn write_timelines(dir: &Path, traces: &[TraceRow]) -> Result<()> {
    let pdir = dir.join("plots");
    for s in first_seen(traces.iter().map(|r| r.scenario.as_str())) {
        let Some(case) = traces
            .iter()
            .find(|r| r.scenario == s)
            .map(|r| r.case.clone())
        else {
            continue;
        };
        let plan = first_seen(
            traces
                .iter()
                .filter(|r| r.scenario == s)
                .map(|r| r.planner.as_str()),
        );
        let series: Vec<(String, Vec<&TraceRow>)> = plan
            .iter()
            .map(|p| {
                (
                    p.clone(),
                    traces
                        .iter()
                        .filter(|r| r.scenario == s && r.case == case && &r.planner == p)
                        .collect(),
                )
            })
            .collect();
        let title = format!("Mission timeline, {s}, {case} (triangles: refuels)");
        draw_both!(&pdir, format!("timeline_{s}_{case}"), (960, 640), |root| {
            draw_timeline(&root, &title, &series)
        });
    }
    Ok(())
}

/// One training run's learning curve: (environment step, mean debris visited) pairs.
pub type Curve = (String, Vec<(f64, f64)>);

/// Read `rollout/visits_mean` and `eval/visits_mean` against steps from a run's `metrics.csv`.
///
/// # Errors
/// I/O or a file without those columns.
pub fn read_curves(metrics_csv: &Path, label: &str) -> Result<Vec<Curve>> {
    let mut r = csv::Reader::from_path(metrics_csv)
        .map_err(|e| Error::Other(format!("{}: {e}", metrics_csv.display())))?;
    let h = r
        .headers()
        .map_err(|e| Error::Other(e.to_string()))?
        .clone();
    let col = |n: &str| {
        h.iter()
            .position(|x| x == n)
            .ok_or_else(|| Error::Other(format!("{}: no column {n}", metrics_csv.display())))
    };
    let (cs, cr, ce) = (
        col("step")?,
        col("rollout/visits_mean")?,
        col("eval/visits_mean")?,
    );
    let (mut roll, mut ev) = (Vec::new(), Vec::new());
    for rec in r.records() {
        let rec = rec.map_err(|e| Error::Other(e.to_string()))?;
        let num = |i: usize| rec.get(i).and_then(|s| s.parse::<f64>().ok());
        if let Some(s) = num(cs) {
            if let Some(v) = num(cr) {
                roll.push((s, v));
            }
            if let Some(v) = num(ce) {
                ev.push((s, v));
            }
        }
    }
    Ok(vec![
        (format!("{label} (training episodes)"), roll),
        (format!("{label} (held-out, deterministic)"), ev),
    ])
}

/// Plot mean debris visited against environment steps for several runs.
///
/// # Errors
/// I/O or drawing errors.
pub fn write_learning_curves(dir: &Path, stem: &str, curves: &[Curve]) -> Result<()> {
    let x_max = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0))
        .fold(1.0f64, f64::max);
    let y_max = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.1))
        .fold(1.0f64, f64::max);
    draw_both!(dir, stem, (960, 540), |root| {
        (|| -> Result<()> {
            root.fill(&WHITE).map_err(perr)?;
            let mut c = ChartBuilder::on(&root)
                .caption(
                    "Learning curves: mean debris visited per episode",
                    ("sans-serif", 22),
                )
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..x_max * 1.02, 0.0..y_max * 1.15)
                .map_err(perr)?;
            c.configure_mesh()
                .x_desc("environment steps")
                .y_desc("debris visited")
                .draw()
                .map_err(perr)?;
            for (i, (label, pts)) in curves.iter().enumerate() {
                let col = COLORS[(i / 2) % COLORS.len()];
                let style = if i % 2 == 0 {
                    col.mix(0.6).stroke_width(1)
                } else {
                    col.stroke_width(3)
                };
                c.draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(perr)?
                    .label(label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
            c.configure_series_labels()
                .border_style(BLACK)
                .background_style(WHITE.mix(0.8))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(perr)?;
            root.present().map_err(perr)?;
            Ok(())
        })()
    });
    Ok(())
}

/// A planner label without its budget and batching parameters: the configurations of one
/// curve of the quality-against-compute plot share it. The budget is `polish` where the label
/// has one (a beam of one width, polished for longer and longer), else `width` and `sims`.
pub fn curve_key(label: &str) -> String {
    let Some((name, params)) = label.split_once(':') else {
        return label.to_string();
    };
    let budgets: &[&str] = if params.split(',').any(|p| p.starts_with("polish=")) {
        &["polish=", "batch="]
    } else {
        &["width=", "sims=", "batch="]
    };
    let kept: Vec<&str> = params
        .split(',')
        .filter(|p| !budgets.iter().any(|b| p.starts_with(b)))
        .collect();
    if kept.is_empty() {
        name.to_string()
    } else {
        format!("{name}:{}", kept.join(","))
    }
}

/// The configurations of `rows` that no other beats: none with at most the median seconds per
/// case and at least the mean visits, one of them strictly. Sorted by seconds.
pub fn pareto_front(rows: &[&SummaryRow]) -> Vec<usize> {
    let mut front: Vec<usize> = (0..rows.len())
        .filter(|&i| {
            let a = rows[i];
            !rows.iter().any(|b| {
                b.seconds_median <= a.seconds_median
                    && b.visits_mean >= a.visits_mean
                    && (b.seconds_median < a.seconds_median || b.visits_mean > a.visits_mean)
            })
        })
        .collect();
    front.sort_by(|&i, &j| rows[i].seconds_median.total_cmp(&rows[j].seconds_median));
    front
}

fn draw_quality<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    rows: &[&SummaryRow],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(perr)?;
    let secs = rows.iter().map(|r| r.seconds_median.max(1e-7));
    let (lo, hi) = secs.fold((f64::INFINITY, 0.0f64), |(a, b), s| (a.min(s), b.max(s)));
    let vis = rows.iter().map(|r| r.visits_mean);
    let (vlo, vhi) = vis.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let mut c = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .right_y_label_area_size(10)
        .build_cartesian_2d(
            (lo / 3.0..hi * 3.0).log_scale(),
            (vlo - 1.0).floor()..(vhi + 1.0).ceil(),
        )
        .map_err(perr)?;
    c.configure_mesh()
        .x_desc("median seconds per case (log, one thread)")
        .y_desc("mean debris visited")
        .draw()
        .map_err(perr)?;
    let front = pareto_front(rows);
    let pts: Vec<(f64, f64)> = front
        .iter()
        .map(|&i| (rows[i].seconds_median.max(1e-7), rows[i].visits_mean))
        .collect();
    let mut steps = Vec::new();
    for (k, p) in pts.iter().enumerate() {
        if k > 0 {
            steps.push((p.0, pts[k - 1].1));
        }
        steps.push(*p);
    }
    c.draw_series(LineSeries::new(steps, BLACK.mix(0.5).stroke_width(2)))
        .map_err(perr)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    // one colour per planner family (the name before ':'); configurations that differ only in
    // their budget (width, sims, or polish) or batching are joined into one curve
    let fams = first_seen(
        rows.iter()
            .map(|r| r.planner.split(':').next().unwrap_or("")),
    );
    let keys: Vec<String> = rows.iter().map(|r| curve_key(&r.planner)).collect();
    for key in first_seen(keys.iter().map(String::as_str)) {
        let mut pts: Vec<(f64, f64)> = rows
            .iter()
            .zip(&keys)
            .filter(|(_, k)| **k == key)
            .map(|(r, _)| (r.seconds_median.max(1e-7), r.visits_mean))
            .collect();
        if pts.len() < 2 {
            continue;
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let fam = key.split(':').next().unwrap_or("");
        let col = COLORS[fams.iter().position(|f| f == fam).unwrap_or(0) % COLORS.len()];
        c.draw_series(LineSeries::new(pts, col.mix(0.6).stroke_width(1)))
            .map_err(perr)?;
    }
    for (i, r) in rows.iter().enumerate() {
        let fam = r.planner.split(':').next().unwrap_or("");
        let col = COLORS[fams.iter().position(|f| f == fam).unwrap_or(0) % COLORS.len()];
        let p = (r.seconds_median.max(1e-7), r.visits_mean);
        let size = if front.contains(&i) { 7 } else { 5 };
        c.draw_series(std::iter::once(Circle::new(p, size, col.filled())))
            .map_err(perr)?;
        c.draw_series(std::iter::once(Text::new(
            r.planner.clone(),
            p,
            ("sans-serif", 11).into_font().color(&col.mix(0.9)),
        )))
        .map_err(perr)?;
    }
    c.configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(perr)?;
    root.present().map_err(perr)?;
    Ok(())
}

/// Write `quality_<scenario>.{png,svg}` under `dir/plots`: mean visits against median seconds per
/// case (log axis), one point per planner configuration, budgets of one configuration joined
/// into a curve ([`curve_key`]), with the Pareto front drawn.
///
/// # Errors
/// I/O or drawing errors.
pub fn write_quality_vs_compute(dir: &Path, summary: &[SummaryRow]) -> Result<()> {
    let pdir = dir.join("plots");
    let scen = first_seen(summary.iter().map(|r| r.scenario.as_str()));
    for s in &scen {
        let rows: Vec<&SummaryRow> = summary.iter().filter(|r| &r.scenario == s).collect();
        let title = format!("Quality against compute, {s} scenario");
        draw_both!(&pdir, format!("quality_{s}"), (1280, 720), |root| {
            draw_quality(&root, &title, &rows)
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(planner: &str, secs: f64, visits: f64) -> SummaryRow {
        SummaryRow {
            scenario: "nominal".into(),
            planner: planner.into(),
            cases: 1,
            visits_min: 0,
            visits_max: 0,
            visits_mean: visits,
            visits_std: 0.0,
            refuels_mean: 0.0,
            dv_used_mean_m_s: 0.0,
            time_used_mean_h: 0.0,
            seconds_mean: secs,
            seconds_median: secs,
            invalid_actions: 0,
            gap_visits: None,
            gap_pct: None,
        }
    }

    #[test]
    fn pareto_front_by_hand() {
        let rows = [
            row("a", 1.0, 20.0),
            row("b", 0.1, 18.0),
            row("c", 2.0, 19.0), // slower and worse than a
            row("d", 0.1, 17.0), // as fast as b, worse
            row("e", 5.0, 25.0),
        ];
        let refs: Vec<&SummaryRow> = rows.iter().collect();
        assert_eq!(pareto_front(&refs), [1, 0, 4]);
    }

    #[test]
    fn curve_keys_drop_only_budgets() {
        assert_eq!(curve_key("beam:width=64,top_k=8"), "beam:top_k=8");
        assert_eq!(curve_key("beam:top_k=8"), "beam:top_k=8");
        assert_eq!(
            curve_key("puct:policy=x,sims=400,c=0.5,batch=16"),
            "puct:policy=x,c=0.5"
        );
        assert_eq!(curve_key("beam:width=4"), "beam");
        assert_eq!(curve_key("greedy-ratio"), "greedy-ratio");
        // a polished beam's budget is its polish, at its width
        assert_eq!(
            curve_key("beam:width=4,top_k=8,polish=100000"),
            "beam:width=4,top_k=8"
        );
        assert_eq!(
            curve_key("beam:width=4,polish=50000,kick=5"),
            "beam:width=4,kick=5"
        );
    }
}
