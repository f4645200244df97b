//! The error every subcommand returns: a one-line message and its exit status.

use std::fmt;

/// A failed subcommand: what to print (one line) and how to exit.
#[derive(Debug)]
pub enum CliError {
    /// Bad input: unreadable or invalid file, invalid flag value (exit status 2).
    Input(String),
    /// The pose cannot be reached (exit status 1).
    Unreachable(String),
    /// Output could not be written (exit status 1).
    Output(std::io::Error),
    /// The system refused a resource, e.g. worker threads (exit status 1).
    System(String),
    /// SIGINT ended the run early; its checkpoint is kept (`prfit synth`, exit status 130).
    Interrupted(String),
}

impl CliError {
    /// The process exit status of this error (see `--help`).
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Unreachable(_) | CliError::Output(_) | CliError::System(_) => 1,
            CliError::Interrupted(_) => 130,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            CliError::Input(m)
            | CliError::Unreachable(m)
            | CliError::System(m)
            | CliError::Interrupted(m) => m.clone(),
            CliError::Output(e) => format!("cannot write output: {e}"),
        };
        // One line, whatever the source produced.
        f.write_str(&text.replace('\n', "; "))
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError::Output(e)
    }
}
