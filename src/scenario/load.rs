//! Reading scenario files: parse, apply `--set` overrides, deserialize, validate, with every
//! problem located.
//!
//! The pipeline: toml_edit parses the text (a syntax error carries its span) → each [`Override`]
//! is applied to a [`DocumentMut`] → the resolved document is deserialized with toml's
//! `Deserializer` through serde_path_to_error (which yields the dotted path of the failing field)
//! → [`validate`](super::validate::validate) lists the semantic issues by path → every path is
//! located: against the `--set` that produced it, else in the file through toml's error span or the
//! spanned toml_edit document (an absent field is located at the nearest table that exists).

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use toml_edit::{Array, ArrayOfTables, Document, DocumentMut, InlineTable, Item, Table, Value};

use super::bounds::MAX_SCENARIO_BYTES;
use super::validate::{validate, FieldIssue};
use super::Scenario;

/// Field shown for a TOML syntax error, which has no field path.
const SYNTAX_FIELD: &str = "(syntax)";

/// Minimum Jaro–Winkler similarity for a "did you mean" suggestion.
const SUGGEST_SIMILARITY: f64 = 0.8;

/// One step of a dotted field path: a table key or a 0-based array index.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Seg {
    Key(String),
    Index(usize),
}

/// Parse `robots[0].plant.mass_kg` into segments (bare TOML keys: letters, digits, `_`, `-`).
fn parse_path(text: &str) -> Result<Vec<Seg>, String> {
    let mut segs = Vec::new();
    let mut chars = text.chars().peekable();
    let bad = |why: &str| format!("bad field path `{text}`: {why}");
    loop {
        let mut key = String::new();
        while let Some(&c) = chars.peek() {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                key.push(c);
                chars.next();
            } else {
                break;
            }
        }
        if key.is_empty() {
            return Err(bad("expected a field name (letters, digits, `_`, `-`)"));
        }
        segs.push(Seg::Key(key));
        while chars.peek() == Some(&'[') {
            chars.next();
            let mut digits = String::new();
            while let Some(&c) = chars.peek() {
                if c.is_ascii_digit() {
                    digits.push(c);
                    chars.next();
                } else {
                    break;
                }
            }
            if chars.next() != Some(']') || digits.is_empty() {
                return Err(bad("expected `[index]` with a 0-based whole number"));
            }
            let index = digits
                .parse::<usize>()
                .map_err(|_| bad("array index too large"))?;
            segs.push(Seg::Index(index));
        }
        match chars.next() {
            None => return Ok(segs),
            Some('.') => continue,
            Some(c) => return Err(bad(&format!("unexpected `{c}`"))),
        }
    }
}

/// Render segments as `robots[1].plant.mass_kg` (the form serde_path_to_error and `--set` use).
fn format_path(segs: &[Seg]) -> String {
    let mut out = String::new();
    for seg in segs {
        match seg {
            Seg::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(k);
            }
            Seg::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    out
}

/// Parse an override's value as a TOML value; a bare word that is not TOML becomes a string.
fn parse_value(text: &str) -> Result<Value, String> {
    if text.is_empty() {
        return Err("empty value (write \"\" for an empty string)".to_string());
    }
    match text.parse::<Value>() {
        Ok(v) => Ok(v),
        Err(e) => {
            if text.starts_with(['[', '{', '"', '\'']) {
                Err(format!(
                    "value `{text}` is not valid TOML: {}",
                    e.message().trim()
                ))
            } else {
                Ok(Value::from(text))
            }
        }
    }
}

/// A `--set path.to.field=value` override, applied to the parsed file before deserializing.
///
/// The path is dotted with 0-based `[i]` indices (`robots[0].start_m`, `controller.kind`); the value
/// is a TOML value (`[1, 2, -0.3]`, `0.05`, `true`, `"text"`), a bare word being taken as a string
/// (`controller.kind=pd`). Missing tables on the path are created; an index equal to an array's
/// length appends to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted path, with `[i]` for array elements.
    pub path: String,
    /// The value as TOML (a bare word is taken as a string).
    pub value: String,
}

impl Override {
    /// Build an override from a path and a value text, checking both.
    pub fn new(path: &str, value: &str) -> Result<Self, String> {
        let o = Self {
            path: path.trim().to_string(),
            value: value.trim().to_string(),
        };
        o.segments()?;
        o.toml_value()?;
        Ok(o)
    }

    /// Parse `(path, value)` pairs (the command line's `--set`, e.g. `("sensing.mode",
    /// "truth")`); a bad pair is a [`ScenarioError`] that names it.
    pub fn parse_pairs(pairs: &[(&str, &str)]) -> Result<Vec<Override>, ScenarioError> {
        pairs
            .iter()
            .map(|(p, v)| {
                Override::new(p, v).map_err(|message| ScenarioError::Invalid {
                    issues: vec![ScenarioIssue {
                        origin: IssueOrigin::Set {
                            arg: format!("{p}={v}"),
                        },
                        field: (*p).to_string(),
                        message,
                        severity: Severity::Error,
                    }],
                })
            })
            .collect()
    }

