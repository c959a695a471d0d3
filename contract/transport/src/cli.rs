//! The command-line arguments every child process of a run takes (cargo feature `cli`).

use crate::{InvalidPrefix, RunPrefix, TransportKind};

/// The arguments every child process of a run takes (flattened into the `plant` and `agent`
/// command lines), validated into a [`RunPrefix`] by [`RunArgs::prefix`] and into the Zenoh
/// link by [`RunArgs::zenoh`].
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
    pub transport: TransportKind,
    /// With `--transport zenoh`: the plant's router endpoint (`tls/ADDR:PORT`, or
    /// `tcp/ADDR:PORT` with `--zenoh-insecure`), where the plant listens and the agents connect.
    #[arg(long)]
    pub zenoh_endpoint: Option<String>,
    /// With `--transport zenoh`: the CA certificate (PEM) every process of the run trusts.
    #[arg(long, value_name = "FILE")]
    pub zenoh_ca: Option<std::path::PathBuf>,
    /// With `--transport zenoh`: this process's certificate (PEM), issued by `--zenoh-ca`, with
    /// the common name `plant` or `uav-K`.
    #[arg(long, value_name = "FILE")]
    pub zenoh_cert: Option<std::path::PathBuf>,
    /// With `--transport zenoh`: this process's private key (PEM, readable by its owner only).
    #[arg(long, value_name = "FILE")]
    pub zenoh_key: Option<std::path::PathBuf>,
    /// With `--transport zenoh`: plain TCP, no certificates, no access control. Anyone who
    /// reaches the endpoint can read every message and publish as any UAV.
    #[arg(long, conflicts_with_all = ["zenoh_ca", "zenoh_cert", "zenoh_key"])]
    pub zenoh_insecure: bool,
    /// Who drives time: the plant's lockstep (reproducible) or the wall clock.
    #[arg(long, value_enum, default_value_t)]
    pub clock: crate::Clock,
}

/// A run argument that does not fit the others (the user's input: the binaries exit 2).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ArgError(pub String);

impl RunArgs {
    /// The validated prefix.
    pub fn prefix(&self) -> Result<RunPrefix, InvalidPrefix> {
        RunPrefix::new(&self.prefix)
    }

    /// With `--transport zenoh`, where and how this process (`role`) meets the others: the
    /// endpoint, and its TLS files checked ([`crate::zenoh::TlsFiles::check`]) or plain TCP
    /// when `--zenoh-insecure` asks for it (a warning on stderr). None over iceoryx2.
    #[cfg(feature = "zenoh")]
    pub fn zenoh(&self, role: crate::zenoh::Role) -> Result<Option<crate::zenoh::ZenohLink>, ArgError> {
        use crate::zenoh::{Security, TlsFiles, ZenohLink};
        let given = [&self.zenoh_ca, &self.zenoh_cert, &self.zenoh_key];
        if self.transport != TransportKind::Zenoh {
            if self.zenoh_endpoint.is_some() || self.zenoh_insecure || given.iter().any(|f| f.is_some()) {
                return Err(ArgError("the --zenoh-* options need --transport zenoh".into()));
            }
            return Ok(None);
        }
        let Some(endpoint) = self.zenoh_endpoint.clone() else {
            return Err(ArgError("--transport zenoh needs --zenoh-endpoint tls/ADDR:PORT".into()));
        };
        let security = if self.zenoh_insecure {
            eprintln!(
                "warning: Zenoh over plain TCP (--zenoh-insecure): anyone who reaches {endpoint} can read this run's \
                 messages and publish as any of its processes"
            );
            Security::Insecure
        } else {
            let (Some(ca), Some(cert), Some(key)) = (&self.zenoh_ca, &self.zenoh_cert, &self.zenoh_key) else {
                return Err(ArgError(
                    "--transport zenoh needs this process's credentials: --zenoh-ca, --zenoh-cert and --zenoh-key \
                     (or --zenoh-insecure for plain TCP)"
                        .into(),
                ));
            };
            let files = TlsFiles { ca: ca.clone(), cert: cert.clone(), key: key.clone() };
            files.check(role).map_err(|e| ArgError(e.to_string()))?;
            Security::Tls(files)
        };
        security.check_endpoint(&endpoint).map_err(|e| ArgError(e.0))?;
        Ok(Some(ZenohLink { endpoint, security }))
    }
}
