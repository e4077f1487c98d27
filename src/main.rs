//! The glomesh command line: parse, call the library, print.
use clap::Parser;

#[derive(Parser)]
#[command(name = "glomesh", version, about = "Photos to lean, clean, measured meshes")]
struct Cli {}

fn main() {
    let _cli = Cli::parse();
}
