//! The command-line arguments every child process of a run takes (cargo feature `cli`).

use crate::{InvalidPrefix, RunPrefix, TransportError};

/// The arguments every child process of a run takes (flattened into the `plant` and `agent`
/// command lines), validated into a [`RunPrefix`] by [`RunArgs::prefix`].
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Mission file (TOML).
    #[arg(long)]
    pub scenario: std::path::PathBuf,
    /// The run's iceoryx2 prefix.
    #[arg(long)]
    pub prefix: String,
    /// Run directory (logs, trajectory.csv).
    #[arg(long)]
    pub run_dir: std::path::PathBuf,
    /// What carries the agents' messages.
    #[arg(long, value_enum, default_value_t)]
    pub transport: crate::TransportKind,
    /// With `--transport zenoh`: the plant's router endpoint (`tcp/ADDR:PORT`), where the plant
    /// listens and the agents connect.
    #[arg(long)]
    pub zenoh_endpoint: Option<String>,
    /// Who drives time: the plant's lockstep (reproducible) or the wall clock.
    #[arg(long, value_enum, default_value_t)]
    pub clock: crate::Clock,
}

impl RunArgs {
    /// The Zenoh endpoint, required with `--transport zenoh`.
    pub fn endpoint(&self) -> Result<Option<String>, TransportError> {
        match (self.transport, &self.zenoh_endpoint) {
            (crate::TransportKind::Zenoh, None) => {
                Err(TransportError("--transport zenoh needs --zenoh-endpoint tcp/ADDR:PORT".into()))
            }
            (_, e) => Ok(e.clone()),
        }
    }
}

impl RunArgs {
    /// The validated prefix.
    pub fn prefix(&self) -> Result<RunPrefix, InvalidPrefix> {
        RunPrefix::new(&self.prefix)
    }
}