    fn segments(&self) -> Result<Vec<Seg>, String> {
        parse_path(&self.path)
    }

    fn toml_value(&self) -> Result<Value, String> {
        parse_value(&self.value)
    }
}

impl std::str::FromStr for Override {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (path, value) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected path.to.field=value"))?;
        Self::new(path, value).map_err(|e| format!("`{s}`: {e}"))
    }
}

impl fmt::Display for Override {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.path, self.value)
    }
}

/// Where a problem is: a place in the file, or the `--set` override that caused it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum IssueOrigin {
    /// A place in the scenario file.
    File {
        /// The file label given to the loader (usually its path).
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column, in characters.
        column: usize,
    },
    /// A `--set` override, as `path=value`.
    Set {
        /// The override as written.
        arg: String,
    },
}

impl fmt::Display for IssueOrigin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::File { file, line, column } => write!(f, "{file}:{line}:{column}"),
            Self::Set { arg } => write!(f, "--set {arg}"),
        }
    }
}

/// How bad a [`ScenarioIssue`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum Severity {
    /// The scenario cannot run: loading fails.
    #[default]
    Error,
    /// It runs, but probably not as meant (a camera that misses part of the pool, …): loading
    /// succeeds and the warning is kept ([`crate::model::Model::warnings`]; the CLI prints it as
    /// `warning: …`).
    Warning,
}

/// One located problem; displays as `FILE:LINE:COL: FIELD: MESSAGE` (or `--set ARG: FIELD: MESSAGE`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioIssue {
    /// Error or warning.
    pub severity: Severity,
    /// Where it is.
    pub origin: IssueOrigin,
    /// Dotted field path with 0-based indices (`robots[1].plant.mass_kg`); `(syntax)` for a
    /// TOML syntax error.
    pub field: String,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for ScenarioIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}: {}", self.origin, self.field, self.message)
    }
}

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file (with its overrides) is not a valid scenario: one issue per line, in file order.
    #[error("{}", join_lines(issues))]
    Invalid {
        /// Every problem found (at least one): a syntax or type error alone, or all semantic issues.
        issues: Vec<ScenarioIssue>,
    },
}

fn join_lines(issues: &[ScenarioIssue]) -> String {
    issues
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("\n")
}

impl ScenarioError {
    /// The located issues (empty for an I/O error).
    pub fn issues(&self) -> &[ScenarioIssue] {
        match self {
            Self::Io { .. } => &[],
            Self::Invalid { issues } => issues,
        }
    }
}

/// Read, override and validate the scenario at `path` (its warnings are dropped).
pub fn load_scenario(path: &Path, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
    load_scenario_with_warnings(path, overrides).map(|(s, _)| s)
}

/// Read, override and validate the scenario at `path` (at most [`MAX_SCENARIO_BYTES`] of it:
/// a larger file, or an endless one like `/dev/zero`, is refused without reading it all); with
/// it come its located warnings ([`Severity::Warning`], in file order).
pub fn load_scenario_with_warnings(
    path: &Path,
    overrides: &[Override],
) -> Result<(Scenario, Vec<ScenarioIssue>), ScenarioError> {
    use std::io::Read;
    let io = |source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_SCENARIO_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(io)?;
    load_scenario_str_with_warnings(&text, &path.display().to_string(), overrides)
}

/// Most located problems one load reports (the rest are counted in a last line).
pub const MAX_REPORTED_ISSUES: usize = 100;

/// Parse, override and validate scenario `text`; `file_label` names it in errors (its
/// warnings are dropped).
pub fn load_scenario_str(
    text: &str,
    file_label: &str,
    overrides: &[Override],
) -> Result<Scenario, ScenarioError> {
    load_scenario_str_with_warnings(text, file_label, overrides).map(|(s, _)| s)
}

