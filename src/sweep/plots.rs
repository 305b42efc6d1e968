//! The figures and `report.html` of a sweep: one box plot per run-level metric (a box per group:
//! quartiles, median, whiskers at the 5th and 95th percentiles, every run as a dot, the mean
//! with its 95 % CI beside it), the rates with their Wilson intervals, and a self-contained page
//! with the tables, the worst cases and the figures.

use std::fmt::Write as _;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::report::{self, GroupStats, MetricStats, SweepReport, TimingReport};
use super::stats::quantile_sorted;
use super::{CaseLine, GroupId};
use crate::plot::report::{esc, figures, page};
use crate::plot::{ensure_font, render, DrawCtx, Figure, PlotError, Written, FONT, ROBOT_COLORS};

/// Short x-axis labels of the groups: the grid values and the variant, with the scenario when
/// the sweep has more than one.
fn short_labels(groups: &[GroupId]) -> Vec<String> {
    let many = groups.windows(2).any(|w| w[0].file != w[1].file);
    groups
        .iter()
        .map(|g| {
            let mut parts: Vec<String> = Vec::new();
            if many {
                parts.push(g.scenario.clone());
            }
            parts.extend(g.variant.clone());
            parts.extend(g.grid.iter().map(|v| v.value.clone()));
            match parts.is_empty() {
                true => g.scenario.clone(),
                false => parts.join(" · "),
            }
        })
        .collect()
}

/// The x axis of the grid-point figures in words: which grid paths the labels' values are.
fn axis_words(groups: &[GroupId]) -> String {
    match groups.first() {
        Some(g) if !g.grid.is_empty() => format!(
            " Groups: {}{}.",
            if g.variant.is_some() {
                "variant · "
            } else {
                ""
            },
            g.grid
                .iter()
                .map(|v| v.path.as_str())
                .collect::<Vec<_>>()
                .join(" · ")
        ),
        _ => String::new(),
    }
}

fn fig_width(groups: usize) -> u32 {
    (160 + 120 * groups as u32).clamp(800, 2400)
}

/// One group's values of a metric and its statistics.
struct BoxGroup {
    label: String,
    values: Vec<f64>,
    stats: Option<MetricStats>,
}

/// Box plots of one metric, a box per group.
struct Boxes {
    metric: String,
    caption: String,
    groups: Vec<BoxGroup>,
}

/// The group labels under the plot area, at their boxes, rotated when they are long.
fn draw_labels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    at_px: &[(i32, i32)],
    labels: &[String],
) -> Result<(), String> {
    let long = labels.iter().any(|l| l.chars().count() > 14);
    for ((x, y), label) in at_px.iter().zip(labels) {
        let style = TextStyle::from((FONT, 14).into_font()).color(&BLACK);
        if long {
            let style = style.transform(FontTransform::Rotate90).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Left,
                    plotters::style::text_anchor::VPos::Center,
                ),
            );
            root.draw_text(label, &style, (*x, y + 6)).d()?;
        } else {
            let style = style.pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ));
            root.draw_text(label, &style, (*x, y + 6)).d()?;
        }
    }
    Ok(())
}

/// Room under the plot area for the labels, px.
fn label_room(labels: &[String]) -> u32 {
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    if longest > 14 {
        (longest * 8 + 20).min(260)
    } else {
        40
    }
}

/// A y range around `values`, padded by 8 %.
fn y_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-9 + lo.abs() * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

