//! `report.html` in a real browser: headless Chromium (Debian's `/usr/bin/chromium`) opens the
//! report of a short `shoal run` from the file system; the page must log nothing, throw nothing,
//! fail no resource load, and show every plot and the animation (each `<img>` decoded with a
//! natural width > 0, one per image file the run wrote). A second test proves the checker fails on
//! broken pages.
//!
//! Needs `apt-get install chromium`; without it these tests fail, unless
//! `SHOAL_SKIP_BROWSER_TESTS=1` skips them explicitly. `SHOAL_CHROMIUM` names another binary.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Installed in `<head>` of a copy of the report, before any of its content: records uncaught
/// errors, failed resource loads (capture phase: `error` events of elements do not bubble) and
/// console errors/warnings, and on `load` writes the image check into the DOM, where
/// `--dump-dom` shows it.
const CHECKER: &str = r#"<script>
(function(){
  var errors = [];
  window.addEventListener('error', function(e){
    var t = e.target;
    if (t && t !== window && t.tagName) {
      errors.push('failed to load ' + t.tagName.toLowerCase() + ' ' + (t.alt || t.src || t.href || ''));
    } else {
      errors.push('uncaught ' + e.message);
    }
  }, true);
  window.addEventListener('unhandledrejection', function(e){ errors.push('unhandled rejection ' + e.reason); });
  ['error', 'warn'].forEach(function(level){
    var orig = console[level];
    console[level] = function(){
      errors.push('console.' + level + ' ' + Array.prototype.join.call(arguments, ' '));
      return orig.apply(console, arguments);
    };
  });
  window.addEventListener('load', function(){
    var images = Array.prototype.map.call(document.images, function(im){
      return {alt: im.alt, complete: im.complete, w: im.naturalWidth, h: im.naturalHeight};
    });
    var pre = document.createElement('pre');
    pre.id = 'shoal-browser-check';
    pre.textContent = JSON.stringify({images: images, errors: errors});
    document.body.appendChild(pre);
  });
})();
</script>"#;

const MARK_OPEN: &str = "<pre id=\"shoal-browser-check\">";

/// What the browser saw.
#[derive(Debug)]
struct BrowserCheck {
    /// `(alt, natural width, natural height)` of each `<img>`, in page order.
    images: Vec<(String, u64, u64)>,
    /// Problems: page errors, console lines, images not shown, a check that never ran.
    problems: Vec<String>,
    /// The page's visible text as the browser laid it out (`document.body.innerText`
    /// approximated by the DOM with its tags and data URIs removed).
    text: String,
}

fn chromium() -> Option<PathBuf> {
    if std::env::var("SHOAL_SKIP_BROWSER_TESTS").is_ok_and(|v| v == "1") {
        return None;
    }
    let bin = std::env::var_os("SHOAL_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    assert!(
        bin.exists(),
        "{} is missing: run `apt-get install chromium` (Debian) for the browser tests of \
         report.html, or set SHOAL_SKIP_BROWSER_TESTS=1 to skip them explicitly",
        bin.display()
    );
    Some(bin)
}

fn unescape_text(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&nbsp;", "\u{a0}")
        .replace("&amp;", "&")
}

/// Open `html` (a page on disk) in headless Chromium with the checker installed; `None` when
/// browser tests are skipped.
fn browser_check(html: &Path) -> Option<BrowserCheck> {
    let bin = chromium()?;
    let dir = html.parent().unwrap();
    let text = std::fs::read_to_string(html).unwrap();
    // The copy sits beside the original, so relative links resolve the same.
    let head = text.find("<head>").expect("page without <head>") + "<head>".len();
    let head = match text[head..].strip_prefix("<meta charset=\"utf-8\">") {
        Some(_) => head + "<meta charset=\"utf-8\">".len(),
        None => head,
    };
    let checked = dir.join(".browser-check.html");
    std::fs::write(
        &checked,
        format!("{}{CHECKER}{}", &text[..head], &text[head..]),
    )
    .unwrap();
    let profile = tempfile::tempdir().unwrap();
    let out_path = profile.path().join("dom.html");
    let err_path = profile.path().join("stderr.txt");
    let mut child = Command::new(&bin)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=5000",
            "--dump-dom",
        ])
        .arg(format!(
            "--user-data-dir={}",
            profile.path().join("ud").display()
        ))
        .arg(format!(
            "file://{}",
            checked.canonicalize().unwrap().display()
        ))
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", bin.display()));
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{} did not finish within 120 s", bin.display());
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    std::fs::remove_file(&checked).unwrap();
    let dom = std::fs::read_to_string(&out_path).unwrap();
    let stderr = std::fs::read_to_string(&err_path).unwrap();
    assert!(status.success(), "chromium failed ({status}):\n{stderr}");
    let mut problems: Vec<String> = stderr
        .lines()
        .filter(|l| l.contains(":CONSOLE") || l.contains("Uncaught"))
        .map(|l| format!("browser log: {l}"))
        .collect();
    let Some(at) = dom.find(MARK_OPEN) else {
        problems.push("the load event never came: no check result in the DOM".to_string());
        return Some(BrowserCheck {
            images: Vec::new(),
            problems,
            text: String::new(),
        });
    };
    let rest = &dom[at + MARK_OPEN.len()..];
    let json = unescape_text(&rest[..rest.find("</pre>").unwrap()]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    for e in v["errors"].as_array().unwrap() {
        problems.push(format!("page: {}", e.as_str().unwrap()));
    }
    let mut images = Vec::new();
    for im in v["images"].as_array().unwrap() {
        let alt = im["alt"].as_str().unwrap().to_string();
        let (w, h) = (im["w"].as_u64().unwrap(), im["h"].as_u64().unwrap());
        if im["complete"] != true || w == 0 || h == 0 {
            problems.push(format!("image {alt} not shown ({w}×{h})"));
        }
        images.push((alt, w, h));
    }
    Some(BrowserCheck {
        images,
        problems,
        text: visible_text(&dom[..at]),
    })
}

