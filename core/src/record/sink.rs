//! Where a live recording goes: a running Rerun viewer on 127.0.0.1, a viewer we spawn (bound to
//! 127.0.0.1 only), or, when neither works, an `.rrd` file (the caller says where).

use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::Recorder;
use crate::Result;

/// The port the Rerun viewer's gRPC server listens on by default.
pub const DEFAULT_VIEWER_PORT: u16 = 9876;

/// How long a viewer we spawned may take to open its port.
const SPAWN_WAIT: Duration = Duration::from_secs(4);

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sink {
    /// A viewer at this URL; `spawned` when this process started it.
    Viewer { url: String, spawned: bool },
    /// An `.rrd` file.
    File(PathBuf),
}

impl std::fmt::Display for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Viewer { url, spawned: false } => write!(f, "the Rerun viewer at {url}"),
            Self::Viewer { url, spawned: true } => write!(f, "a Rerun viewer started for this run ({url})"),
            Self::File(p) => write!(f, "the file {}", p.display()),
        }
    }
}

/// True when something accepts TCP connections on 127.0.0.1:`port` (within 200 ms).
pub fn viewer_reachable(port: u16) -> bool {
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok()
}

/// The first executable called `name` in a `PATH` folder.
pub fn find_on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

fn grpc_url(port: u16) -> String {
    format!("rerun+http://127.0.0.1:{port}/proxy")
}

impl Recorder {
    /// A live recording: the viewer on 127.0.0.1:`port` if one runs; else `rerun` from `PATH`
    /// started with `--bind 127.0.0.1` (when `spawn`); else the file `fallback`. Also returns a
    /// sentence for the user saying where the recording goes and why.
    pub fn live(port: u16, spawn: bool, fallback: &Path) -> Result<(Self, String)> {
        let url = grpc_url(port);
        if viewer_reachable(port) {
            let rec = Self::connect(&url, false)?;
            let msg = format!("Streaming to {}", rec.sink());
            return Ok((rec, msg));
        }
        let why = if !spawn {
            format!("no Rerun viewer listens on 127.0.0.1:{port}")
        } else if let Some(exe) = find_on_path("rerun") {
            match spawn_viewer(&exe, port) {
                Ok(()) => {
                    let rec = Self::connect(&url, true)?;
                    let msg = format!("Streaming to {}", rec.sink());
                    return Ok((rec, msg));
                }
                Err(e) => e,
            }
        } else {
            format!("no Rerun viewer listens on 127.0.0.1:{port} and `rerun` is not on PATH")
        };
        let rec = Self::to_file(fallback)?;
        let msg = format!("{why}: recording to {} (open it with `rerun {}`)", fallback.display(), fallback.display());
        Ok((rec, msg))
    }
}

/// Starts `exe` as a viewer serving gRPC on 127.0.0.1:`port` and waits for the port to open.
fn spawn_viewer(exe: &Path, port: u16) -> std::result::Result<(), String> {
    let mut child = std::process::Command::new(exe)
        .args(["--bind", "127.0.0.1", "--port", &port.to_string()])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    let start = Instant::now();
    while start.elapsed() < SPAWN_WAIT {
        if viewer_reachable(port) {
            return Ok(());
        }
        if let Ok(Some(status)) = child.try_wait() {
            return Err(format!("{} exited at start ({status})", exe.display()));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Err(format!("{} did not open 127.0.0.1:{port} within {} s", exe.display(), SPAWN_WAIT.as_secs()))
}
