//! The house rules that keep the code readable, checked: every source file under 700 lines,
//! and no function in `src/train/` over 80 lines (signature to closing brace). The sources are
//! rustfmt-formatted, so a function ends at the first line that is its indentation plus `}`.

use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 700;
const MAX_FN_LINES: usize = 80;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn sources(under: &str) -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join(under),
        &mut files,
    );
    files.sort();
    files
}

/// `(name, first line (1-based), length)` of every function in `text`.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let body = line.trim_start();
        let indent = &line[..line.len() - body.len()];
        let signature = body
            .trim_start_matches("pub(crate) ")
            .trim_start_matches("pub(super) ")
            .trim_start_matches("pub ")
            .trim_start_matches("const ")
            .trim_start_matches("unsafe ");
        let Some(rest) = signature.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        // A declaration without a body (a trait method) ends in `;` before its body opens.
        let opens = lines[i..].iter().position(|l| l.trim_end().ends_with('{'));
        let declares = lines[i..].iter().position(|l| l.trim_end().ends_with(';'));
        let declaration = match (opens, declares) {
            (None, _) => true,
            (Some(o), Some(d)) => d < o,
            (Some(_), None) => false,
        };
        if declaration {
            continue;
        }
        let closing = format!("{indent}}}");
        let one_line = body.trim_end().ends_with('}');
        let end = if one_line {
            Some(0)
        } else {
            lines[i..].iter().position(|l| *l == closing)
        };
        if let Some(end) = end {
            out.push((name, i + 1, end + 1));
        }
    }
    out
}

#[test]
fn source_files_stay_under_700_lines() {
    let long: Vec<String> = sources("src")
        .iter()
        .filter_map(|path| {
            let n = std::fs::read_to_string(path).unwrap().lines().count();
            (n >= MAX_FILE_LINES).then(|| format!("{} ({n} lines)", path.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "files of {MAX_FILE_LINES}+ lines: {long:#?}"
    );
}

#[test]
fn training_functions_stay_under_80_lines() {
    let mut long = Vec::new();
    for path in sources("src/train") {
        let text = std::fs::read_to_string(&path).unwrap();
        for (name, line, len) in functions(&text) {
            if len > MAX_FN_LINES {
                long.push(format!("{}:{line} {name} ({len} lines)", path.display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over {MAX_FN_LINES} lines: {long:#?}"
    );
}

#[test]
fn the_function_scanner_measures_what_it_should() {
    let text =
        "fn a() {\n    x;\n}\n\nimpl T {\n    pub fn b(&self) -> u32 {\n        1\n    }\n}\n";
    let found = functions(text);
    assert_eq!(
        found,
        vec![("a".to_string(), 1, 3), ("b".to_string(), 6, 3)]
    );
}
