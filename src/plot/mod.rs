//! Figures of a finished run (SPEC §8): reads an output folder (`scenario.toml`,
//! `trajectory.csv`, `summary.json`) and writes `plots/` (PNG + SVG at fixed sizes), `run.gif`
//! and a self-contained `report.html`.
//!
//! Text is drawn with the DejaVu Sans font shipped in `assets/fonts/` (loaded from bytes, so no
//! system font or fontconfig is needed).

mod anim;
mod data;
mod figures;
pub(crate) mod report;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::summary::{AnySummary, VariantsSummary};

pub use data::{RunData, Sample, Track};
pub(crate) use figures::ROBOT_COLORS;

/// The font every figure uses (DejaVu Sans, Bitstream Vera licence: assets/fonts/LICENSE-DejaVu.txt).
static FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Font family name the figures ask plotters for.
pub(crate) const FONT: &str = "sans-serif";

/// Why the plots of a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An input file of the folder could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An input file is not what a shoal run writes.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// `scenario.toml` does not load.
    #[error("{path}: {source}")]
    Scenario {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<crate::scenario::ScenarioError>,
    },
    /// Drawing or encoding failed.
    #[error("drawing {what}: {message}")]
    Draw {
        /// The figure.
        what: String,
        /// Why.
        message: String,
    },
    /// The font shipped with shoal could not be registered.
    #[error("cannot load the embedded font")]
    Font,
}

impl PlotError {
    /// True when the folder is not what a shoal run leaves (missing, unreadable or not parseable
    /// files): bad input, exit status 2; otherwise writing failed.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Self::Read { .. } | Self::Parse { .. } | Self::Scenario { .. }
        )
    }
}

impl From<crate::output::OutputError> for PlotError {
    fn from(e: crate::output::OutputError) -> Self {
        match e {
            crate::output::OutputError::Io { path, source } => Self::Io { path, source },
            other => Self::Draw {
                what: "output".to_string(),
                message: other.to_string(),
            },
        }
    }
}

/// Read the whole file at `path` (a read error is bad input).
pub(crate) fn read_text(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|source| PlotError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// An axis tick label: up to five decimals with the trailing zeros dropped (at least one kept),
/// and never `-0.0` (a tick at −1e-17 is a tick at zero).
pub(crate) fn tick(v: &f64) -> String {
    let v = if v.abs() < 1e-9 { 0.0 } else { *v };
    let text = format!("{v:.5}");
    let trimmed = text.trim_end_matches('0');
    match trimmed.strip_suffix('.') {
        Some(whole) => format!("{whole}.0"),
        None => trimmed.to_string(),
    }
}

/// Register the embedded font once (plotters keeps a process-wide font table).
pub(crate) fn ensure_font() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, FONT_TTF).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// A figure drawn onto any plotters backend (so PNG and SVG come from the same code).
pub(crate) trait Figure {
    /// File stem under `plots/`.
    fn name(&self) -> String;
    /// Caption for the report.
    fn caption(&self) -> String;
    /// Size in pixels.
    fn size_px(&self) -> (u32, u32);
    /// Draw onto `root` (already cleared to white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Map any displayable drawing error to a message.
pub(crate) trait DrawCtx<T> {
    /// The error as a string.
    fn d(self) -> Result<T, String>;
}

impl<T, E: std::fmt::Display> DrawCtx<T> for Result<T, E> {
    fn d(self) -> Result<T, String> {
        self.map_err(|e| e.to_string())
    }
}

/// One written figure, for the report.
#[derive(Debug, Clone)]
pub(crate) struct Written {
    pub caption: String,
    pub png: PathBuf,
    pub svg: PathBuf,
}

/// Render `fig` into `plots_dir/<name>.png` and `.svg`; returns the RGB pixels too.
pub(crate) fn render<F: Figure>(fig: &F, plots_dir: &Path) -> Result<Written, PlotError> {
    let (w, h) = fig.size_px();
    let name = fig.name();
    let draw_err = |message: String| PlotError::Draw {
        what: name.clone(),
        message,
    };
    let mut buf = vec![255u8; (w as usize) * (h as usize) * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).d().map_err(draw_err)?;
        fig.draw(&root).map_err(draw_err)?;
        root.present().d().map_err(draw_err)?;
    }
    let png = plots_dir.join(format!("{name}.png"));
    write_png(&png, &buf, (w, h))?;
    let mut svg_text = String::new();
    {
        let root = SVGBackend::with_string(&mut svg_text, (w, h)).into_drawing_area();
        root.fill(&WHITE).d().map_err(draw_err)?;
        fig.draw(&root).map_err(draw_err)?;
        root.present().d().map_err(draw_err)?;
    }
    let svg = plots_dir.join(format!("{name}.svg"));
    crate::output::write_atomic(&svg, svg_text.as_bytes())?;
    Ok(Written {
        caption: fig.caption(),
        png,
        svg,
    })
}

fn write_png(path: &Path, rgb: &[u8], (w, h): (u32, u32)) -> Result<(), PlotError> {
    let img = image::RgbImage::from_raw(w, h, rgb.to_vec()).ok_or_else(|| PlotError::Draw {
        what: path.display().to_string(),
        message: "pixel buffer of the wrong size".to_string(),
    })?;
    let mut png = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| PlotError::Draw {
            what: path.display().to_string(),
            message: e.to_string(),
        })?;
    Ok(crate::output::write_atomic(path, &png)?)
}