/// The text of `dom` outside its tags (and without `data:` URIs), unescaped.
fn visible_text(dom: &str) -> String {
    let mut out = String::new();
    let mut in_tag = false;
    for c in dom.chars() {
        match c {
            '<' => in_tag = true,
            '>' if in_tag => {
                in_tag = false;
                out.push(' ');
            }
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    unescape_text(&out)
}

/// Image files a report in `dir` must show: every PNG under `dir` (its plots, and for a
/// scenario with variants the variants' plots too) and `dir/run.gif`; camera frames
/// (`frames/`) are counted apart.
fn image_files(dir: &Path) -> Vec<PathBuf> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() && p.file_name().is_some_and(|n| n == "frames") {
                continue;
            } else if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "png") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, &mut out);
    let gif = dir.join("run.gif");
    assert!(gif.exists(), "{} missing", gif.display());
    out.push(gif);
    out
}

fn shoal_run(file: &str, seconds: &str) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    crate::run_ok(
        crate::shoal()
            .args(["run", "--quiet", "--set"])
            .arg(format!("duration_s={seconds}"))
            .arg("--out")
            .arg(&dir)
            .arg(&file),
    );
    (tmp, dir)
}

fn assert_report_shown(dir: &Path) {
    let Some(check) = browser_check(&dir.join("report.html")) else {
        eprintln!("SHOAL_SKIP_BROWSER_TESTS=1: browser check of report.html skipped");
        return;
    };
    assert!(
        check.problems.is_empty(),
        "{}: {:#?}",
        dir.display(),
        check.problems
    );
    let files = image_files(dir);
    // Camera frames: up to four of frames/images, each at its own size.
    let frames_dir = dir.join("frames/images");
    let frames: Vec<PathBuf> = std::fs::read_dir(&frames_dir)
        .map(|rd| rd.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    let is_frame = |alt: &str| frames.iter().any(|f| f.file_name().unwrap() == alt);
    let shown_frames: Vec<_> = check
        .images
        .iter()
        .filter(|(alt, _, _)| is_frame(alt))
        .collect();
    assert_eq!(
        shown_frames.len(),
        frames.len().min(4),
        "{:?}",
        check.images
    );
    for (alt, w, h) in &shown_frames {
        let (fw, fh) = image::image_dimensions(frames_dir.join(alt)).unwrap();
        assert_eq!((*w, *h), (u64::from(fw), u64::from(fh)), "{alt}");
    }
    let check_images: Vec<_> = check
        .images
        .iter()
        .filter(|(alt, _, _)| !is_frame(alt))
        .collect();
    assert_eq!(
        check_images.len(),
        files.len(),
        "{}: the report shows {} images, the run wrote {} image files: {:?} vs {files:?}",
        dir.display(),
        check.images.len(),
        files.len(),
        check.images
    );
    // Every file is shown, at its own size (alts are file names).
    for f in &files {
        let name = f.file_name().unwrap().to_str().unwrap();
        let (w, h) = image::image_dimensions(f).unwrap();
        assert!(
            check
                .images
                .iter()
                .any(|(alt, iw, ih)| alt == name && (*iw, *ih) == (u64::from(w), u64::from(h))),
            "{name} ({w}×{h}) not shown: {:?}",
            check.images
        );
    }
    assert!(check.images.iter().any(|(alt, ..)| alt == "run.gif"));
    eprintln!(
        "{}: chromium showed all {} images, no errors",
        dir.display(),
        check.images.len()
    );
}

#[test]
fn report_of_a_run_shows_every_plot_in_chromium() {
    let (_tmp, dir) = shoal_run("scenarios/paper/fig14_pool_single.toml", "3");
    assert_report_shown(&dir);
}

#[test]
fn report_of_a_camera_run_shows_its_frames_in_chromium() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    crate::run_ok(
        crate::shoal()
            .args(["run", "--quiet", "--frames-every", "5"])
            .args([
                "--set",
                "duration_s=3",
                "--set",
                "sensing.camera.width_px=256",
            ])
            .args(["--set", "sensing.camera.height_px=256", "--out"])
            .arg(&dir)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/pool_formation.toml")),
    );
    // 31 frames at 10 Hz over 3 s, every 5th kept: 7, of which the report shows 4.
    assert_eq!(
        std::fs::read_dir(dir.join("frames/images"))
            .unwrap()
            .count(),
        7
    );
    assert_report_shown(&dir);
}

