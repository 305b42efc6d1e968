//! Plots of short runs of the paper's scenarios: every figure is written, is a valid PNG/SVG of
//! its fixed size, is not blank, and the report embeds all of them.

use std::path::{Path, PathBuf};

use shoal::plot::plot_run;
use shoal::{run_model, run_variants, Model, RunOptions};

/// Fixed figure sizes (px) by file stem.
fn expected_size(stem: &str) -> (u32, u32) {
    match stem {
        "distances" => (1000, 520),
        _ => (1000, 760),
    }
}

fn short_run(file: &str, seconds: &str) -> (tempfile::TempDir, Vec<PathBuf>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let s = Model::load(&path, &[("duration_s", seconds)]).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    if s.variants().is_empty() {
        run_model(&s, tmp.path(), RunOptions::default()).unwrap();
    } else {
        run_variants(&s, tmp.path(), |_| RunOptions::default()).unwrap();
    }
    let files = plot_run(tmp.path()).unwrap();
    (tmp, files)
}

/// Variance of the grey level, over all pixels.
fn grey_variance(img: &image::RgbImage) -> f64 {
    let n = f64::from(img.width() * img.height());
    let grey: Vec<f64> = img
        .pixels()
        .map(|p| (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0)
        .collect();
    let mean = grey.iter().sum::<f64>() / n;
    grey.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / n
}

fn check_png(path: &Path) {
    let stem = path.file_stem().unwrap().to_str().unwrap();
    let img = image::open(path).unwrap().to_rgb8();
    assert_eq!(
        (img.width(), img.height()),
        expected_size(stem),
        "{}",
        path.display()
    );
    let v = grey_variance(&img);
    assert!(
        v > 50.0,
        "{} looks blank: grey variance {v}",
        path.display()
    );
    // Ink beyond axes: at least 2 % of the pixels are not white.
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(
        inked as f64 > 0.02 * f64::from(img.width() * img.height()),
        "{}: only {inked} non-white pixels",
        path.display()
    );
}

fn check_svg(path: &Path) {
    let stem = path.file_stem().unwrap().to_str().unwrap();
    let text = std::fs::read_to_string(path).unwrap();
    let (w, h) = expected_size(stem);
    assert!(text.contains("<svg"), "{}", path.display());
    assert!(
        text.contains(&format!("width=\"{w}\"")) && text.contains(&format!("height=\"{h}\"")),
        "{}: not {w}x{h}",
        path.display()
    );
    assert!(text.matches("<polyline").count() + text.matches("<path").count() > 5);
    assert!(text.trim_end().ends_with("</svg>"));
}

fn check_gif(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        bytes.len() < 2_000_000,
        "{}: {} bytes",
        path.display(),
        bytes.len()
    );
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Gif)
        .unwrap()
        .to_rgb8();
    assert_eq!((img.width(), img.height()), (400, 300));
    assert!(
        grey_variance(&img) > 50.0,
        "{} first frame blank",
        path.display()
    );
}

/// Check one run folder (a plain run or one variant).
fn check_dir(dir: &Path, files: &[PathBuf], must: &[&str]) {
    let plots = dir.join("plots");
    for stem in must {
        for ext in ["png", "svg"] {
            let p = plots.join(format!("{stem}.{ext}"));
            assert!(files.contains(&p), "{} not returned", p.display());
        }
    }
    let mut pngs = 0;
    for entry in std::fs::read_dir(&plots).unwrap() {
        let p = entry.unwrap().path();
        match p.extension().and_then(|e| e.to_str()) {
            Some("png") => {
                check_png(&p);
                pngs += 1;
            }
            Some("svg") => check_svg(&p),
            _ => panic!("unexpected file {}", p.display()),
        }
    }
    check_gif(&dir.join("run.gif"));
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(!html.contains("<script"));
    assert!(html.contains("data:image/gif;base64,"));
    assert!(
        html.matches("src=\"data:image/png;base64,").count() >= pngs,
        "{}: report embeds fewer images than the {pngs} plots",
        dir.display()
    );
    assert!(
        !html.contains("src=\"plots/"),
        "report links files instead of embedding"
    );
}

const SINGLE: &[&str] = &[
    "trajectories",
    "distances",
    "control_inputs",
    "control_increments",
    "tracking_errors",
    "current_field",
];

fn check_variants(dir: &Path, files: &[PathBuf], names: &[&str]) {
    for n in names {
        check_dir(&dir.join(n), files, SINGLE);
    }
    check_dir(
        dir,
        files,
        &[
            "variants_trajectories",
            "variants_distances",
            "variants_tracking_errors",
            "variants_control_inputs",
        ],
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    for n in names {
        assert!(
            html.contains(&format!("Variant {n}")),
            "{n} missing from the report"
        );
    }
}

#[test]
fn fig07_variants_are_plotted() {
    let (tmp, files) = short_run("scenarios/paper/fig07_ampc_vs_mpc.toml", "6");
    let names: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir() && e.file_name() != "plots")
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.len() >= 2);
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    // fig07 has no obstacle and one robot: no pair distances per variant.
    for n in &names {
        check_dir(
            &tmp.path().join(n),
            &files,
            &["trajectories", "control_inputs", "tracking_errors"],
        );
    }
    check_dir(
        tmp.path(),
        &files,
        &["variants_trajectories", "variants_tracking_errors"],
    );
}

