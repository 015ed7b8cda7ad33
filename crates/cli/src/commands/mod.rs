//! One module per subcommand.

use anyhow::Result;
use clap::Subcommand;

mod admin;
mod convert;
mod heatmap;
mod info;
mod map;
mod map_input;
mod mock;
mod probe;
mod run;
mod sim;
mod tags;

/// Completes at the first SIGINT (Ctrl-C) or SIGTERM: how a run, a replay or a mock is told
/// to stop.
pub async fn interrupted() {
    match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(mut term) => tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        },
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    Convert(convert::ConvertArgs),
    Tags(tags::TagsArgs),
    Info(info::InfoArgs),
    Sim(sim::SimArgs),
    #[command(subcommand)]
    Mock(mock::MockCommand),
    #[command(subcommand)]
    Probe(probe::ProbeCommand),
    Run(run::RunArgs),
    Replay(admin::ReplayArgs),
    Frames(admin::FramesArgs),
    Config(admin::ConfigArgs),
    Udev(admin::UdevArgs),
    Map(map::MapArgs),
    Quantize(map::QuantizeArgs),
    Heatmap(heatmap::HeatmapArgs),
    #[command(subcommand)]
    Eval(map::EvalCommand),
}

impl Command {
    /// Whether the command only reads and writes files and the terminal: such commands end
    /// quietly when their output pipe closes (`rfidbot info log | head`), as command-line
    /// tools do. Commands that talk to devices over sockets must not die of SIGPIPE.
    pub fn is_offline(&self) -> bool {
        !matches!(self, Command::Run(_) | Command::Mock(_) | Command::Probe(_) | Command::Replay(_))
    }

    /// Runs the subcommand.
    pub fn run(self) -> Result<()> {
        match self {
            Command::Convert(a) => a.run(),
            Command::Tags(a) => a.run(),
            Command::Info(a) => a.run(),
            Command::Sim(a) => a.run(),
            Command::Mock(a) => a.run(),
            Command::Probe(a) => a.run(),
            Command::Run(a) => a.run(),
            Command::Replay(a) => a.run(),
            Command::Frames(a) => a.run(),
            Command::Config(a) => a.run(),
            Command::Udev(a) => a.run(),
            Command::Map(a) => a.run(),
            Command::Quantize(a) => a.run(),
            Command::Heatmap(a) => a.run(),
            Command::Eval(a) => a.run(),
        }
    }
}