#[test]
fn report_of_variants_shows_every_plot_in_chromium() {
    let (_tmp, dir) = shoal_run("scenarios/paper/fig10_single_obstacle.toml", "3");
    assert_report_shown(&dir);
    // Each variant's own report too.
    assert_report_shown(&dir.join("rs-ampc"));
}

/// A 4×3 PNG as a data URI.
fn png_uri() -> String {
    use base64::Engine as _;
    let img = image::RgbImage::from_pixel(4, 3, image::Rgb([200, 30, 30]));
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png).unwrap();
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes.into_inner())
    )
}

fn page(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    let mut f = std::fs::File::create(&p).unwrap();
    write!(
        f,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>t</title></head>\
         <body>{body}</body></html>\n"
    )
    .unwrap();
    p
}

#[test]
fn browser_checker_catches_broken_reports() {
    if chromium().is_none() {
        eprintln!("SHOAL_SKIP_BROWSER_TESTS=1: browser checker test skipped");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let good = format!(
        "<figure><img alt=\"good.png\" src=\"{}\"></figure>",
        png_uri()
    );
    // The control: a sound page passes, with its image decoded at its size.
    let c = browser_check(&page(tmp.path(), "ok.html", &good)).unwrap();
    assert!(c.problems.is_empty(), "{:?}", c.problems);
    assert_eq!(c.images, vec![("good.png".to_string(), 4, 3)]);

    let cases = [
        (
            "bad-base64.html",
            format!("{good}<img alt=\"bad.png\" src=\"data:image/png;base64,iVBORw0KGgoAAAA\">"),
            "image bad.png not shown",
        ),
        (
            "missing-file.html",
            format!("{good}<img alt=\"gone.png\" src=\"plots/gone.png\">"),
            "failed to load img gone.png",
        ),
        (
            "script-error.html",
            format!("{good}<script>undefinedFunction();</script>"),
            "uncaught",
        ),
        (
            "console-error.html",
            format!("{good}<script>console.error('broken figure');</script>"),
            "broken figure",
        ),
    ];
    for (name, body, expect) in cases {
        let c = browser_check(&page(tmp.path(), name, &body)).unwrap();
        assert!(
            c.problems.iter().any(|p| p.to_lowercase().contains(expect)),
            "{name}: the checker missed it ({expect}): {:?}",
            c.problems
        );
    }
}

/// Issue 16: the report showed Rust's names (`MoacAmpc`, `Noisy`); a person reads the
/// scenario's spelling (`moac-ampc`, `noisy`) everywhere.
#[test]
fn report_shows_the_scenarios_names_not_rusts_in_chromium() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    crate::run_ok(
        crate::shoal()
            .args(["run", "--quiet", "--no-plots", "--set", "duration_s=2"])
            .args(["--set", "sensing.mode=noisy", "--out"])
            .arg(&dir)
            .arg(
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("scenarios/paper/fig10_single_obstacle.toml"),
            ),
    );
    crate::run_ok(crate::shoal().arg("plot").arg(&dir));
    let Some(check) = browser_check(&dir.join("report.html")) else {
        eprintln!("SHOAL_SKIP_BROWSER_TESTS=1: browser check of report.html skipped");
        return;
    };
    assert!(check.problems.is_empty(), "{:#?}", check.problems);
    let words: Vec<&str> = check
        .text
        .split(|c: char| !(c.is_alphanumeric() || c == '-'))
        .collect();
    for shown in ["moac-ampc", "rs-ampc", "noisy"] {
        assert!(words.contains(&shown), "`{shown}` not in the report");
    }
    for rust in [
        "MoacAmpc", "RsAmpc", "Ampc", "Noisy", "Truth", "Camera", "XJets",
    ] {
        assert!(!words.contains(&rust), "Rust's `{rust}` in the report");
    }
}
