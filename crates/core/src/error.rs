//! Errors in user input. Each names the file, the place in it (line, key or column) and what was
//! expected, so that a user can fix the input without reading the code.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{}: cannot read: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },

    #[error("{}: cannot write: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },

    #[error("{}:{line}:{column}: {message}", file.display())]
    Syntax { file: PathBuf, line: usize, column: usize, message: String },

    #[error("{}:{line}: unknown key `{key}`{}", file.display(), expected_clause(expected))]
    UnknownKey { file: PathBuf, line: usize, key: String, expected: String },

    #[error("{}:{line}: key `{key}`: wrong type: {message}", file.display())]
    WrongType { file: PathBuf, line: usize, key: String, message: String },

    #[error("{}: key `{key}` is required{}", file.display(), expected_clause(expected))]
    MissingKey { file: PathBuf, key: String, expected: String },

    #[error("{}: key `{key}`: unit \"{unit}\" is not a unit of {dimension}; expected one of {expected}", file.display())]
    WrongUnit { file: PathBuf, key: String, unit: String, dimension: String, expected: String },

    #[error("{}: key `{key}` = {value}: out of range, expected {expected}", file.display())]
    OutOfRange { file: PathBuf, key: String, value: String, expected: String },

    #[error("{}: key `{key}`: {message}", file.display())]
    Invalid { file: PathBuf, key: String, message: String },

    #[error("{}:{line}: {message}", file.display())]
    Table { file: PathBuf, line: usize, message: String },

    #[error("{}: {message}", file.display())]
    File { file: PathBuf, message: String },
}

fn expected_clause(expected: &str) -> String {
    if expected.is_empty() {
        String::new()
    } else {
        format!("; expected {expected}")
    }
}

impl InputError {
    /// A short name of the error class, stable for tests and for `--json` error output.
    pub fn kind(&self) -> &'static str {
        match self {
            InputError::Read { .. } => "read",
            InputError::Write { .. } => "write",
            InputError::Syntax { .. } => "syntax",
            InputError::UnknownKey { .. } => "unknown_key",
            InputError::WrongType { .. } => "wrong_type",
            InputError::MissingKey { .. } => "missing_key",
            InputError::WrongUnit { .. } => "wrong_unit",
            InputError::OutOfRange { .. } => "out_of_range",
            InputError::Invalid { .. } => "invalid",
            InputError::Table { .. } => "table",
            InputError::File { .. } => "file",
        }
    }
}
