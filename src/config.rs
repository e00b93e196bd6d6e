//! Shared vocabulary for configuration checks. Each module that owns a configuration section
//! validates it and reports [`ConfigProblem`]s; [`crate::profile`] adds the file name and
//! turns them into one clear error.

/// One thing wrong with a configuration value: the dotted key (`mpc.horizon`,
/// `drone[2].start`) and why it is wrong, in words an operator understands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigProblem {
    /// Dotted path of the offending key inside the profile.
    pub key: String,
    /// What is wrong and what would be right.
    pub reason: String,
}

impl ConfigProblem {
    /// A problem with `key`, for `reason`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

impl std::fmt::Display for ConfigProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.reason)
    }
}

/// Push a problem unless `lo <= value <= hi` (and finite).
pub fn check_range(
    problems: &mut Vec<ConfigProblem>,
    key: &str,
    value: f64,
    lo: f64,
    hi: f64,
    unit: &str,
) {
    if !value.is_finite() || value < lo || value > hi {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        problems.push(ConfigProblem::new(
            key,
            format!("{value}{unit} is out of range; expected {lo} ..= {hi}{unit}"),
        ));
    }
}
