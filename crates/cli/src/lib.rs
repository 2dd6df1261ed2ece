//! The `benzine` command-line program as a library: `main` is a thin call
//! into [`run_cli`].

/// Parse the command line and run it.
pub fn run_cli() -> anyhow::Result<()> {
    Ok(())
}