/// Plot the run in `dir` (a shoal output folder): writes `dir/plots/*.{png,svg}`, `dir/run.gif`
/// and `dir/report.html`, and returns every file written.
///
/// For a scenario with variants (`summary.json` with `variants`), each variant's subfolder gets
/// its own plots and the top folder gets the overlays, the first variant's animation and a
/// report covering all variants.
pub fn plot_run(dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    let summary_path = dir.join("summary.json");
    let text = read_text(&summary_path)?;
    data::check_plottable_json(&summary_path, &text)?;
    let summary: AnySummary = serde_json::from_str(&text).map_err(|e| PlotError::Parse {
        path: summary_path.clone(),
        message: e.to_string(),
    })?;
    if let AnySummary::Variants(variants) = &summary {
        return plot_variants(dir, variants);
    }
    let data = RunData::load(dir)?;
    let (mut files, written) = plot_single(&data)?;
    let gif = dir.join("run.gif");
    anim::write_gif(&data, &gif)?;
    files.push(gif.clone());
    let html = dir.join("report.html");
    report::write_single(&data, &written, &gif, &html)?;
    files.push(html);
    Ok(files)
}

/// The figures of one run (no animation, no report).
fn plot_single(data: &RunData) -> Result<(Vec<PathBuf>, Vec<Written>), PlotError> {
    let plots = data.dir.join("plots");
    crate::output::create_dir(&plots)?;
    let mut written = vec![render(&figures::TopDown { data }, &plots)?];
    if data.pair_count() > 0 {
        written.push(render(&figures::Distances { data }, &plots)?);
    }
    if data
        .robots()
        .any(|t| t.samples.iter().any(|s| s.force_n.is_some()))
    {
        written.push(render(&figures::Inputs { data }, &plots)?);
        written.push(render(&figures::Increments { data }, &plots)?);
    }
    if data
        .robots()
        .any(|t| t.samples.iter().any(|s| s.jet_thrusts_n.is_some()))
    {
        written.push(render(&figures::Jets { data }, &plots)?);
    }
    if figures::has_depth_motion(data) {
        written.push(render(&figures::Perspective { data }, &plots)?);
    }
    if data
        .robots()
        .any(|t| t.samples.iter().any(|s| s.reference_m.is_some()))
    {
        written.push(render(&figures::Tracking { data }, &plots)?);
    }
    if !data.estimates.is_empty() {
        written.push(render(&figures::EstimateErrors { data }, &plots)?);
    }
    written.push(render(&figures::CurrentArrows::new(data), &plots)?);
    let files = written
        .iter()
        .flat_map(|w| [w.png.clone(), w.svg.clone()])
        .collect();
    Ok((files, written))
}

fn plot_variants(dir: &Path, summary: &VariantsSummary) -> Result<Vec<PathBuf>, PlotError> {
    let mut files = Vec::new();
    let mut runs = Vec::new();
    let mut per_variant = Vec::new();
    for name in summary.variants.iter().map(|v| &v.name) {
        let sub = crate::output::join_inside(dir, &crate::run::variant_dir_name(name))?;
        let data = RunData::load(&sub)?;
        let (f, written) = plot_single(&data)?;
        files.extend(f);
        let gif = data.dir.join("run.gif");
        anim::write_gif(&data, &gif)?;
        files.push(gif.clone());
        let html = data.dir.join("report.html");
        report::write_single(&data, &written, &gif, &html)?;
        files.push(html);
        per_variant.push(written);
        runs.push((name.clone(), data));
    }
    let plots = dir.join("plots");
    crate::output::create_dir(&plots)?;
    let mut overlays = Vec::new();
    if !runs.is_empty() {
        overlays.push(render(&figures::VariantsTopDown { runs: &runs }, &plots)?);
        if runs.iter().any(|(_, d)| d.pair_count() > 0) {
            overlays.push(render(&figures::VariantsDistances { runs: &runs }, &plots)?);
        }
        overlays.push(render(&figures::VariantsTracking { runs: &runs }, &plots)?);
        overlays.push(render(&figures::VariantsInputs { runs: &runs }, &plots)?);
    }
    files.extend(overlays.iter().flat_map(|w| [w.png.clone(), w.svg.clone()]));
    let gif = dir.join("run.gif");
    if let Some((_, first)) = runs.first() {
        anim::write_gif(first, &gif)?;
        files.push(gif.clone());
    }
    let html = dir.join("report.html");
    report::write_variants(summary, &runs, &overlays, &per_variant, &gif, &html)?;
    files.push(html);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn tick_labels_are_short_and_never_negative_zero() {
        assert_eq!(tick(&-1e-17), "0.0");
        assert_eq!(tick(&-0.0), "0.0");
        assert_eq!(tick(&0.07), "0.07");
        assert_eq!(tick(&2.0), "2.0");
        assert_eq!(tick(&0.30000000000000004), "0.3");
        assert_eq!(tick(&-0.25), "-0.25");
    }
}
