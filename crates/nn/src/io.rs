//! Checkpoint files: named f32 tensors in the safetensors format, written atomically (temporary
//! file in the same directory, fsync, rename), so a crash mid-write never leaves a half-written
//! checkpoint under the real name. Loading validates everything and reports a corrupt or
//! truncated file as an [`NnError`] naming the path, never a panic.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::NnError;
use crate::TensorMap;

/// Writes `tensors` (name, shape, row-major data) as an f32 safetensors file at `path`, atomically.
/// Names must be unique and each data length must equal the product of its shape.
pub fn save_safetensors(
    path: &Path,
    tensors: &[(String, Vec<usize>, Vec<f32>)],
) -> Result<(), NnError> {
    let format_error = |reason: String| NnError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, data)| data.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(tensors.len());
    for ((name, shape, _), data) in tensors.iter().zip(&bytes) {
        let view = TensorView::new(Dtype::F32, shape.clone(), data)
            .map_err(|e| format_error(format!("tensor `{name}` with shape {shape:?}: {e}")))?;
        views.push((name.as_str(), view));
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some((name, _)) = views.iter().find(|(name, _)| !seen.insert(*name)) {
        return Err(format_error(format!("tensor name `{name}` appears twice")));
    }
    let file = safetensors::tensor::serialize(views, None)
        .map_err(|e| format_error(format!("serialising: {e}")))?;
    write_atomic(path, &file).map_err(|source| NnError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads an f32 safetensors file into a [`TensorMap`].
pub fn load_safetensors(path: &Path) -> Result<TensorMap, NnError> {
    let bytes = fs::read(path).map_err(|source| NnError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let format_error = |reason: String| NnError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let file = SafeTensors::deserialize(&bytes).map_err(|e| format_error(e.to_string()))?;
    let mut map = TensorMap::new();
    for (name, view) in file.iter() {
        if view.dtype() != Dtype::F32 {
            return Err(format_error(format!(
                "tensor `{name}` has dtype {:?}, only F32 is supported",
                view.dtype()
            )));
        }
        let data: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let elements: usize = view.shape().iter().product();
        if data.len() != elements {
            return Err(format_error(format!(
                "tensor `{name}` has {} values for shape {:?}",
                data.len(),
                view.shape()
            )));
        }
        map.insert(name.to_string(), (view.shape().to_vec(), data));
    }
    Ok(map)
}

/// Writes `bytes` to `path` atomically: a temporary file next to it is written, fsynced and
/// renamed over `path` (then the directory is fsynced, where the platform allows it).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let temporary = temporary_path(path)?;
    let result = (|| {
        let mut file = File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        fs::rename(&temporary, path)
    })();
    if result.is_err() {
        // Best effort: do not leave the temporary behind; the original error is what matters.
        let _ = fs::remove_file(&temporary);
        return result;
    }
    if let Some(directory) = path.parent() {
        let directory = if directory.as_os_str().is_empty() {
            Path::new(".")
        } else {
            directory
        };
        // Makes the rename durable on Unix; opening a directory fails on some platforms.
        if let Ok(handle) = File::open(directory) {
            let _ = handle.sync_all();
        }
    }
    Ok(())
}

/// `dir/.name.tmp-<pid>-<n>` next to `path`, `n` counting writes within this process, so
/// concurrent writers (threads or processes) never share a temporary file.
fn temporary_path(path: &Path) -> std::io::Result<PathBuf> {
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} has no file name", path.display()),
        )
    })?;
    let mut temporary_name = std::ffi::OsString::from(".");
    temporary_name.push(name);
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    temporary_name.push(format!(".tmp-{}-{n}", std::process::id()));
    Ok(path.with_file_name(temporary_name))
}
