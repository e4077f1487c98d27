//! The glomesh command line: parse, call the library, print.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "glomesh",
    version,
    about = "Photos to lean, clean, measured meshes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarize a COLMAP database (file) or sparse model (directory, bin or txt).
    ColmapInfo {
        /// `database.db` or a sparse model directory such as `sparse/0`.
        path: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Also check that every image exists in this directory with its camera's size.
        #[arg(long, value_name = "DIR")]
        images: Option<PathBuf>,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::ColmapInfo { path, json, images } => {
            let summary = glomesh::io::summary::summarize(&path, images.as_deref())?;
            if json {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                print!("{summary}");
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    env_logger::init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the library's errors already read "<file>: <what>"; fold any message
            // from a dependency that spans lines.
            let message = e.to_string();
            let parts: Vec<&str> = message
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("error: {}", parts.join(" "));
            ExitCode::FAILURE
        }
    }
}
