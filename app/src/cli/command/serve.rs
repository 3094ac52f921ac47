//! `fpl serve`: its flags and the dispatch to the server.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Subcommand;

use crate::cli;

/// `fpl serve` without a subcommand: run the server.
#[derive(clap::Args)]
pub struct ServeArgs {
    #[arg(long)]
    project: Option<PathBuf>,
    /// The address to listen on; anything but a loopback address is reachable from other machines.
    #[arg(long, default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    /// Labels wanted per pair: above 1, a labelled pair goes to further annotators (agreement).
    #[arg(long, default_value_t = 1)]
    overlap: usize,
    /// How long a handed-out pair waits for its answer before it goes back to the pool.
    #[arg(long, default_value = "10m", value_parser = cli::serve::parse_lease)]
    lease: std::time::Duration,
    /// The web build's folder (default: $CARGO_TARGET_DIR/web-dist or target/web-dist, where
    /// scripts/build_web.sh writes it).
    #[arg(long)]
    web: Option<PathBuf>,
    /// A connection that neither reads nor writes for this long is closed.
    #[arg(long, default_value = "30s", value_parser = cli::serve::parse_lease)]
    idle: std::time::Duration,
    /// Connections open at once; a further one waits until one closes.
    #[arg(long, default_value_t = 1024)]
    max_connections: usize,
}

#[derive(Subcommand)]
pub enum ServeCommand {
    /// Add an annotator: prints their token and the URL that carries it.
    AddAnnotator {
        name: String,
        #[arg(long)]
        project: PathBuf,
        /// The server's address as annotators reach it, for the printed URL.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        url: String,
    },
}

/// Runs the server, or its subcommand.
pub fn run(command: Option<ServeCommand>, args: ServeArgs) -> anyhow::Result<()> {
    match command {
        Some(ServeCommand::AddAnnotator { name, project, url }) => {
            print!("{}", cli::serve::add_annotator(&project, &name, &url)?);
            Ok(())
        }
        None => {
            let project = args.project.context("fpl serve needs --project DIR")?;
            crate::serve::run(&crate::serve::ServeOptions {
                project,
                bind: args.bind,
                overlap: args.overlap,
                lease: args.lease,
                web: args.web,
                idle: args.idle,
                max_connections: args.max_connections,
            })
        }
    }
}
