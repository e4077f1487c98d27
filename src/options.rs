//! Checks of command-line values that parse but cannot be used, for `main.rs` (part of the
//! binary, not the library): they run before any file is read, any solver runs or any GPU
//! context exists, and each error is one line naming the option.

use std::path::{Path, PathBuf};

/// A command-line value that parses but cannot be used; checked before any file is read, any
/// solver runs or any GPU context exists.
#[derive(Debug, thiserror::Error)]
pub enum OptionError {
    #[error("--{option} {value}: {what}")]
    Value {
        option: &'static str,
        value: String,
        what: &'static str,
    },
    #[error("{option} {}: {what} {label} {kind}", output.display())]
    OutputIsInput {
        option: &'static str,
        output: PathBuf,
        what: &'static str,
        label: &'static str,
        kind: &'static str,
    },
    /// `label` is the option (`--model`), or `mesh` for a positional input.
    #[error("{label} {}: would be overwritten by this run's {}", input.display(), written.display())]
    InputIsWritten {
        label: &'static str,
        input: PathBuf,
        written: PathBuf,
    },
    #[error("--output {}: {what} --model {}", output.display(), model.display())]
    OutputOverwritesInput {
        output: PathBuf,
        model: PathBuf,
        what: &'static str,
    },
}

/// `value` must be finite and > 0.
pub fn positive(option: &'static str, value: f64) -> Result<f64, OptionError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(OptionError::Value {
            option,
            value: value.to_string(),
            what: "must be a finite number > 0",
        })
    }
}

/// `value` must be > 0 (+∞ allowed: a threshold that filters nothing).
pub fn above_zero(option: &'static str, value: f64) -> Result<f64, OptionError> {
    if value > 0.0 {
        Ok(value)
    } else {
        Err(OptionError::Value {
            option,
            value: value.to_string(),
            what: "must be > 0",
        })
    }
}

/// `value` must be finite and in `[lo, hi]`.
pub fn in_range(
    option: &'static str,
    value: f64,
    (lo, hi): (f64, f64),
    what: &'static str,
) -> Result<f64, OptionError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(OptionError::Value {
            option,
            value: value.to_string(),
            what,
        })
    }
}

/// `value` must be at least 1 (a count or factor where 0 means nothing sensible).
pub fn at_least_one(
    option: &'static str,
    value: u64,
    what: &'static str,
) -> Result<u64, OptionError> {
    if value >= 1 {
        Ok(value)
    } else {
        Err(OptionError::Value {
            option,
            value: value.to_string(),
            what,
        })
    }
}

/// `value`, where given, must be finite and ≥ 0.
pub fn non_negative(option: &'static str, value: Option<f64>) -> Result<Option<f64>, OptionError> {
    match value {
        Some(v) if !(v.is_finite() && v >= 0.0) => Err(OptionError::Value {
            option,
            value: v.to_string(),
            what: "must be a finite number >= 0",
        }),
        _ => Ok(value),
    }
}

/// Refuses a triangulation output (and its `-txt` twin with --text) that is the input model's
/// directory or lies inside it: the writer would replace the very files it reads, and a
/// failed run would leave the input half overwritten.
pub fn check_triangulate_output(output: &Path, model: &Path, text: bool) -> anyhow::Result<()> {
    let mut outputs = vec![output.to_path_buf()];
    if text {
        let mut name = output.as_os_str().to_owned();
        name.push("-txt");
        outputs.push(PathBuf::from(name));
    }
    for out in outputs {
        if glomesh::io::is_same_or_inside(&out, model)? {
            let what = if glomesh::io::resolve_path(&out)? == glomesh::io::resolve_path(model)? {
                "is the input model directory"
            } else {
                "lies inside the input model directory"
            };
            return Err(OptionError::OutputOverwritesInput {
                output: out,
                model: model.to_path_buf(),
                what,
            }
            .into());
        }
    }
    Ok(())
}

/// Refuses an output that is one of the command's inputs or lies inside one (`inputs`:
/// label such as `--images`, and path), and an input that lies at or inside a path the run
/// replaces (`written`): either way the run would overwrite what it reads, and a failed run
/// would leave it half replaced.
pub fn check_output(
    option: &'static str,
    output: &Path,
    inputs: &[(&'static str, &Path)],
    written: &[PathBuf],
) -> anyhow::Result<()> {
    use glomesh::io::{is_same_or_inside, resolve_path};
    for &(label, input) in inputs {
        if !is_same_or_inside(output, input)? {
            continue;
        }
        let kind = if input.is_file() { "file" } else { "directory" };
        let what = if resolve_path(output)? == resolve_path(input)? {
            "is the"
        } else {
            "lies inside the"
        };
        return Err(OptionError::OutputIsInput {
            option,
            output: output.to_path_buf(),
            what,
            label,
            kind,
        }
        .into());
    }
    for &(label, input) in inputs {
        if let Some(w) = written
            .iter()
            .find(|w| is_same_or_inside(input, w).unwrap_or(false))
        {
            return Err(OptionError::InputIsWritten {
                label,
                input: input.to_path_buf(),
                written: w.clone(),
            }
            .into());
        }
    }
    Ok(())
}
