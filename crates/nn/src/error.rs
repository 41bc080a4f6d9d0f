//! The one error type of the crate: every failure names the file or tensor involved and what was
//! expected, so a user looking at a broken checkpoint knows what to fix.

use std::path::PathBuf;

/// Errors from loading, saving and rebuilding networks and optimiser state.
#[derive(thiserror::Error, Debug)]
pub enum NnError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file that could not be read or written.
        path: PathBuf,
        /// The underlying operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// A file exists but is not a valid safetensors file (corrupt, truncated, unsupported dtype).
    #[error("{path}: not a valid f32 safetensors file: {reason}")]
    Format {
        /// The offending file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A tensor the caller needs is not in the tensor map.
    #[error("tensor `{name}` is missing (expected shape {expected:?})")]
    MissingTensor {
        /// Full name of the tensor, prefix included.
        name: String,
        /// The shape it should have had.
        expected: Vec<usize>,
    },
    /// A tensor exists but has the wrong shape.
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    ShapeMismatch {
        /// Full name of the tensor, prefix included.
        name: String,
        /// The shape the caller needs.
        expected: Vec<usize>,
        /// The shape found in the map.
        found: Vec<usize>,
    },
    /// A tensor has the right shape but a value that makes no sense (e.g. a fractional step count).
    #[error("tensor `{name}`: {reason}")]
    InvalidValue {
        /// Full name of the tensor, prefix included.
        name: String,
        /// What is wrong and what would be right.
        reason: String,
    },
    /// Layer widths that do not describe a network.
    #[error(
        "layer sizes {sizes:?} do not describe a network: need at least [in, out], every width > 0"
    )]
    BadSizes {
        /// The rejected widths.
        sizes: Vec<usize>,
    },
    /// Kernels asked for an instruction set this CPU lacks.
    #[error("this CPU cannot run the {isa} kernels (supported: see `Isa::supported`)")]
    UnsupportedIsa {
        /// Name of the instruction set asked for.
        isa: &'static str,
    },
}
