//! The command-line interface: argument parsing and glue only; the work is in the library.

pub mod config;
pub mod convert;
pub mod eval;
pub mod info;
pub mod input;
pub mod interrupt;
pub mod map;
pub mod memory;
pub mod progress;
pub mod render;
pub mod simulate;
pub mod sweep;

use clap::{Parser, Subcommand};

/// Offline 2D occupancy-grid SLAM from laser logs (a GMapping-style particle filter).
#[derive(Debug, Parser)]
#[command(name = "gridslam", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build a map and a trajectory from a CARMEN log or a ROS bag.
    Map(Box<map::MapArgs>),
    /// Render the map implied by a log and a known trajectory.
    Render(render::RenderArgs),
    /// Simulate a log with ground truth from a world and a route.
    Simulate(simulate::SimulateArgs),
    /// Benchmark particle count against map quality and time (and merge shards).
    Sweep(Box<sweep::SweepCommand>),
    /// Evaluate trajectories and maps.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Convert a log or bag to a CARMEN log, or to a ROS 2 MCAP bag.
    Convert(Box<convert::ConvertArgs>),
    /// Read a log and print what it holds (a bag: topics, types, counts, time span, frames).
    Info {
        /// CARMEN log, ROS 1 bag, ROS 2 MCAP or SQLite bag (file or bag directory).
        log: std::path::PathBuf,
        #[command(flatten)]
        input: input::InputFlags,
    },
}

/// Writes one line to stdout. A closed pipe (`gridslam eval ... | head -1`) is not an error
/// worth a panic: it ends the output quietly (see `main`).
pub fn say(text: impl std::fmt::Display) -> anyhow::Result<()> {
    use std::io::Write;
    writeln!(std::io::stdout().lock(), "{text}")?;
    Ok(())
}

/// True when `e` is a write to a closed pipe.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// `e` and its causes joined by ": ", as `{:#}` prints them, but a cause whose text the
/// message already holds only once: many errors print their source in their own message
/// and also return it as their source, and the chain would repeat it ("cannot open 'x':
/// No such file or directory (os error 2): No such file or directory (os error 2)").
pub fn describe(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Map(args) => {
            set_threads(args.threads)?;
            map::run(&args)
        }
        Command::Render(args) => render::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Eval(cmd) => eval::run(&cmd),
        Command::Sweep(cmd) => sweep::run(&cmd),
        Command::Info { log, input } => info::run(&log, &input),
        Command::Convert(args) => convert::run(&args),
    }
}

fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        anyhow::ensure!(
            (1..=1024).contains(&n),
            "--threads is {n}, must lie in [1, 1024]"
        );
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| anyhow::anyhow!("cannot start {n} threads: {e}"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn an_error_that_prints_its_source_and_returns_it_names_the_cause_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("cannot open 'x.tum': {source}")]
        struct Open {
            source: std::io::Error,
        }
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Open { source: io }).context("reading the trajectory");
        assert_eq!(format!("{e:#}").matches("no such file").count(), 2);
        assert_eq!(
            describe(&e),
            "reading the trajectory: cannot open 'x.tum': no such file"
        );
        // A cause the message does not hold is kept.
        let plain = anyhow::anyhow!("disk full").context("writing map.pgm");
        assert_eq!(describe(&plain), "writing map.pgm: disk full");
    }
}