#[test]
fn fig10_variants_are_plotted() {
    let (tmp, files) = short_run("scenarios/paper/fig10_single_obstacle.toml", "6");
    check_variants(tmp.path(), &files, &["moac-ampc", "rs-ampc"]);
}

#[test]
fn fig11_is_plotted() {
    let (tmp, files) = short_run("scenarios/paper/fig11_3d_formation.toml", "8");
    check_dir(tmp.path(), &files, SINGLE);
}

#[test]
fn fig12_is_plotted() {
    let (tmp, files) = short_run("scenarios/paper/fig12_formation.toml", "8");
    check_dir(tmp.path(), &files, SINGLE);
}

#[test]
fn fig14_is_plotted() {
    let (tmp, files) = short_run("scenarios/paper/fig14_pool_single.toml", "8");
    check_dir(tmp.path(), &files, SINGLE);
}

#[test]
fn fig17_is_plotted_and_kept_for_viewing() {
    let (tmp, files) = short_run("scenarios/paper/fig17_pool_formation.toml", "8");
    check_dir(tmp.path(), &files, SINGLE);
    if let Ok(keep) = std::env::var("SHOAL_KEEP_PLOTS") {
        let dest = Path::new(&keep);
        std::fs::create_dir_all(dest).unwrap();
        for f in &files {
            let rel = f.strip_prefix(tmp.path()).unwrap();
            let to = dest.join(rel);
            std::fs::create_dir_all(to.parent().unwrap()).unwrap();
            std::fs::copy(f, to).unwrap();
        }
    }
}

#[test]
fn cli_no_plots_then_plot_subcommand() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper/fig14_pool_single.toml");
    crate::run_ok(
        crate::shoal()
            .args([
                "run",
                "--quiet",
                "--no-plots",
                "--set",
                "duration_s=3",
                "--out",
            ])
            .arg(&dir)
            .arg(&file),
    );
    assert!(dir.join("summary.json").exists());
    assert!(
        !dir.join("report.html").exists(),
        "--no-plots still plotted"
    );
    assert!(!dir.join("plots").exists());
    crate::run_ok(crate::shoal().args(["plot"]).arg(&dir));
    check_dir(&dir, &[], &[]);
    // A folder that is not a run is bad input (exit 2), not a panic.
    let out = crate::shoal()
        .args(["plot"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot plot"));
}

/// The texts of every `<text>` element of an SVG.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_string())
        })
        .collect()
}

/// Issue 16: with 14 pairs `distances.png` drew two pairs in one blue. Four robots and three
/// obstacles are 18 pairs: the figure draws the ten closest, each in a colour of its own, and
/// says so in its title; and no figure labels a tick `-0.0`.
#[test]
fn distances_of_many_pairs_stay_distinct_and_no_tick_reads_negative_zero() {
    let mut toml = String::from(
        "name = \"crowd\"\nduration_s = 2.0\n[pool]\nkind = \"open\"\n\
         [sensing]\nmode = \"truth\"\n[controller]\nkind = \"pd\"\n",
    );
    for i in 0..4 {
        let y = f64::from(i) * 1.5;
        toml += &format!(
            "[[robots]]\nid = \"robot-{i}\"\nstart_m = [0.0, {y}, -0.5]\n\
             reference = {{ kind = \"line\", end_m = [3.0, {y}, -0.5], speed_mps = 0.1 }}\n"
        );
    }
    for j in 0..3 {
        let x = 1.0 + f64::from(j);
        toml += &format!(
            "[[obstacles]]\nid = \"post-{j}\"\nradius_m = 0.2\n\
             path = {{ start_m = [{x}, 6.0, -0.5], end_m = [{x}, -1.0, -0.5], speed_mps = 0.05 }}\n"
        );
    }
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("crowd.toml");
    std::fs::write(&file, &toml).unwrap();
    let model = Model::load(&file, &[]).unwrap_or_else(|e| panic!("{e}"));
    let out = tmp.path().join("run");
    run_model(&model, &out, RunOptions::default()).unwrap();
    plot_run(&out).unwrap();
    let svg = std::fs::read_to_string(out.join("plots/distances.svg")).unwrap();
    let colours: std::collections::BTreeSet<&str> = svg
        .split("<polyline")
        .skip(1)
        .filter(|e| e.contains("stroke-width=\"2\""))
        .filter_map(|e| {
            let at = e.find("stroke=\"")? + "stroke=\"".len();
            Some(&e[at..at + 7])
        })
        // The reference lines (safe, contact) are greys.
        .filter(|c| !(c[1..3] == c[3..5] && c[3..5] == c[5..7]))
        .collect();
    assert_eq!(colours.len(), 10, "one colour per pair drawn: {colours:?}");
    let texts = svg_texts(&svg);
    assert!(
        texts
            .iter()
            .any(|t| t.contains("the 10 closest of 18 pairs")),
        "{texts:?}"
    );
    let legend = texts.iter().filter(|t| t.contains(" – ")).count();
    assert_eq!(legend, 10, "{texts:?}");
    for entry in std::fs::read_dir(out.join("plots")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|x| x == "svg") {
            let text = std::fs::read_to_string(&path).unwrap();
            for t in svg_texts(&text) {
                assert!(
                    !(t.starts_with("-0.0")
                        && t.trim_start_matches("-0.").chars().all(|c| c == '0')),
                    "{}: tick `{t}`",
                    path.display()
                );
            }
        }
    }
}
