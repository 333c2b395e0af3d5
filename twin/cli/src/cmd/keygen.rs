//! `beamtwin keygen`: a new rig key for the authenticated network-DAQ link.

use std::path::PathBuf;

use anyhow::Result;

/// A new rig key (256 random bits, a file readable by its owner only) for `serve`/the device and
/// `run` (`--key-file`). Whoever holds it can drive the amplifier: copy it to the device over a
/// channel you trust (scp), never by mail or chat.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin keygen -o rig.key\n  beamtwin serve --listen 0.0.0.0:47800 --key-file rig.key\n  beamtwin run --backend udp://rig.lab:47800 --key-file rig.key --controller apf -o run.mcap"
)]
pub struct Args {
    /// Key file to create (refused if it exists).
    #[arg(short, long)]
    output: PathBuf,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    crate::args::create_parent(&a.output)?;
    let key = hw::protocol::Key::create(&a.output)?;
    println!(
        "key {} (id {}), mode 600: give the same file to the device and to `run` (--key-file)",
        a.output.display(),
        key.id_hex()
    );
    Ok(())
}
