//! The `benzine` binary.
fn main() -> anyhow::Result<()> {
    benzine_cli::run_cli()
}
