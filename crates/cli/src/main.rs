//! `rfidbot`: one binary for the robot and for offline work on its logs.
//!
//! Exit codes: 0 success, 1 the work failed (bad input, I/O, a check that did not pass),
//! 2 the command line was wrong.

// The commands' doc comments are their --help text (clap), written for a terminal, not rustdoc.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]

use std::process::ExitCode;

use clap::Parser;

mod commands;
mod input;

use commands::Command;

/// Map a building, locate its RFID tags, and drive to them.
///
/// rfidbot reads and writes Player text logs, the 2009 report's RFID logs, CARMEN logs
/// (optionally gzipped), MCAP (Foxglove schemas) and TUM trajectories.
///
/// Exit codes: 0 success, 1 the work failed (bad input, I/O), 2 the command line was wrong.
#[derive(Parser, Debug)]
#[command(name = "rfidbot", version, propagate_version = true, max_term_width = 100)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if cli.command.is_offline() {
        // SAFETY: restoring the default disposition of SIGPIPE at start-up, before any thread
        // exists, is sound; it makes a closed stdout end the process as other tools do.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    match cli.command.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rfidbot: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