impl Figure for Boxes {
    fn name(&self) -> String {
        format!("box_{}", self.metric)
    }
    fn caption(&self) -> String {
        self.caption.clone()
    }
    fn size_px(&self) -> (u32, u32) {
        let labels: Vec<String> = self.groups.iter().map(|g| g.label.clone()).collect();
        (fig_width(self.groups.len()), 460 + label_room(&labels))
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let labels: Vec<String> = self.groups.iter().map(|g| g.label.clone()).collect();
        let n = self.groups.len().max(1) as f64;
        let (y0, y1) = y_range(self.groups.iter().flat_map(|g| {
            let ci = g
                .stats
                .as_ref()
                .and_then(|s| s.ci95)
                .unwrap_or([f64::NAN; 2]);
            g.values
                .iter()
                .copied()
                .chain(ci.into_iter().filter(|v| v.is_finite()))
        }));
        let mut chart = ChartBuilder::on(root)
            .caption(&self.metric, (FONT, 22))
            .margin(15)
            .x_label_area_size(label_room(&labels))
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..n - 0.5, y0..y1)
            .d()?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(self.metric.as_str())
            .label_style((FONT, 14))
            .y_max_light_lines(2)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .d()?;
        let blue = ROBOT_COLORS[0];
        let red = ROBOT_COLORS[1];
        for (k, g) in self.groups.iter().enumerate() {
            let x = k as f64;
            let mut sorted = g.values.clone();
            sorted.sort_by(f64::total_cmp);
            let q = |p: f64| quantile_sorted(&sorted, p);
            if let (Some(q1), Some(med), Some(q3), Some(p5), Some(p95)) =
                (q(0.25), q(0.5), q(0.75), q(0.05), q(0.95))
            {
                let w = 0.28;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - w, q1), (x + w, q3)],
                        blue.mix(0.18).filled(),
                    )))
                    .d()?;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - w, q1), (x + w, q3)],
                        blue.stroke_width(2),
                    )))
                    .d()?;
                let line = |pts: Vec<(f64, f64)>, s: ShapeStyle| PathElement::new(pts, s);
                chart
                    .draw_series([
                        line(vec![(x - w, med), (x + w, med)], blue.stroke_width(3)),
                        line(vec![(x, q3), (x, p95)], blue.stroke_width(1)),
                        line(vec![(x, q1), (x, p5)], blue.stroke_width(1)),
                        line(
                            vec![(x - w / 2.0, p95), (x + w / 2.0, p95)],
                            blue.stroke_width(1),
                        ),
                        line(
                            vec![(x - w / 2.0, p5), (x + w / 2.0, p5)],
                            blue.stroke_width(1),
                        ),
                    ])
                    .d()?;
            }
            // Every run, spread sideways by a fixed (golden-ratio) sequence: no randomness.
            chart
                .draw_series(g.values.iter().enumerate().map(|(i, v)| {
                    let jitter = ((i as f64 * 0.618_034) % 1.0 - 0.5) * 0.36;
                    Circle::new((x + jitter, *v), 3, BLACK.mix(0.55).filled())
                }))
                .d()?;
            if let Some(s) = &g.stats {
                if let Some(m) = s.mean {
                    let xm = x + 0.38;
                    if let Some([lo, hi]) = s.ci95 {
                        chart
                            .draw_series(std::iter::once(PathElement::new(
                                vec![(xm, lo), (xm, hi)],
                                red.stroke_width(2),
                            )))
                            .d()?;
                    }
                    chart
                        .draw_series(std::iter::once(TriangleMarker::new(
                            (xm, m),
                            6,
                            red.filled(),
                        )))
                        .d()?;
                }
            }
        }
        let at: Vec<(i32, i32)> = (0..self.groups.len())
            .map(|k| chart.backend_coord(&(k as f64, y0)))
            .collect();
        draw_labels(root, &at, &labels)
    }
}

/// The collision-free and `[assert]` pass rates per group with their Wilson intervals.
struct Rates<'a> {
    groups: &'a [GroupStats],
    labels: Vec<String>,
    caption: String,
}

