//! Reading scenario files: parse, override, validate, with located errors.
//! Placeholder: the scenario work replaces it with located, did-you-mean errors.

use std::path::{Path, PathBuf};

use super::Scenario;

/// A `--set path.to.field=value` override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted path, with `[i]` for array elements.
    pub path: String,
    /// The value as TOML (a bare word is taken as a string).
    pub value: String,
}

impl std::str::FromStr for Override {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (path, value) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected path.to.field=value"))?;
        Ok(Self {
            path: path.trim().to_string(),
            value: value.trim().to_string(),
        })
    }
}

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a valid scenario.
    #[error("{file}:{line}:{column}: {field}: {message}")]
    Invalid {
        /// The file (or `--set`).
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Dotted field path.
        field: String,
        /// What was wrong and what was expected.
        message: String,
    },
}

/// Read, override and validate the scenario at `path`.
pub fn load_scenario(path: &Path, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_scenario_str(&text, &path.display().to_string(), overrides)
}

/// Parse, override and validate scenario `text`; `file` names it in errors.
pub fn load_scenario_str(
    text: &str,
    file: &str,
    _overrides: &[Override],
) -> Result<Scenario, ScenarioError> {
    toml::from_str::<Scenario>(text).map_err(|e| ScenarioError::Invalid {
        file: file.to_string(),
        line: 0,
        column: 0,
        field: String::new(),
        message: e.message().to_string(),
    })
}
