//! Errors that name where the input went wrong.

use std::path::PathBuf;

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// A line of a text log is not what its format says.
    #[error("{source_name}:{line}: {message}")]
    Line {
        /// The file (or other source) name.
        source_name: String,
        /// 1-based line number.
        line: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// A binary log is damaged at a byte offset, or a message in it does not decode.
    #[error("{source_name}: {place}: {message}")]
    Binary {
        /// The file (or other source) name.
        source_name: String,
        /// Where: `byte 1234` or `message 56 on /scan`.
        place: String,
        /// What was wrong.
        message: String,
    },
    /// The format could not be recognised or is not readable.
    #[error("{source_name}: {message}")]
    Format {
        /// The file (or other source) name.
        source_name: String,
        /// What was wrong.
        message: String,
    },
}