impl Figure for Rates<'_> {
    fn name(&self) -> String {
        "rates".to_string()
    }
    fn caption(&self) -> String {
        self.caption.clone()
    }
    fn size_px(&self) -> (u32, u32) {
        (fig_width(self.groups.len()), 440 + label_room(&self.labels))
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let n = self.groups.len().max(1) as f64;
        let mut chart = ChartBuilder::on(root)
            .caption("success rates (Wilson 95 % intervals)", (FONT, 22))
            .margin(15)
            .x_label_area_size(label_room(&self.labels))
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..n - 0.5, -0.02..1.25)
            .d()?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc("rate")
            .label_style((FONT, 14))
            .y_max_light_lines(2)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .d()?;
        for (r, (name, colour, dx)) in [
            ("collision_free", ROBOT_COLORS[0], -0.12),
            ("assert_pass", ROBOT_COLORS[2], 0.12),
        ]
        .into_iter()
        .enumerate()
        {
            let points: Vec<(f64, f64, [f64; 2])> = self
                .groups
                .iter()
                .enumerate()
                .filter_map(|(k, g)| {
                    let rate = g.rate(name)?;
                    Some((k as f64 + dx, rate.value?, rate.ci95?))
                })
                .collect();
            for (x, _, [lo, hi]) in &points {
                let cap = |y: f64| {
                    PathElement::new(vec![(x - 0.04, y), (x + 0.04, y)], colour.stroke_width(2))
                };
                chart
                    .draw_series([
                        PathElement::new(vec![(*x, *lo), (*x, *hi)], colour.stroke_width(2)),
                        cap(*lo),
                        cap(*hi),
                    ])
                    .d()?;
            }
            let series = chart
                .draw_series(
                    points
                        .iter()
                        .map(|(x, v, _)| Circle::new((*x, *v), 5, colour.filled())),
                )
                .d()?;
            let label = ["collision-free", "[assert] pass"][r];
            series
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 8, y), 5, colour.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .d()?;
        let at: Vec<(i32, i32)> = (0..self.groups.len())
            .map(|k| chart.backend_coord(&(k as f64, 0.0)))
            .collect();
        draw_labels(root, &at, &self.labels)
    }
}

/// The box plots worth drawing: the run-level metrics (not the per-robot ones) and the QP p99.
fn box_figures(
    sweep: &SweepReport,
    timing: &TimingReport,
    lines: &[CaseLine],
    labels: &[String],
) -> Vec<Boxes> {
    let mut names: Vec<String> = Vec::new();
    for g in &sweep.groups {
        for m in &g.metrics {
            if !m.metric.starts_with("robots.") && m.n > 0 && !names.contains(&m.metric) {
                names.push(m.metric.clone());
            }
        }
    }
    let timing_names = ["qp_p99_us", "wall_time_s"];
    let words = sweep
        .groups
        .iter()
        .map(|g| g.id.clone())
        .collect::<Vec<_>>();
    let axis = axis_words(&words);
    let mut out = Vec::new();
    for (name, wall) in names
        .iter()
        .map(|n| (n.as_str(), false))
        .chain(timing_names.iter().map(|n| (*n, true)))
    {
        let groups: Vec<BoxGroup> = sweep
            .groups
            .iter()
            .zip(&timing.groups)
            .enumerate()
            .map(|(k, (g, t))| {
                let values = lines
                    .iter()
                    .filter(|l| l.group == g.id)
                    .filter_map(|l| {
                        report::metric_values(l, wall)
                            .into_iter()
                            .find(|(n, _)| n == name)
                            .and_then(|(_, v)| v)
                    })
                    .collect();
                let stats = if wall {
                    t.metrics.iter().find(|m| m.metric == name)
                } else {
                    g.metric(name)
                };
                BoxGroup {
                    label: labels[k].clone(),
                    values,
                    stats: stats.cloned(),
                }
            })
            .collect();
        if groups.iter().all(|g| g.values.is_empty()) {
            continue;
        }
        let clock = if wall {
            " Wall-clock: differs between runs."
        } else {
            ""
        };
        out.push(Boxes {
            metric: name.to_string(),
            caption: format!(
                "{name} per group: box from the 25th to the 75th percentile with the median, \
                 whiskers at the 5th and 95th, every run as a dot; red: the mean and its 95 % \
                 confidence interval (t).{axis}{clock}"
            ),
            groups,
        });
    }
    out
}

fn cell(v: Option<f64>) -> String {
    match v {
        None => "–".to_string(),
        Some(f) if f == 0.0 || f.abs() >= 1000.0 => format!("{f:.0}"),
        Some(f) if f.abs() >= 1.0 => format!("{f:.3}"),
        Some(f) => format!("{f:.4}"),
    }
}

fn interval(ci: Option<[f64; 2]>) -> String {
    ci.map_or("–".to_string(), |[a, b]| {
        format!("[{}, {}]", cell(Some(a)), cell(Some(b)))
    })
}