/// Parse, override and validate scenario `text`; `file_label` names it in errors; with the
/// scenario come its located warnings ([`Severity::Warning`], in file order).
pub fn load_scenario_str_with_warnings(
    text: &str,
    file_label: &str,
    overrides: &[Override],
) -> Result<(Scenario, Vec<ScenarioIssue>), ScenarioError> {
    if text.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(invalid(vec![ScenarioIssue {
            origin: IssueOrigin::File {
                file: file_label.to_string(),
                line: 1,
                column: 1,
            },
            field: "(file)".to_string(),
            message: format!(
                "the file is larger than {MAX_SCENARIO_BYTES} bytes (1 MiB), the most a scenario \
                 may hold"
            ),
            severity: Severity::Error,
        }]));
    }
    let spanned = match Document::parse(text.to_string()) {
        Ok(doc) => doc,
        Err(e) => {
            let offset = e.span().map_or(0, |s| s.start);
            let (line, column) = line_column(text, offset);
            return Err(invalid(vec![ScenarioIssue {
                severity: Severity::Error,
                origin: IssueOrigin::File {
                    file: file_label.to_string(),
                    line,
                    column,
                },
                field: SYNTAX_FIELD.to_string(),
                message: e.message().trim().to_string(),
            }]));
        }
    };

    let mut ctx = Locator {
        file: file_label,
        text,
        lines: LineIndex::new(text),
        doc: &spanned,
        overrides: Vec::new(),
    };
    let mut issues = Vec::new();
    let mut doc: Option<DocumentMut> = None;
    for o in overrides {
        let applied = o.segments().and_then(|segs| {
            let value = o.toml_value()?;
            let doc = doc.get_or_insert_with(|| spanned.clone().into_mut());
            apply_override(doc.as_table_mut(), &segs, value)?;
            Ok(segs)
        });
        match applied {
            Ok(segs) => ctx.overrides.push((o.to_string(), segs)),
            Err(message) => issues.push(ScenarioIssue {
                severity: Severity::Error,
                origin: IssueOrigin::Set { arg: o.to_string() },
                field: o.path.clone(),
                message,
            }),
        }
    }
    if !issues.is_empty() {
        return Err(invalid(issues));
    }

    // With overrides the text deserialized is the rendered document, whose spans do not match the
    // file: locate by path then.
    let resolved: String;
    let (de_text, spans_valid) = match &doc {
        Some(d) => {
            resolved = d.to_string();
            (resolved.as_str(), false)
        }
        None => (text, true),
    };
    let scenario = match deserialize(de_text) {
        Ok(s) => s,
        Err((segs, span, message)) => {
            let span = if spans_valid { span } else { None };
            return Err(invalid(vec![ctx.deser_issue(segs, span, &message)]));
        }
    };

    let mut located: Vec<ScenarioIssue> = validate(&scenario)
        .into_iter()
        .map(|issue| ctx.semantic_issue(&issue, Severity::Error))
        .collect();
    // File issues by position, then `--set` issues; the sort is stable.
    if located.is_empty() {
        // Every variant must make a valid scenario too; its problems are located at the
        // `set` entry that caused them.
        for (k, v) in scenario.variants.iter().enumerate() {
            if let Err(e) = scenario.variant(v) {
                located.extend(ctx.variant_issues(k, v, e));
            }
        }
    }
    if located.is_empty() {
        let mut warnings: Vec<ScenarioIssue> = super::warnings(&scenario)
            .into_iter()
            .map(|issue| ctx.semantic_issue(&issue, Severity::Warning))
            .collect();
        warnings.sort_by(|a, b| a.origin.cmp(&b.origin));
        Ok((scenario, warnings))
    } else {
        located.sort_by(|a, b| a.origin.cmp(&b.origin));
        Err(invalid(capped(located, file_label)))
    }
}

/// At most [`MAX_REPORTED_ISSUES`] of `issues`, and a last line counting the others.
fn capped(mut issues: Vec<ScenarioIssue>, file_label: &str) -> Vec<ScenarioIssue> {
    if issues.len() > MAX_REPORTED_ISSUES {
        let more = issues.len() - MAX_REPORTED_ISSUES;
        issues.truncate(MAX_REPORTED_ISSUES);
        let origin = issues.last().map_or_else(
            || IssueOrigin::File {
                file: file_label.to_string(),
                line: 1,
                column: 1,
            },
            |i| i.origin.clone(),
        );
        issues.push(ScenarioIssue {
            origin,
            field: "(more)".to_string(),
            message: format!("and {more} more problems"),
            severity: Severity::Error,
        });
    }
    issues
}

