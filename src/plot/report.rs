//! `report.html`: one self-contained page (images as base64 data URIs, no scripts).

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;

use super::data::RunData;
use super::{PlotError, Written};
use crate::metrics::{PairSummary, RobotSummary};
use crate::summary::{Summary, VariantsSummary};

const STYLE: &str = "body{font-family:sans-serif;max-width:1060px;margin:2em auto;color:#222}\
h1{font-size:1.6em}h2{font-size:1.25em;border-bottom:1px solid #ccc;margin-top:1.6em}\
table{border-collapse:collapse;margin:0.6em 0;font-size:0.9em}\
td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eef}\
td:first-child,th:first-child{text-align:left}figure{margin:1em 0}\
figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:0.9em;color:#444}\
.kv td{text-align:left}";

/// HTML-escape text.
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

pub(crate) fn data_uri(path: &Path, mime: &str) -> Result<String, PlotError> {
    let bytes = std::fs::read(path).map_err(|source| PlotError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(format!(
        "data:{mime};base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    ))
}

/// One table cell, formatted as the report prints numbers.
enum Cell {
    /// A count.
    Int(u64),
    /// A measured value.
    Num(f64),
    /// Text (escaped when written).
    Text(String),
    /// Not measured.
    None,
}

impl Cell {
    fn opt(v: Option<f64>) -> Self {
        v.map_or(Cell::None, Cell::Num)
    }

    fn html(&self) -> String {
        match self {
            Cell::None => "–".to_string(),
            Cell::Int(u) => u.to_string(),
            Cell::Num(f) if !f.is_finite() => f.to_string(),
            Cell::Num(f) if f.abs() >= 1000.0 || *f == 0.0 => format!("{f:.0}"),
            Cell::Num(f) if f.abs() >= 1.0 => format!("{f:.3}"),
            Cell::Num(f) => format!("{f:.4}"),
            Cell::Text(s) => esc(s),
        }
    }
}

/// A column: its header and how a row gives its cell.
type Col<T> = (&'static str, fn(&T) -> Cell);

/// A table with one row per element of `rows` (each tagged with `prefix`'s value, if any).
fn table<T>(out: &mut String, rows: &[(Option<&str>, &T)], cols: &[Col<T>], prefix: Option<&str>) {
    out.push_str("<table><tr>");
    if let Some(p) = prefix {
        let _ = write!(out, "<th>{}</th>", esc(p));
    }
    for (h, _) in cols {
        let _ = write!(out, "<th>{}</th>", esc(h));
    }
    out.push_str("</tr>");
    for (tag, r) in rows {
        out.push_str("<tr>");
        if prefix.is_some() {
            let _ = write!(out, "<td>{}</td>", esc(tag.unwrap_or("")));
        }
        for (_, cell) in cols {
            let _ = write!(out, "<td>{}</td>", cell(r).html());
        }
        out.push_str("</tr>");
    }
    out.push_str("</table>");
}

const ROBOT_COLS: &[Col<RobotSummary>] = &[
    ("robot", |r| Cell::Text(r.id.clone())),
    ("RMSE (m)", |r| Cell::Num(r.tracking_rmse_m)),
    ("MSE x (m²)", |r| Cell::Num(r.tracking_mse_m2.x)),
    ("MSE y (m²)", |r| Cell::Num(r.tracking_mse_m2.y)),
    ("MSE z (m²)", |r| Cell::Num(r.tracking_mse_m2.z)),
    ("path (m)", |r| Cell::Num(r.path_length_m)),
    ("ref. path (m)", |r| Cell::Num(r.reference_length_m)),
    ("excess", |r| Cell::opt(r.path_excess_ratio)),
    ("to goal (s)", |r| Cell::opt(r.time_to_goal_s)),
    ("first entry (s)", |r| Cell::opt(r.first_goal_entry_s)),
    ("final error (m)", |r| Cell::Num(r.final_error_m)),
    ("hold path (m)", |r| Cell::Num(r.hold_path_m)),
    ("hold error (m)", |r| Cell::opt(r.hold_error_m)),
    ("effort (N s)", |r| Cell::Num(r.control_effort_ns)),
    ("max |τ| (N)", |r| Cell::Num(r.max_abs_tau_n)),
    ("max |Δτ| (N)", |r| Cell::Num(r.max_abs_dtau_n)),
    ("RMS Δτ (N)", |r| Cell::Num(r.rms_dtau_n)),
    ("saturated", |r| Cell::Int(r.saturated_steps)),
    ("QP solves", |r| Cell::Int(r.qp.solves)),
    ("QP fails", |r| Cell::Int(r.qp.failures)),
    ("QP p50 (µs)", |r| Cell::opt(r.qp.p50_us)),
];

const PAIR_COLS: &[Col<PairSummary>] = &[
    ("a", |p| Cell::Text(p.a.clone())),
    ("b", |p| Cell::Text(p.b.clone())),
    ("kind", |p| Cell::Text(p.kind.as_str().to_string())),
    ("min distance (m)", |p| Cell::Num(p.min_distance_m)),
    ("min clearance (m)", |p| Cell::Num(p.min_clearance_m)),
    ("at (s)", |p| Cell::Num(p.t_min_s)),
    ("contacts", |p| Cell::Int(p.contacts)),
];

const RUN_COLS: &[Col<Summary>] = &[
    ("status", |s| Cell::Text(s.status.as_str().to_string())),
    ("sim time (s)", |s| Cell::Num(s.sim_time_s)),
    ("control steps", |s| Cell::Int(s.control_steps)),
    ("contacts", |s| Cell::Int(s.contacts)),
    ("wall contacts", |s| Cell::Int(s.wall_contacts)),
    ("min clearance (m)", |s| Cell::opt(s.min_clearance_m)),
    ("tracker recall", |s| Cell::opt(s.tracker.map(|t| t.recall))),
    ("tracker RMSE (m)", |s| {
        Cell::opt(s.tracker.map(|t| t.rmse_m))
    }),
    ("wall time (s)", |s| Cell::Num(s.wall_time_s)),
];

/// The most camera frames a report shows.
pub(crate) const MAX_REPORT_FRAMES: usize = 4;

fn scenario_block(out: &mut String, data: &RunData) {
    let s = data.model.scenario();
    let pool = match s.pool.bounds() {
        Some(b) => format!(
            "pool {:.2} × {:.2} × {:.2} m",
            b.length_m, b.width_m, b.depth_m
        ),
        None => "open water".to_string(),
    };
    let rows = [
        ("name", esc(&s.name)),
        ("description", esc(&s.description)),
        ("seed", s.seed.to_string()),
        ("duration", format!("{} s", s.duration_s)),
        (
            "steps",
            format!(
                "physics {} s, control {} s",
                s.physics_dt_s, s.control_period_s
            ),
        ),
        ("water", pool),
        (
            "bodies",
            format!("{} robots, {} obstacles", s.robots.len(), s.obstacles.len()),
        ),
        ("controller", esc(s.controller.kind.as_str())),
        (
            "sensing",
            esc(&match &data.summary.camera_renderer {
                Some(r) => format!("{}, frames by {r}", s.sensing.mode.as_str()),
                None => s.sensing.mode.as_str().to_string(),
            }),
        ),
        (
            "formation",
            if s.formation.is_some() {
                "yes".to_string()
            } else {
                "no".to_string()
            },
        ),
    ];
    out.push_str("<table class=\"kv\">");
    for (k, v) in rows {
        let _ = write!(out, "<tr><th>{k}</th><td>{v}</td></tr>");
    }
    out.push_str("</table>");
}

pub(crate) fn figures(out: &mut String, written: &[Written]) -> Result<(), PlotError> {
    for w in written {
        let _ = write!(
            out,
            "<figure><img alt=\"{}\" src=\"{}\"><figcaption>{}</figcaption></figure>",
            esc(&w.png.file_name().unwrap_or_default().to_string_lossy()),
            data_uri(&w.png, "image/png")?,
            esc(&w.caption)
        );
    }
    Ok(())
}

fn animation(out: &mut String, gif: &Path) -> Result<(), PlotError> {
    if gif.exists() {
        let _ = write!(
            out,
            "<h2>Animation</h2><figure><img alt=\"run.gif\" src=\"{}\"><figcaption>Top view over \
             time: bodies with their avoidance radii and trails.</figcaption></figure>",
            data_uri(gif, "image/gif")?
        );
    }
    Ok(())
}

/// Up to [`MAX_REPORT_FRAMES`] of the run's camera frames (`frames/images/`), spread evenly
/// from the first to the last.
fn camera_frames(out: &mut String, run_dir: &Path) -> Result<(), PlotError> {
    let images = run_dir.join("frames").join("images");
    let Ok(entries) = std::fs::read_dir(&images) else {
        return Ok(());
    };
    let mut files: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Ok(());
    }
    let n = files.len();
    let shown = n.min(MAX_REPORT_FRAMES);
    // Evenly from the first to the last; distinct, as shown ≤ n.
    let picks = (0..shown).map(|k| k * (n - 1) / (shown - 1).max(1));
    out.push_str("<h2>Camera frames</h2>");
    for i in picks {
        let name = files[i]
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let _ = write!(
            out,
            "<figure><img alt=\"{}\" src=\"{}\"><figcaption>UAV camera frame {} (labels in \
             frames/labels, frames/gt and frames/coco.json).</figcaption></figure>",
            esc(&name),
            data_uri(&files[i], "image/png")?,
            esc(name.trim_end_matches(".png"))
        );
    }
    Ok(())
}

/// A whole self-contained page: `title` and `body` (HTML) in the reports' style.
pub(crate) fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\
         <style>{STYLE}</style></head><body>{body}</body></html>\n",
        esc(title)
    )
}

/// The report of one run.
pub(crate) fn write_single(
    data: &RunData,
    written: &[Written],
    gif: &Path,
    path: &Path,
) -> Result<(), PlotError> {
    let mut b = String::new();
    let name = data.model.name();
    let _ = write!(b, "<h1>shoal run: {}</h1>", esc(name));
    b.push_str("<h2>Scenario</h2>");
    scenario_block(&mut b, data);
    let s = &data.summary;
    b.push_str("<h2>Run</h2>");
    table(&mut b, &[(None, s)], RUN_COLS, None);
    b.push_str("<h2>Robots</h2>");
    let robots: Vec<_> = s.robots.iter().map(|r| (None, r)).collect();
    table(&mut b, &robots, ROBOT_COLS, None);
    if !s.pairs.is_empty() {
        b.push_str("<h2>Pairs</h2>");
        let pairs: Vec<_> = s.pairs.iter().map(|p| (None, p)).collect();
        table(&mut b, &pairs, PAIR_COLS, None);
    }
    b.push_str("<h2>Figures</h2>");
    figures(&mut b, written)?;
    animation(&mut b, gif)?;
    if let Some(run_dir) = path.parent() {
        camera_frames(&mut b, run_dir)?;
    }
    Ok(crate::output::write_atomic(
        path,
        page(name, &b).as_bytes(),
    )?)
}

/// The report of a scenario with variants.
pub(crate) fn write_variants(
    summary: &VariantsSummary,
    runs: &[(String, RunData)],
    overlays: &[Written],
    per_variant: &[Vec<Written>],
    gif: &Path,
    path: &Path,
) -> Result<(), PlotError> {
    let name = summary.scenario.as_str();
    let mut b = String::new();
    let _ = write!(b, "<h1>shoal run: {} (variants)</h1>", esc(name));
    if let Some((_, first)) = runs.first() {
        b.push_str("<h2>Scenario</h2>");
        scenario_block(&mut b, first);
    }
    let rows: Vec<(Option<&str>, &Summary)> = runs
        .iter()
        .map(|(vname, d)| (Some(vname.as_str()), &d.summary))
        .collect();
    b.push_str("<h2>Variants</h2>");
    table(&mut b, &rows, RUN_COLS, Some("variant"));
    b.push_str("<h2>Robots per variant</h2>");
    let robots: Vec<_> = rows
        .iter()
        .flat_map(|(t, s)| s.robots.iter().map(move |r| (*t, r)))
        .collect();
    table(&mut b, &robots, ROBOT_COLS, Some("variant"));
    let pairs: Vec<_> = rows
        .iter()
        .flat_map(|(t, s)| s.pairs.iter().map(move |p| (*t, p)))
        .collect();
    if !pairs.is_empty() {
        b.push_str("<h2>Pairs per variant</h2>");
        table(&mut b, &pairs, PAIR_COLS, Some("variant"));
    }
    b.push_str("<h2>Variants overlaid</h2>");
    figures(&mut b, overlays)?;
    for ((vname, _), written) in runs.iter().zip(per_variant) {
        let _ = write!(b, "<h2>Variant {}</h2>", esc(vname));
        figures(&mut b, written)?;
    }
    if let Some((vname, _)) = runs.first() {
        let _ = write!(b, "<p>Animation of variant {}.</p>", esc(vname));
    }
    animation(&mut b, gif)?;
    Ok(crate::output::write_atomic(
        path,
        page(name, &b).as_bytes(),
    )?)
}
