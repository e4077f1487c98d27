//! TOML config files read with their errors as `FILE:LINE:COL: message`, one line: toml's own
//! rendering spans lines (a source excerpt with carets), which folds into an unreadable line.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

#[derive(Debug, thiserror::Error)]
pub enum TomlFileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `line` and `column` count from 1; 0 where toml gave no position.
    #[error("{}:{line}:{column}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..floor_char_boundary(text, offset.min(text.len()))];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

fn floor_char_boundary(text: &str, mut offset: usize) -> usize {
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    offset
}

/// Parses `text` (the contents of `path`) as a `T`.
pub fn parse<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, TomlFileError> {
    toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
        TomlFileError::Parse {
            path: path.to_path_buf(),
            line,
            column,
            message: e.message().trim().replace('\n', " "),
        }
    })
}

/// Reads and parses the TOML file at `path`.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, TomlFileError> {
    parse(path, &read_text(path)?)
}

/// The text of the file at `path` (UTF-8).
pub fn read_text(path: &Path) -> Result<String, TomlFileError> {
    let bytes = super::read_input(path).map_err(|source| TomlFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|e| TomlFileError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Small {
        steps: u32,
    }

    #[test]
    fn errors_name_file_line_and_column_on_one_line() {
        let err = parse::<Small>(Path::new("c.toml"), "\n\nsteps = \"many\"\n").unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("c.toml:3:9: "), "{text}");
        assert!(!text.contains('\n') && !text.contains('|'), "{text}");
        let err = parse::<Small>(Path::new("c.toml"), "steps = 1\nstepz = 2\n").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("c.toml:2:1: unknown field `stepz`"),
            "{err}"
        );
    }

    #[test]
    fn line_column_counts_characters_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
        assert_eq!(line_column("é\nx", 1), (1, 1));
    }
}
