//! JUnit XML of a check, as GitHub Actions' and GitLab's test reports read it: one `<testsuite>`
//! per scenario file, one `<testcase>` per case, a `<failure>` naming the metric, value, limit,
//! pair and time of each failing case, every assertion in `<system-out>`.

use std::fmt::Write as _;

use super::assertions::Outcome;
use super::{CaseResult, CheckReport};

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

/// The report as a JUnit XML document.
pub fn junit_xml(report: &CheckReport) -> String {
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
        suite(&mut x, &report.results[start..end]);
        start = end;
    }
    x.push_str("</testsuites>\n");
    x
}

fn is_failure(r: &CaseResult) -> bool {
    r.error.is_none() && !r.passed()
}

fn suite(x: &mut String, cases: &[CaseResult]) {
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
            "{} (seed {}): replay with `shoal run <scenario.toml> --seed {}`",
            r.case.key, r.case.seed, r.case.seed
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
}
