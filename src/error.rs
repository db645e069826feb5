//! The library's error type. Caller bugs (a mask of the wrong length, an action
//! index out of range) are panics documented on the function, not variants here.

use std::path::PathBuf;

/// Everything that can go wrong in the library for reasons outside the caller's code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value is out of its allowed range; `field` is its TOML key path.
    #[error("invalid config field `{field}`: {message}")]
    Config {
        /// Dotted path of the offending field, e.g. `env.dv_max_km_s`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A TOML file could not be parsed (unknown key, wrong type, syntax).
    #[error("cannot parse {path}: {message}")]
    Toml {
        /// The file.
        path: PathBuf,
        /// The parser's message, which names the key and line.
        message: String,
    },
    /// A debris-field CSV is malformed; `line` is 1-based and counts the header.
    #[error("{path}: line {line}: {message}")]
    FieldCsv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// A checkpoint is missing, corrupt, or does not fit the environment or model it is loaded into.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint directory or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Training produced a non-finite loss or parameter.
    #[error("training diverged at step {step}: {message}")]
    NonFinite {
        /// Global environment step at which it was detected.
        step: u64,
        /// Which quantity was not finite.
        message: String,
    },
    /// An unknown name on the command line or in a config (planner, scenario, ...).
    #[error("unknown {kind} `{name}`; expected one of: {expected}")]
    UnknownName {
        /// What kind of name (planner, scenario, ...).
        kind: &'static str,
        /// The name given.
        name: String,
        /// The accepted names, comma separated.
        expected: String,
    },
    /// Any I/O error, with the path it concerns.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Anything else, with a message.
    #[error("{0}")]
    Other(String),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A [`Error::Config`] for `field`.
    pub fn config(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Config {
            field: field.into(),
            message: message.into(),
        }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// Write `bytes` to `path` atomically: write a temporary file beside it, sync, rename.
///
/// # Errors
/// [`Error::Io`] if the file cannot be written or renamed.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        path.file_name().and_then(|s| s.to_str()).unwrap_or("file"),
        std::process::id()
    ));
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
    f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Write a line to standard output; when the reader has gone (`adr-eval … | head`), exit
/// quietly with status 0, as Unix tools do, instead of `println!`'s panic.
pub fn print_line(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        panic!("failed printing to stdout: {e}");
    }
}

/// `println!` for the binaries, through [`print_line`]: a closed pipe ends the program quietly.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::error::print_line(format_args!($($arg)*))
    };
}
