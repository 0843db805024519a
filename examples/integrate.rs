//! Runs `hemi integrate` on its own: `cargo run --release --example integrate -- --json`.

use clap::Parser;
use hemi::integrate::cli::{run, IntegrateArgs};

#[derive(Parser)]
#[command(about = "The seed's Monte Carlo integration experiments")]
struct Cli {
    #[command(flatten)]
    args: IntegrateArgs,
}

fn main() -> anyhow::Result<()> {
    run(&Cli::parse().args)
}
