//! The one distinction the command line makes between errors: bad input (exit code 2: a file,
//! a flag, a run directory that is not what it must be) and a failure of the run (exit code 1).

use uav_contract::scenario::ScenarioError;

/// Bad input from the user; the message names the file or flag and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UserError(pub String);

/// A [`UserError`] as an `anyhow::Error`.
pub fn user(msg: impl Into<String>) -> anyhow::Error {
    UserError(msg.into()).into()
}

/// The exit code for an error: 2 for bad input, 1 otherwise.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    let bad_input = e.chain().any(|c| c.is::<UserError>() || c.is::<ScenarioError>() || c.is::<clap::Error>());
    if bad_input {
        2
    } else {
        1
    }
}
