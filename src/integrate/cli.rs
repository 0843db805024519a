//! `hemi integrate`: the command-line front end of [`super::report`].

use std::path::PathBuf;

use super::report::{self, Config};

/// Arguments of `hemi integrate`.
#[derive(clap::Args, Clone, Debug)]
pub struct IntegrateArgs {
    /// Print the results as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also draw mean |error| against n on log-log axes into this PNG.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    /// Independent runs per stochastic estimator and sample count.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..))]
    pub runs: u32,
    /// Seed of the random streams (each run uses its own stream).
    #[arg(long, default_value_t = 1)]
    pub seed: u32,
    /// Random picks for the light-sampling example.
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(1..))]
    pub light_picks: u32,
}

/// Runs the experiment and prints it (table or JSON), writing the plot if asked.
pub fn run(args: &IntegrateArgs) -> anyhow::Result<()> {
    let cfg = Config {
        runs: args.runs as usize,
        seed: args.seed,
        light_picks: args.light_picks as usize,
    };
    let rep = report::build(&cfg);
    if args.json {
        crate::cli_io::out(&serde_json::to_string_pretty(&rep)?);
    } else {
        crate::cli_io::out(report::format_table(&rep).trim_end_matches('\n'));
    }
    if let Some(path) = &args.plot {
        report::write_plot(&rep, path)?;
        if !args.json {
            crate::cli_io::out(&format!("plot written to {}", path.display()));
        }
    }
    Ok(())
}