/// `message` with every long number shortened to exponent form (`1e308`, not 309 digits);
/// text between backticks (names, values as written) is left as it is.
fn short_numbers(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut quoted = false;
    let mut rest = message;
    while let Some(c) = rest.chars().next() {
        if c == '`' {
            quoted = !quoted;
        }
        let starts_number = !quoted
            && (c.is_ascii_digit()
                || (c == '-' && rest[1..].starts_with(|d: char| d.is_ascii_digit())))
            && !out.ends_with(|p: char| p.is_alphanumeric() || p == '_' || p == '.');
        if starts_number {
            let len = rest
                .char_indices()
                .skip(1)
                .find(|&(_, d)| !(d.is_ascii_digit() || d == '.'))
                .map_or(rest.len(), |(i, _)| i);
            let token = rest[..len].trim_end_matches('.');
            let digits = token.chars().filter(char::is_ascii_digit).count();
            match token.parse::<f64>() {
                Ok(v) if digits > 12 => out.push_str(&super::bounds::num(v)),
                _ => out.push_str(token),
            }
            rest = &rest[token.len()..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

/// Byte offsets of the starts of lines, for line and column numbers in O(log n).
struct LineIndex {
    starts: Vec<usize>,
}

impl LineIndex {
    fn new(text: &str) -> Self {
        let mut starts = vec![0];
        starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        Self { starts }
    }

    /// 1-based line and column (in characters) of byte `offset` in `text`.
    fn locate(&self, text: &str, offset: usize) -> (usize, usize) {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let line = self.starts.partition_point(|&s| s <= offset);
        let start = self.starts[line.saturating_sub(1)];
        (line, text[start..offset].chars().count() + 1)
    }
}

/// The scenario as TOML, all defaults filled in: what a run writes as its resolved scenario.
/// Loading the result gives back an equal [`Scenario`].
pub fn resolved_toml(scenario: &Scenario) -> Result<String, toml::ser::Error> {
    toml::to_string_pretty(scenario)
}

fn invalid(issues: Vec<ScenarioIssue>) -> ScenarioError {
    ScenarioError::Invalid { issues }
}

/// A deserialization failure: the failing path, toml's span and serde's message.
type DeError = (Vec<Seg>, Option<Range<usize>>, String);

/// Deserialize `text` as a [`Scenario`].
fn deserialize(text: &str) -> Result<Scenario, DeError> {
    let de = toml::de::Deserializer::parse(text)
        .map_err(|e| (Vec::new(), e.span(), e.message().to_string()))?;
    serde_path_to_error::deserialize::<_, Scenario>(de).map_err(|e| {
        let segs = e
            .path()
            .iter()
            .map(|s| match s {
                serde_path_to_error::Segment::Seq { index } => Seg::Index(*index),
                serde_path_to_error::Segment::Map { key } => Seg::Key(key.clone()),
                serde_path_to_error::Segment::Enum { variant } => Seg::Key(variant.clone()),
                serde_path_to_error::Segment::Unknown => Seg::Key("?".to_string()),
            })
            .collect();
        (segs, e.inner().span(), e.inner().message().to_string())
    })
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

// ---------------------------------------------------------------------------------------------
// Applying overrides to the document.

/// A place in the mutable document that can hold a value.
enum Slot<'a> {
    Item(&'a mut Item),
    Value(&'a mut Value),
    /// An element of an array of tables.
    Table(&'a mut Table),
}

fn describe_item(item: &Item) -> &'static str {
    match item {
        Item::None => "nothing",
        Item::Table(_) => "a table",
        Item::ArrayOfTables(_) => "an array of tables",
        Item::Value(v) => describe_value(v),
    }
}

fn describe_value(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date-time",
        Value::Array(_) => "an array",
        Value::InlineTable(_) => "a table",
    }
}

fn apply_override(root: &mut Table, segs: &[Seg], value: Value) -> Result<(), String> {
    set_at(Slot::Table(root), segs, value, 0, segs)
}

/// Set `value` at `segs` below `slot`; `done` segments of `full` lead to `slot` (for messages).
fn set_at(
    slot: Slot<'_>,
    segs: &[Seg],
    value: Value,
    done: usize,
    full: &[Seg],
) -> Result<(), String> {
    let here = || {
        if done == 0 {
            "the top level".to_string()
        } else {
            format!("`{}`", format_path(&full[..done]))
        }
    };
    let Some((first, rest)) = segs.split_first() else {
        match slot {
            Slot::Item(item) => *item = Item::Value(value),
            Slot::Value(v) => *v = value,
            Slot::Table(t) => match value {
                Value::InlineTable(it) => *t = it.into_table(),
                other => {
                    return Err(format!(
                        "{} is an element of an array of tables: expected a table, found {}",
                        here(),
                        describe_value(&other)
                    ))
                }
            },
        }
        return Ok(());
    };
    match first {
        Seg::Key(key) => match slot {
            Slot::Table(t) | Slot::Item(Item::Table(t)) => {
                if rest.is_empty() {
                    t.insert(key, Item::Value(value));
                    return Ok(());
                }
                if !t.contains_key(key) {
                    let fresh = match rest {
                        [Seg::Index(_)] => Item::Value(Value::Array(Array::new())),
                        [Seg::Index(_), ..] => Item::ArrayOfTables(ArrayOfTables::new()),
                        _ => Item::Table(Table::new()),
                    };
                    t.insert(key, fresh);
                }
                let child = t
                    .get_mut(key)
                    .ok_or_else(|| format!("cannot create `{key}` in {}", here()))?;
                set_at(Slot::Item(child), rest, value, done + 1, full)
            }
            Slot::Item(Item::Value(Value::InlineTable(t))) | Slot::Value(Value::InlineTable(t)) => {
                set_in_inline(t, key, rest, value, done, full)
            }
            Slot::Item(other) => Err(format!(
                "{} is {}, not a table: it has no field `{key}`",
                here(),
                describe_item(other)
            )),
            Slot::Value(other) => Err(format!(
                "{} is {}, not a table: it has no field `{key}`",
                here(),
                describe_value(other)
            )),
        },
        Seg::Index(index) => {
            let index = *index;
            match slot {
                Slot::Item(Item::ArrayOfTables(a)) => {
                    let len = a.len();
                    if index > len {
                        return Err(out_of_range(&here(), index, len));
                    }
                    if index == len {
                        a.push(Table::new());
                    }
                    let t = a
                        .get_mut(index)
                        .ok_or_else(|| out_of_range(&here(), index, len))?;
                    set_at(Slot::Table(t), rest, value, done + 1, full)
                }
                Slot::Item(Item::Value(Value::Array(a))) | Slot::Value(Value::Array(a)) => {
                    let len = a.len();
                    if index > len {
                        return Err(out_of_range(&here(), index, len));
                    }
                    if index == len {
                        if rest.is_empty() {
                            a.push(value);
                            return Ok(());
                        }
                        a.push(Value::InlineTable(InlineTable::new()));
                    }
                    let v = a
                        .get_mut(index)
                        .ok_or_else(|| out_of_range(&here(), index, len))?;
                    set_at(Slot::Value(v), rest, value, done + 1, full)
                }
                Slot::Item(other) => Err(format!(
                    "{} is {}, not an array: it has no element [{index}]",
                    here(),
                    describe_item(other)
                )),
                Slot::Value(other) => Err(format!(
                    "{} is {}, not an array: it has no element [{index}]",
                    here(),
                    describe_value(other)
                )),
                Slot::Table(_) => Err(format!(
                    "{} is a table, not an array: it has no element [{index}]",
                    here()
                )),
            }
        }
    }
}

fn set_in_inline(
    t: &mut InlineTable,
    key: &str,
    rest: &[Seg],
    value: Value,
    done: usize,
    full: &[Seg],
) -> Result<(), String> {
    if rest.is_empty() {
        t.insert(key, value);
        return Ok(());
    }
    if !t.contains_key(key) {
        let fresh = match rest.first() {
            Some(Seg::Index(_)) => Value::Array(Array::new()),
            _ => Value::InlineTable(InlineTable::new()),
        };
        t.insert(key, fresh);
    }
    let child = t
        .get_mut(key)
        .ok_or_else(|| format!("cannot create `{key}`"))?;
    set_at(Slot::Value(child), rest, value, done + 1, full)
}

fn out_of_range(here: &str, index: usize, len: usize) -> String {
    format!("index [{index}] is out of range: {here} has {len} element(s) (an index equal to the length appends)")
}

// ---------------------------------------------------------------------------------------------
// Locating paths.

/// What kind of problem a path names, which decides what to point at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    /// The value at the path.
    Value,
    /// The key at the path (an unknown field).
    Key,
    /// The table at the path, which lacks a field.
    MissingIn,
}

/// A node of the spanned document.
#[derive(Clone, Copy)]
enum Node<'a> {
    Item(&'a Item),
    Table(&'a Table),
    Value(&'a Value),
}

impl<'a> Node<'a> {
    fn span(self) -> Option<Range<usize>> {
        match self {
            Node::Item(i) => i.span(),
            Node::Table(t) => t.span(),
            Node::Value(v) => v.span(),
        }
    }

    fn child(self, seg: &Seg) -> Option<(Node<'a>, Option<Range<usize>>)> {
        match seg {
            Seg::Key(k) => {
                let table: &dyn toml_edit::TableLike = match self {
                    Node::Item(i) => i.as_table_like()?,
                    Node::Table(t) => t,
                    Node::Value(v) => v.as_inline_table()?,
                };
                let item = table.get(k)?;
                Some((Node::Item(item), table.key(k).and_then(|k| k.span())))
            }
            Seg::Index(i) => {
                let array = match self {
                    Node::Item(Item::ArrayOfTables(a)) => {
                        return a.get(*i).map(|t| (Node::Table(t), None))
                    }
                    Node::Item(Item::Value(Value::Array(a))) | Node::Value(Value::Array(a)) => a,
                    _ => return None,
                };
                array.get(*i).map(|v| (Node::Value(v), None))
            }
        }
    }
}

/// How far a path exists in the file, and the spans of the deepest node found.
struct Walk {
    depth: usize,
    span: Option<Range<usize>>,
    key_span: Option<Range<usize>>,
}

struct Locator<'a> {
    file: &'a str,
    text: &'a str,
    lines: LineIndex,
    doc: &'a Document<String>,
    /// Applied overrides: the argument as written and its path.
    overrides: Vec<(String, Vec<Seg>)>,
}

impl Locator<'_> {
    fn walk(&self, segs: &[Seg]) -> Walk {
        let mut node = Node::Table(self.doc.as_table());
        let mut walk = Walk {
            depth: 0,
            span: Some(0..0),
            key_span: None,
        };
        for seg in segs {
            let Some((next, key_span)) = node.child(seg) else {
                break;
            };
            node = next;
            walk = Walk {
                depth: walk.depth + 1,
                span: next.span().or_else(|| key_span.clone()).or(walk.span),
                key_span,
            };
        }
        walk
    }

    /// The `--set` that explains `segs` better than the file does, if any (the latest wins).
    fn blame_override(&self, segs: &[Seg], target: Target, file_depth: usize) -> Option<&str> {
        self.overrides.iter().rev().find_map(|(arg, o)| {
            let common = segs.iter().zip(o).take_while(|(a, b)| a == b).count();
            let inside = segs.starts_with(o);
            let covers = target != Target::MissingIn && o.starts_with(segs);
            (inside || covers || common > file_depth).then_some(arg.as_str())
        })
    }

    fn origin(&self, segs: &[Seg], target: Target, span: Option<Range<usize>>) -> IssueOrigin {
        let walk = self.walk(segs);
        if let Some(arg) = self.blame_override(segs, target, walk.depth) {
            return IssueOrigin::Set {
                arg: arg.to_string(),
            };
        }
        let offset = span
            .or_else(|| {
                if target == Target::Key && walk.depth == segs.len() {
                    walk.key_span.clone().or(walk.span.clone())
                } else {
                    walk.span.clone()
                }
            })
            .map_or(0, |s| s.start);
        let (line, column) = self.lines.locate(self.text, offset);
        IssueOrigin::File {
            file: self.file.to_string(),
            line,
            column,
        }
    }

    fn deser_issue(
        &self,
        segs: Vec<Seg>,
        span: Option<Range<usize>>,
        message: &str,
    ) -> ScenarioIssue {
        let human = humanize(message);
        let (target, field) = match &human.missing {
            Some(name) => {
                let mut full = segs.clone();
                full.push(Seg::Key(name.clone()));
                (Target::MissingIn, format_path(&full))
            }
            None if human.unknown_key => (Target::Key, format_path(&segs)),
            None => (Target::Value, format_path(&segs)),
        };
        let field = if field.is_empty() {
            SYNTAX_FIELD.to_string()
        } else {
            field
        };
        ScenarioIssue {
            severity: Severity::Error,
            origin: self.origin(&segs, target, span),
            field,
            message: short_numbers(&human.message),
        }
    }

    fn semantic_issue(&self, issue: &FieldIssue, severity: Severity) -> ScenarioIssue {
        let segs = parse_path(&issue.path).unwrap_or_default();
        ScenarioIssue {
            severity,
            origin: self.origin(&segs, Target::Value, None),
            field: issue.path.clone(),
            message: short_numbers(&issue.message),
        }
    }

    /// The problems of variant `k` (`error`), each located at the `set` entry that caused it
    /// (the one its `--set`-style origin or its field names), else at the variant's table.
    fn variant_issues(
        &self,
        k: usize,
        v: &super::VariantConfig,
        error: ScenarioError,
    ) -> Vec<ScenarioIssue> {
        let table = vec![Seg::Key("variants".to_string()), Seg::Index(k)];
        let entry = |key: &str| {
            let mut segs = table.clone();
            segs.push(Seg::Key("set".to_string()));
            segs.push(Seg::Key(key.to_string()));
            segs
        };
        let keys: Vec<(String, Option<String>)> = v
            .set
            .iter()
            .map(|(path, value)| {
                let arg = Override::new(path, &value.to_string())
                    .ok()
                    .map(|o| o.to_string());
                (path.clone(), arg)
            })
            .collect();
        let blame = |issue: &ScenarioIssue| -> Option<&str> {
            if let IssueOrigin::Set { arg } = &issue.origin {
                if let Some((key, _)) = keys.iter().find(|(_, a)| a.as_deref() == Some(arg)) {
                    return Some(key);
                }
            }
            let field = parse_path(&issue.field).ok()?;
            keys.iter()
                .filter(|(key, _)| {
                    parse_path(key).is_ok_and(|p| field.starts_with(&p) || p.starts_with(&field))
                })
                .map(|(key, _)| key.as_str())
                .next()
        };
        let issues = match error {
            ScenarioError::Io { source, .. } => vec![ScenarioIssue {
                origin: IssueOrigin::Set { arg: String::new() },
                field: "(scenario)".to_string(),
                message: source.to_string(),
                severity: Severity::Error,
            }],
            ScenarioError::Invalid { issues } => issues,
        };
        issues
            .iter()
            .map(|issue| {
                let segs = blame(issue).map_or_else(|| table.clone(), entry);
                ScenarioIssue {
                    origin: self.origin(&segs, Target::Value, None),
                    field: issue.field.clone(),
                    message: format!("{} (in variant `{}`)", issue.message, v.name),
                    severity: Severity::Error,
                }
            })
            .collect()
    }
}

// ---------------------------------------------------------------------------------------------
// Turning serde's messages into ones a user can act on.

struct Human {
    message: String,
    /// `missing field `x``: the missing name.
    missing: Option<String>,
    unknown_key: bool,
}

/// The names between backticks in `text`.
fn backticked(text: &str) -> Vec<&str> {
    text.split('`').skip(1).step_by(2).collect()
}

/// The most similar of `candidates` to `word`, if similar enough.
fn suggest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    candidates
        .iter()
        .map(|c| (strsim::jaro_winkler(word, c), *c))
        .filter(|(score, _)| *score >= SUGGEST_SIMILARITY)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

fn list(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// serde's name of an expected type in plain words.
fn expected_words(expected: &str) -> String {
    let e = expected.trim();
    match e {
        "f64" | "f32" => "a number".to_string(),
        "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number ≥ 0".to_string(),
        "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number".to_string(),
        "a sequence" => "an array".to_string(),
        "a map" => "a table".to_string(),
        _ if e.starts_with("struct ") => "a table".to_string(),
        _ if e.starts_with("enum ") => "one of the named values (a string)".to_string(),
        _ => e.to_string(),
    }
}

/// serde's description of an unexpected value in plain words.
fn found_words(found: &str) -> String {
    let f = found.trim();
    if let Some(rest) = f.strip_prefix("string ") {
        format!("a string {rest}")
    } else if let Some(rest) = f.strip_prefix("floating point ") {
        format!("a number {}", rest.trim_matches('`'))
    } else if let Some(rest) = f.strip_prefix("integer ") {
        format!("a number {}", rest.trim_matches('`'))
    } else if let Some(rest) = f.strip_prefix("boolean ") {
        format!("a boolean {}", rest.trim_matches('`'))
    } else {
        match f {
            "sequence" => "an array".to_string(),
            "map" => "a table".to_string(),
            _ => f.to_string(),
        }
    }
}

/// [`humanize_parts`] with any line break in the message (a quoted key or string value may
/// hold one) written as `\n`: an error stays on one line, the one that names its place.
fn humanize(message: &str) -> Human {
    let mut h = humanize_parts(message);
    if h.message.contains(['\n', '\r']) {
        h.message = h.message.replace('\n', "\\n").replace('\r', "\\r");
    }
    h
}

fn humanize_parts(message: &str) -> Human {
    let plain = |message: String| Human {
        message,
        missing: None,
        unknown_key: false,
    };
    if let Some(rest) = message.strip_prefix("unknown field ") {
        let names = backticked(rest);
        let Some((field, expected)) = names.split_first() else {
            return plain(message.to_string());
        };
        let text = if expected.is_empty() {
            format!("unknown field `{field}`: this table takes no fields")
        } else if let Some(best) = suggest(field, expected) {
            format!("unknown field `{field}`, did you mean `{best}`?")
        } else {
            format!(
                "unknown field `{field}`, expected one of {}",
                list(expected)
            )
        };
        return Human {
            message: text,
            missing: None,
            unknown_key: true,
        };
    }
    if let Some(rest) = message.strip_prefix("missing field ") {
        if let Some(name) = backticked(rest).first() {
            return Human {
                message: format!("missing required field `{name}`"),
                missing: Some(name.to_string()),
                unknown_key: false,
            };
        }
    }
    if let Some(rest) = message.strip_prefix("unknown variant ") {
        let names = backticked(rest);
        if let Some((value, expected)) = names.split_first() {
            let options = if expected.is_empty() {
                "no value is accepted here".to_string()
            } else {
                format!("expected one of {}", list(expected))
            };
            let text = match suggest(value, expected) {
                Some(best) => {
                    format!("unknown value `{value}`, did you mean `{best}`? ({options})")
                }
                None => format!("unknown value `{value}`, {options}"),
            };
            return plain(text);
        }
    }
    for prefix in ["invalid type: ", "invalid value: "] {
        if let Some(rest) = message.strip_prefix(prefix) {
            if let Some((found, expected)) = rest.rsplit_once(", expected ") {
                let expected = expected_words(expected);
                let hint = if found.starts_with("floating point") && expected.contains("whole") {
                    " (write a whole number without a decimal point)"
                } else {
                    ""
                };
                return plain(format!(
                    "expected {expected}, found {}{hint}",
                    found_words(found)
                ));
            }
        }
    }
    // toml's own message for a non-string where a named value (an enum) is expected.
    if message.trim() == "wanted string or table" {
        return plain("expected one of the allowed names, as a string".to_string());
    }
    if let Some(rest) = message.strip_prefix("invalid length ") {
        if let Some((n, expected)) = rest.split_once(", expected ") {
            let n = n.trim();
            let elements = if n == "1" { "element" } else { "elements" };
            return plain(format!(
                "expected {}, found an array of {n} {elements}",
                expected_words(expected)
            ));
        }
    }
    plain(message.trim().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_parse_and_print_back() {
        for p in ["robots[0].start_m", "controller.kind", "a[1][2].b-c", "x"] {
            let segs = parse_path(p).unwrap();
            assert_eq!(format_path(&segs), p);
        }
        assert_eq!(
            parse_path("robots[0].start_m").unwrap(),
            vec![
                Seg::Key("robots".into()),
                Seg::Index(0),
                Seg::Key("start_m".into())
            ]
        );
        for bad in ["", ".a", "a.", "a[", "a[x]", "a[1", "a b", "a..b"] {
            assert!(parse_path(bad).is_err(), "{bad:?} parsed");
        }
    }

    #[test]
    fn override_values_are_toml_or_bare_strings() {
        let o: Override = "robots[0].start_m=[1,2,-0.3]".parse().unwrap();
        assert_eq!(o.path, "robots[0].start_m");
        assert!(o.toml_value().unwrap().is_array());
        let o: Override = "controller.kind=pd".parse().unwrap();
        assert_eq!(o.toml_value().unwrap().as_str(), Some("pd"));
        let o: Override = "duration_s = 2.5".parse().unwrap();
        assert_eq!(o.toml_value().unwrap().as_float(), Some(2.5));
        assert!("robots[0].start_m=[1,2".parse::<Override>().is_err());
        assert!("no_equals".parse::<Override>().is_err());
        assert!("a=".parse::<Override>().is_err());
        assert!("a[=1".parse::<Override>().is_err());
    }

    #[test]
    fn overrides_create_tables_and_append() {
        let text = "name = \"a\"\n[[robots]]\nstart_m = [1, 1, -0.5]\n[[robots]]\nstart_m = [2, 1, -0.5]\n";
        let mut doc: DocumentMut = text.parse().unwrap();
        let set = |doc: &mut DocumentMut, p: &str, v: &str| {
            apply_override(
                doc.as_table_mut(),
                &parse_path(p).unwrap(),
                parse_value(v).unwrap(),
            )
        };
        set(&mut doc, "robots[0].plant.mass_kg", "7").unwrap();
        set(&mut doc, "robots[2].start_m", "[3, 1, -0.5]").unwrap();
        set(&mut doc, "robots[1].start_m[2]", "-0.4").unwrap();
        set(&mut doc, "pool.length_m", "5").unwrap();
        set(&mut doc, "currents.steady.velocity_mps[0]", "0.1").unwrap();
        assert!(set(&mut doc, "robots[5].start_m", "[0,0,0]").is_err());
        assert!(set(&mut doc, "name.x", "1").is_err());
        // The rendered document must attach the new sub-table to robots[0], not to the last robot.
        let value: toml::Table = toml::from_str(&doc.to_string()).unwrap();
        let robots = value["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 3);
        assert_eq!(robots[0]["plant"]["mass_kg"].as_integer(), Some(7));
        assert!(robots[1].get("plant").is_none());
        assert_eq!(robots[1]["start_m"][2].as_float(), Some(-0.4));
        assert_eq!(value["pool"]["length_m"].as_integer(), Some(5));
        assert_eq!(
            value["currents"]["steady"]["velocity_mps"][0].as_float(),
            Some(0.1)
        );
    }

    #[test]
    fn a_value_with_a_line_break_is_reported_on_one_line() {
        // Found by the fuzz test: `--set robots[0].reference.kind="line\nbreak"`.
        let h = humanize("unknown variant `line\nbreak`, expected one of `hold`, `line`");
        assert!(!h.message.contains('\n'), "{}", h.message);
        assert!(h.message.contains("`line\\nbreak`"), "{}", h.message);
    }

    #[test]
    fn messages_are_rewritten() {
        assert_eq!(
            humanize("invalid type: string \"x\", expected f64").message,
            "expected a number, found a string \"x\""
        );
        let h = humanize("unknown field `raduis_m`, expected one of `id`, `radius_m`, `path`");
        assert!(h.unknown_key);
        assert_eq!(
            h.message,
            "unknown field `raduis_m`, did you mean `radius_m`?"
        );
        let h = humanize("unknown field `zzz`, expected one of `id`, `radius_m`");
        assert!(h.message.contains("expected one of `id`, `radius_m`"));
        let h = humanize("missing field `speed_mps`");
        assert_eq!(h.missing.as_deref(), Some("speed_mps"));
        assert!(humanize("unknown variant `opn`, expected `pool` or `open`")
            .message
            .contains("did you mean `open`?"));
        assert_eq!(
            humanize("invalid type: floating point `1.0`, expected u64").message,
            "expected a whole number ≥ 0, found a number 1.0 \
             (write a whole number without a decimal point)"
        );
        assert!(humanize("wanted string or table")
            .message
            .contains("allowed names"));
        assert_eq!(
            humanize("invalid length 2, expected an array of length 3").message,
            "expected an array of length 3, found an array of 2 elements"
        );
    }

    #[test]
    fn line_column_counts_characters() {
        let text = "ab\nçd = 1\n";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 3), (2, 1));
        assert_eq!(line_column(text, 5), (2, 2));
        assert_eq!(line_column(text, 999), (3, 1));
    }
}