fn metric_table(out: &mut String, title: &str, groups: &[(String, &[MetricStats])]) {
    let _ = write!(out, "<h2>{}</h2>", esc(title));
    out.push_str(
        "<table><tr><th>group</th><th>metric</th><th>n</th><th>no value</th><th>mean</th>\
         <th>95 % CI</th><th>sd</th><th>median</th><th>p5</th><th>p95</th><th>worst</th>\
         <th>worst case (seed)</th></tr>",
    );
    for (label, metrics) in groups {
        for m in *metrics {
            let worst = m.worst.as_ref().map_or("–".to_string(), |w| {
                let replay = w
                    .replay
                    .as_ref()
                    .map_or(String::new(), |r| format!("<br><code>{}</code>", esc(r)));
                format!("{} (seed {}){replay}", esc(&w.key), w.seed)
            });
            let _ =
                write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{worst}</td></tr>",
                esc(label),
                esc(&m.metric),
                m.n,
                m.missing,
                cell(m.mean),
                interval(m.ci95),
                cell(m.sd),
                cell(m.median),
                cell(m.p5),
                cell(m.p95),
                m.worst.as_ref().map_or("never".to_string(), |w| cell(w.value)),
            );
        }
    }
    out.push_str("</table>");
}

/// Write `plots/` (box plots and rates, PNG and SVG) and `report.html` into `out`.
pub(super) fn write(
    out: &Path,
    sweep: &SweepReport,
    timing: &TimingReport,
    lines: &[CaseLine],
) -> Result<(), PlotError> {
    ensure_font()?;
    let plots = out.join("plots");
    crate::output::create_dir(&plots)?;
    let ids: Vec<GroupId> = sweep.groups.iter().map(|g| g.id.clone()).collect();
    let labels = short_labels(&ids);
    let mut written: Vec<Written> = Vec::new();
    if !sweep.groups.is_empty() {
        written.push(render(
            &Rates {
                groups: &sweep.groups,
                labels: labels.clone(),
                caption: format!(
                    "Collision-free rate (no contact of any pair at any physics step) and \
                     [assert] pass rate per group, with Wilson 95 % intervals.{}",
                    axis_words(&ids)
                ),
            },
            &plots,
        )?);
    }
    for b in box_figures(sweep, timing, lines, &labels) {
        written.push(render(&b, &plots)?);
    }

    let mut b = String::new();
    let _ = write!(b, "<h1>shoal sweep</h1>");
    let _ = write!(
        b,
        "<p><code>shoal sweep {}</code></p><p>{} of {} cases finished; {} groups; {:.1} s of \
         case time.</p>",
        esc(&sweep.spec.args().join(" ")),
        sweep.done,
        sweep.cases,
        sweep.groups.len(),
        timing.case_time_s
    );
    b.push_str("<h2>Rates</h2><table><tr><th>group</th><th>runs</th>");
    let rate_names = ["complete", "collision_free", "assert_pass", "goal_reached"];
    for r in rate_names {
        let _ = write!(b, "<th>{r}</th>");
    }
    b.push_str("</tr>");
    for g in &sweep.groups {
        let _ = write!(
            b,
            "<tr><td>{}</td><td>{}/{}</td>",
            esc(&g.id.label()),
            g.done,
            g.cases
        );
        for r in rate_names {
            let text = g.rate(r).map_or("–".to_string(), |r| {
                format!(
                    "{}/{} = {} {}",
                    r.successes,
                    r.trials,
                    cell(r.value),
                    interval(r.ci95)
                )
            });
            let _ = write!(b, "<td>{text}</td>");
        }
        b.push_str("</tr>");
    }
    b.push_str("</table><p>Intervals: Wilson score, 95 %.</p>");
    let det: Vec<(String, &[MetricStats])> = sweep
        .groups
        .iter()
        .map(|g| (g.id.label(), g.metrics.as_slice()))
        .collect();
    metric_table(&mut b, "Metrics per run", &det);
    let wall: Vec<(String, &[MetricStats])> = timing
        .groups
        .iter()
        .map(|g| (g.id.label(), g.metrics.as_slice()))
        .collect();
    metric_table(
        &mut b,
        "Wall-clock (timing.json: differs between runs)",
        &wall,
    );
    b.push_str(
        "<p>The worst case of each metric is in <code>worst/&lt;case&gt;/</code> (its resolved \
         scenario and <code>replay.sh</code>), run from the sweep folder.</p><h2>Figures</h2>",
    );
    figures(&mut b, &written)?;
    let html = out.join("report.html");
    Ok(crate::output::write_atomic(
        &html,
        page("shoal sweep", &b).as_bytes(),
    )?)
}
