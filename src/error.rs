//! The library's error type: one enum, each variant with the fields a caller needs to
//! say what went wrong in one line.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong at the library boundary.
#[derive(Debug)]
pub enum Error {
    /// A configuration value is out of range or inconsistent.
    Config {
        /// Dotted path of the offending key, e.g. `restitution.eps`.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A configuration file could not be parsed (syntax, unknown key, wrong type).
    ConfigParse {
        /// Where the text came from.
        source: String,
        /// serde_json's description, which names line and column.
        message: String,
    },
    /// The initial placement could not reach the requested packing fraction.
    Placement {
        /// Disks placed before giving up.
        placed: u64,
        /// Disks requested.
        requested: u64,
        /// Requested packing fraction.
        eta: f64,
    },
    /// An output file exists and overwriting was not allowed.
    OutputExists(PathBuf),
    /// A file could not be opened, read, created or written.
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// The MCAP layer refused to write or read.
    Mcap {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error text.
        message: String,
    },
    /// The physics cannot go on (e.g. inelastic collapse); what was recorded is kept.
    Physics(String),
    /// Recording stopped mid-run (e.g. the disk is full); the file keeps what was
    /// written before.
    Recording {
        /// The log.
        path: PathBuf,
        /// Why (the underlying error's text).
        message: String,
    },
    /// A program granlog started (e.g. a benchmark run) failed.
    Child {
        /// The command line.
        command: String,
        /// What went wrong (its stderr, trimmed).
        message: String,
    },
    /// A command-line argument out of range (named without its dashes).
    Argument {
        /// The flag, e.g. `at`.
        name: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A request outside what a (healthy) log holds, e.g. a time past its end.
    OutOfRange {
        /// The log.
        path: PathBuf,
        /// What was asked and what the log holds.
        message: String,
    },
    /// A sweep file that cannot be planned, or a sweep directory that does not hold
    /// what its manifest says: one line per problem (every bad point of a sweep is
    /// named before anything runs).
    Sweep {
        /// The sweep file or directory.
        source: String,
        /// Each problem, in one line.
        problems: Vec<String>,
    },
    /// A file is not a (readable) granlog log.
    BadLog {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

impl Error {
    /// Shorthand for [`Error::Config`].
    pub fn config(key: &str, message: impl Into<String>) -> Self {
        Error::Config {
            key: key.to_string(),
            message: message.into(),
        }
    }

    /// Shorthand for [`Error::Argument`].
    pub fn argument(name: &str, message: impl Into<String>) -> Self {
        Error::Argument {
            name: name.to_string(),
            message: message.into(),
        }
    }

    /// Shorthand for [`Error::BadLog`].
    pub fn bad_log(path: &std::path::Path, message: impl Into<String>) -> Self {
        Error::BadLog {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Config { key, message } => write!(f, "invalid config: {key}: {message}"),
            Error::ConfigParse { source, message } => {
                write!(f, "cannot parse config {source}: {message}")
            }
            Error::Placement {
                placed,
                requested,
                eta,
            } => write!(
                f,
                "cannot place {requested} disks without overlap at eta = {eta} \
                 (random sequential addition stalled after {placed}); \
                 use a lower packing fraction (RSA jams near eta = 0.547)"
            ),
            Error::OutputExists(path) => write!(
                f,
                "{} already exists; pass --force to overwrite it",
                path.display()
            ),
            Error::Io { path, error } => write!(f, "{}: {error}", path.display()),
            Error::Mcap { path, message } => write!(f, "{}: MCAP error: {message}", path.display()),
            Error::Physics(message) => write!(f, "{message}"),
            Error::Child { command, message } => write!(f, "`{command}` failed: {message}"),
            Error::Recording { path, message } => write!(
                f,
                "{}: recording stopped: {message}; the file keeps what was written before \
                 (`granlog recover {} NEW.mcap` finalizes a copy)",
                path.display(),
                path.display()
            ),
            // A positional argument is named in capitals (OUTPUT), an option without its dashes.
            Error::Argument { name, message }
                if name.starts_with(|c: char| c.is_ascii_uppercase()) =>
            {
                write!(f, "{name}: {message}")
            }
            Error::Argument { name, message } => write!(f, "--{name}: {message}"),
            Error::OutOfRange { path, message } => write!(f, "{}: {message}", path.display()),
            Error::Sweep { source, problems } => {
                let lines: Vec<String> = problems
                    .iter()
                    .map(|p| format!("sweep {source}: {p}"))
                    .collect();
                write!(f, "{}", lines.join("\n"))
            }
            Error::BadLog { path, message } => {
                write!(
                    f,
                    "{}: not a readable granlog log: {message}",
                    path.display()
                )
            }
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { error, .. } => Some(error),
            _ => None,
        }
    }
}

/// The library's result type.
pub type Result<T> = std::result::Result<T, Error>;
