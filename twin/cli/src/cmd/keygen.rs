//! `beamtwin keygen`: a new rig key for the authenticated network-DAQ link.

use std::path::PathBuf;

use anyhow::Result;

/// A new rig key (256 random bits, a file readable by its owner only) for `serve`/the device and
/// `run` (`--key-file`). Whoever holds it can drive the amplifier: copy it to the device over a
/// channel you trust (scp), never by mail or chat.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin keygen -o rig.key\n  beamtwin keygen --live-token rig.key\n  beamtwin serve --listen 0.0.0.0:47800 --key-file rig.key\n  beamtwin run --backend udp://rig.lab:47800 --key-file rig.key --controller apf -o run.mcap"
)]
pub struct Args {
    /// Key file to create (refused if it exists).
    #[arg(
        short,
        long,
        required_unless_present = "live_token",
        conflicts_with = "live_token"
    )]
    output: Option<PathBuf>,
    /// Print the live token of an existing key file instead: what a Foxglove viewer off
    /// loopback sets as the string parameter `token` before `--live-control` takes its changes
    /// (`run --live 0.0.0.0:8765 --live-remote --live-control --key-file FILE`).
    #[arg(long, value_name = "KEY_FILE")]
    live_token: Option<PathBuf>,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    if let Some(p) = &a.live_token {
        let key = hw::protocol::Key::load(p)?;
        println!("{}", key.live_token());
        return Ok(());
    }
    let Some(output) = a.output else {
        anyhow::bail!("-o/--output: the key file to create");
    };
    crate::args::create_parent(&output)?;
    let key = hw::protocol::Key::create(&output)?;
    println!(
        "key {} (id {}), mode 600: give the same file to the device and to `run` (--key-file)",
        output.display(),
        key.id_hex()
    );
    Ok(())
}
