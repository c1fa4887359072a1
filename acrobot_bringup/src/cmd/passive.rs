pub fn run(_a: &Args, _c: &crate::common::Common) -> anyhow::Result<()> { anyhow::bail!("passive: being written") }
#[derive(clap::Args, Debug)] pub struct Args {}
