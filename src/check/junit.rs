//! JUnit XML of a check, as GitHub Actions' and GitLab's test reports read it: one `<testsuite>`
//! per scenario file, one `<testcase>` per case, a `<failure>` naming the metric, value, limit,
//! pair and time of each failing case, every assertion in `<system-out>` after the command
//! that replays the case (its repro's `replay.sh`, or `shoal run` with the file, seed and every
//! `--set`).

use std::fmt::Write as _;
use std::path::PathBuf;

use super::assertions::Outcome;
use super::{case_dir_name, CaseResult, CheckReport};
use crate::scenario::Override;

/// `s` quoted for a POSIX shell (single quotes; a `'` inside as `'\''`), bare when it is made
/// only of characters no shell treats specially.
pub fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The shell command that replays case `r`: `sh <repro>/replay.sh` when its repro folder is
/// among `repros`, else `shoal run FILE --seed N --set …` with the check's `overrides` (a
/// variant's outputs then land in the run folder's subfolder of that name).
pub fn replay_line(r: &CaseResult, overrides: &[Override], repros: &[PathBuf]) -> String {
    let dir_name = case_dir_name(&r.case.key);
    if let Some(dir) = repros.iter().find(|d| {
        d.file_name()
            .is_some_and(|n| n.to_string_lossy() == dir_name)
    }) {
        return format!(
            "sh {}",
            shell_quote(&dir.join("replay.sh").display().to_string())
        );
    }
    let mut line = format!(
        "shoal run {} --seed {}",
        shell_quote(&r.case.file.display().to_string()),
        r.case.seed
    );
    for o in overrides {
        line.push_str(" --set ");
        line.push_str(&shell_quote(&format!("{}={}", o.path, o.value)));
    }
    if let Some(v) = &r.case.variant {
        let _ = write!(
            line,
            " (variant `{v}`: its outputs in OUT/{})",
            crate::run::variant_dir_name(v)
        );
    }
    line
}

/// `text` escaped for XML 1.0 attribute values and character data; characters XML 1.0 cannot
/// carry (most control characters) become U+FFFD.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' => out.push_str("&#9;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

/// Character data: like [`escape`] but keeps line breaks readable.
fn text(s: &str) -> String {
    escape(s).replace("&#10;", "\n")
}

fn secs(t: f64) -> String {
    format!("{:.3}", t.max(0.0))
}

/// The report as a JUnit XML document; `overrides` are the check's `--set`s and `repros` the
/// repro folders written, for each case's replay command.
pub fn junit_xml(report: &CheckReport, overrides: &[Override], repros: &[PathBuf]) -> String {
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let total_failed = report.results.iter().filter(|r| is_failure(r)).count();
    let total_errors = report.results.iter().filter(|r| r.error.is_some()).count();
    let total_time: f64 = report.results.iter().map(|r| r.wall_time_s).sum();
    let _ = writeln!(
        x,
        "<testsuites name=\"shoal check\" tests=\"{}\" failures=\"{}\" errors=\"{}\" time=\"{}\">",
        report.results.len(),
        total_failed,
        total_errors,
        secs(total_time)
    );
    // Suites in case order: cases of one file are contiguous.
    let mut start = 0;
    while start < report.results.len() {
        let file = &report.results[start].case.file;
        let end = start
            + report.results[start..]
                .iter()
                .take_while(|r| &r.case.file == file)
                .count();
        suite(&mut x, &report.results[start..end], overrides, repros);
        start = end;
    }
    x.push_str("</testsuites>\n");
    x
}

fn is_failure(r: &CaseResult) -> bool {
    r.error.is_none() && !r.passed()
}

fn suite(x: &mut String, cases: &[CaseResult], overrides: &[Override], repros: &[PathBuf]) {
    let Some(first) = cases.first() else { return };
    let failures = cases.iter().filter(|r| is_failure(r)).count();
    let errors = cases.iter().filter(|r| r.error.is_some()).count();
    let time: f64 = cases.iter().map(|r| r.wall_time_s).sum();
    let file = first.case.file.display().to_string();
    let _ = writeln!(
        x,
        "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{}\" errors=\"{}\" skipped=\"0\" time=\"{}\" file=\"{}\">",
        escape(&first.case.scenario_name),
        cases.len(),
        failures,
        errors,
        secs(time),
        escape(&file)
    );
    for r in cases {
        let _ = writeln!(
            x,
            "    <testcase name=\"{}\" classname=\"{}\" file=\"{}\" time=\"{}\">",
            escape(&r.case.title()),
            escape(&r.case.scenario_name),
            escape(&file),
            secs(r.wall_time_s)
        );
        if let Some(e) = &r.error {
            let _ = writeln!(
                x,
                "      <error message=\"{}\" type=\"run\">{}</error>",
                escape(e),
                text(e)
            );
        } else {
            let failing: Vec<_> = r
                .assertions
                .iter()
                .filter(|a| a.outcome == Outcome::Fail)
                .collect();
            if let Some(f) = failing.first() {
                let body: Vec<String> = failing.iter().map(|a| a.message()).collect();
                let _ = writeln!(
                    x,
                    "      <failure message=\"{}\" type=\"{}\">{}</failure>",
                    escape(&f.message()),
                    escape(&f.metric),
                    text(&body.join("\n"))
                );
            }
        }
        let mut out: Vec<String> = vec![format!(
            "{} (seed {}): replay with: {}",
            r.case.key,
            r.case.seed,
            replay_line(r, overrides, repros)
        )];
        out.extend(r.assertions.iter().map(|a| a.message()));
        let _ = writeln!(
            x,
            "      <system-out>{}</system-out>",
            text(&out.join("\n"))
        );
        x.push_str("    </testcase>\n");
    }
    x.push_str("  </testsuite>\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup_quotes_and_control_characters() {
        assert_eq!(
            escape("a<b & \"c\" 'd'>\u{1}"),
            "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;\u{FFFD}"
        );
        assert_eq!(escape("x\ny"), "x&#10;y");
        assert_eq!(text("x\ny<"), "x\ny&lt;");
    }

    #[test]
    fn shell_quote_leaves_plain_words_and_quotes_the_rest() {
        assert_eq!(shell_quote("scenarios/a.toml"), "scenarios/a.toml");
        assert_eq!(shell_quote("duration_s=2"), "duration_s=2");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote(""), "''");
    }
}
