//! Semantic validation of a parsed scenario. Placeholder: the scenario work fills this in.

use super::Scenario;

/// One semantic problem: the dotted field path (`robots[1].plant.mass_kg`) and what was expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldIssue {
    /// Dotted path with 0-based array indices, as in `--set`.
    pub path: String,
    /// What is wrong and what was expected.
    pub message: String,
}

/// Every semantic problem of `scenario`, in file order.
pub fn validate(_scenario: &Scenario) -> Vec<FieldIssue> {
    Vec::new()
}
