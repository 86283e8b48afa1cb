//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in `msreg-bench`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A text file is malformed.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file (or the name given for parsed text).
        path: PathBuf,
        /// The 1-based line of the fault.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An argument of a metric is invalid (empty input, mismatched lengths, a bad threshold).
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// The argument.
        what: &'static str,
        /// Why it is rejected.
        reason: String,
    },
    /// A dataset folder or one of its files does not follow the dataset's layout (a root
    /// that is not a folder, an undecodable depth image).
    #[error("{}: {message}", path.display())]
    Dataset {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A chart or a picture cannot be drawn or saved (`msreg-viz`).
    #[error(transparent)]
    Viz(#[from] msreg_viz::Error),
    /// A geometric value is invalid (e.g. descriptors that do not match their cloud).
    #[error(transparent)]
    Geometry(#[from] msreg_geometry::Error),
    /// A point-cloud or pose file could not be read, parsed or written (e.g. a ground-truth
    /// matrix that is not a rigid transform).
    #[error(transparent)]
    File(#[from] msreg_io::Error),
    /// A registration stage failed (the pipeline of the `msreg` facade).
    #[error(transparent)]
    Pipeline(Box<msreg::Error>),
    /// An estimator or refiner rejected its settings.
    #[error(transparent)]
    Robust(Box<msreg_robust::Error>),
    /// A model file's provenance could not be read.
    #[error(transparent)]
    Model(Box<msreg_model::Error>),
    /// A results or sweep file is not the JSON it should be.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// An OS error, the file named by the context around it.
    #[error(transparent)]
    Os(#[from] std::io::Error),
    /// An evaluation cannot run as configured (a non-positive setting, pairs that are not
    /// held out under `--split`, nothing to plot).
    #[error("{0}")]
    Eval(String),
    /// `source`, while doing what `context` says.
    #[error("{context}: {source}")]
    Context {
        /// What was being done (`reading results.jsonl`, `fragment cloud_bin_0`).
        context: String,
        /// Why it failed.
        source: Box<Error>,
    },
}

// Boxed: the other crates' errors would make every `Result` of this crate large.
impl From<msreg::Error> for Error {
    fn from(e: msreg::Error) -> Self {
        Self::Pipeline(Box::new(e))
    }
}

impl From<msreg_robust::Error> for Error {
    fn from(e: msreg_robust::Error) -> Self {
        Self::Robust(Box::new(e))
    }
}

impl From<msreg_model::Error> for Error {
    fn from(e: msreg_model::Error) -> Self {
        Self::Model(Box::new(e))
    }
}

/// Adds what was being done to an error, as `anyhow`'s `Context` does, into [`Error::Context`].
pub(crate) trait ResultExt<T> {
    /// Wraps the error with `context()`.
    fn with_context<C: std::fmt::Display>(self, context: impl FnOnce() -> C) -> Result<T>;

    /// Wraps the error with `context`.
    fn context(self, context: &str) -> Result<T>;
}

impl<T, E: Into<Error>> ResultExt<T> for std::result::Result<T, E> {
    fn with_context<C: std::fmt::Display>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| Error::Context {
            context: context().to_string(),
            source: Box::new(e.into()),
        })
    }

    fn context(self, context: &str) -> Result<T> {
        self.with_context(|| context)
    }
}

impl<T> ResultExt<T> for Option<T> {
    fn with_context<C: std::fmt::Display>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.ok_or_else(|| Error::Eval(context().to_string()))
    }

    fn context(self, context: &str) -> Result<T> {
        self.with_context(|| context)
    }
}

/// Returns [`Error::Eval`] with the formatted message unless `cond` holds.
macro_rules! ensure {
    ($cond:expr, $($fmt:tt)+) => {
        if !$cond {
            return Err($crate::Error::Eval(format!($($fmt)+)));
        }
    };
}
pub(crate) use ensure;

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
