//! `fpl serve`: several annotators label one project from their browsers. The server hands each
//! a pair (`assign`), sends the pair's two episodes as a small bundle the web build opens, and
//! writes every submitted pair into the project's store through one writer thread (the store's
//! own crash-safe append: file lock, one line, fsync before the answer; a client-made submission
//! id makes a retry store nothing twice). Every request carries an annotator's token
//! (`annotators`).

pub mod annotators;
mod api;
pub mod assign;
pub mod client;
mod conn;
mod frames;
pub mod load;
mod writer;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use std::io::Write as _;

use anyhow::Context as _;
use fpl_core::data::{PreferenceStore, Project, SceneDesc};

use self::annotators::Annotators;
use self::assign::Assigner;
use self::writer::StoreWriter;

/// What `fpl serve` was asked for.
pub struct ServeOptions {
    pub project: PathBuf,
    pub bind: SocketAddr,
    /// Labels wanted per pair (1: every pair to one person).
    pub overlap: usize,
    /// How long a handed-out pair stays with its annotator unanswered.
    pub lease: Duration,
    /// The web build's folder (`scripts/build_web.sh` output).
    pub web: Option<PathBuf>,
    /// A connection silent (no read, no write) for this long is closed.
    pub idle: Duration,
    /// Connections open at once.
    pub max_connections: usize,
}

/// The default annotators file of a project.
pub fn annotators_path(project: &std::path::Path) -> PathBuf {
    project.join("annotators.txt")
}

/// Everything the handlers share.
struct Served {
    name: String,
    project: Project,
    scene: Option<SceneDesc>,
    annotators: Annotators,
    assign: Mutex<Assigner>,
    store: StoreWriter,
    /// How long a handed-out pair stays open (the assigner has its own copy).
    lease: Duration,
    /// Held by a submission or an undo from its check to its bookkeeping.
    changes: tokio::sync::Mutex<()>,
    /// Bundles handed out so far (each gets its own id).
    handouts: std::sync::atomic::AtomicU64,
    web: Option<PathBuf>,
    /// The imported cameras' frames (`GET /api/frame`).
    frames: frames::FrameServer,
}

/// Runs the server until the process is stopped; prints `listening on http://ADDR` first.
pub fn run(opts: &ServeOptions) -> anyhow::Result<()> {
    let dir = &opts.project;
    let project = Project::open(dir)?;
    let scene = crate::bundle::project_scene(&project)?;
    let file = annotators_path(dir);
    anyhow::ensure!(
        file.exists(),
        "{}: no annotators file: add one with `fpl serve add-annotator NAME --project {}`",
        file.display(),
        dir.display()
    );
    if let Some(note) = annotators::make_private(&file)? {
        writeln!(std::io::stderr(), "fpl serve: {note}")?;
    }
    let annotators = Annotators::load(&file)?;
    anyhow::ensure!(!annotators.is_empty(), "{}: no annotators in it; every request needs a token", file.display());
    anyhow::ensure!(opts.overlap >= 1, "--overlap must be at least 1");
    let store = PreferenceStore::open(&project.prefs_path())?;
    let active: Vec<_> = store.active_pairs().into_iter().cloned().collect();
    let scores = crate::workspace::load_scores(dir).map_err(anyhow::Error::msg)?;
    let pool: Vec<String> = project.episodes().iter().map(|m| m.id.clone()).collect();
    let assign = Assigner::new(pool, &active, opts.overlap, opts.lease, scores, 0x5E7E);
    let name = dir.canonicalize().ok().and_then(|p| p.file_name()?.to_str().map(str::to_owned));
    let web = opts.web.clone().or_else(default_web_dir);
    if let Some(w) = &web {
        check_web_dir(w, dir, &file)?;
    }
    let project_episodes = project.episodes().to_vec();
    let served = Arc::new(Served {
        name: name.unwrap_or_else(|| "project".into()),
        project,
        scene,
        annotators,
        assign: Mutex::new(assign),
        store: StoreWriter::start(store)?,
        lease: opts.lease,
        changes: tokio::sync::Mutex::new(()),
        handouts: std::sync::atomic::AtomicU64::new(0),
        web,
        frames: frames::FrameServer::start(&project_episodes)?,
    });
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("cannot start tokio")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(opts.bind)
            .await
            .with_context(|| format!("cannot listen on {}", opts.bind))?;
        let addr = listener.local_addr()?;
        // The line a caller waits for, flushed at once.
        writeln!(
            std::io::stdout(),
            "listening on http://{addr} ({} annotators, overlap {}, lease {} s, idle {} s, at most {} connections, web build {})",
            served.annotators.len(),
            opts.overlap,
            opts.lease.as_secs(),
            opts.idle.as_secs(),
            opts.max_connections,
            served.web.as_ref().map_or_else(|| "not found".into(), |w| w.display().to_string())
        )?;
        let listener = conn::Capped::new(listener, opts.max_connections, opts.idle);
        axum::serve(listener, api::router(served)).await.context("the server stopped")
    })
}

/// The web folder is served to anyone without a token: it may not be the project, lie inside it
/// or hold it, nor hold the annotators file (resolved paths, links included).
fn check_web_dir(web: &std::path::Path, project: &std::path::Path, annotators: &std::path::Path) -> anyhow::Result<()> {
    let real = |p: &std::path::Path| p.canonicalize().with_context(|| format!("cannot resolve {}", p.display()));
    let (w, p) = (real(web)?, real(project)?);
    anyhow::ensure!(
        !w.starts_with(&p) && !p.starts_with(&w),
        "--web {}: the web folder is served without a token, so it may not be, hold or lie inside the project {}",
        web.display(),
        project.display()
    );
    if let Ok(a) = real(annotators) {
        anyhow::ensure!(
            !a.starts_with(&w),
            "--web {}: it holds the annotators file {} (the tokens), which it would serve to anyone",
            web.display(),
            annotators.display()
        );
    }
    Ok(())
}

/// `$CARGO_TARGET_DIR/web-dist` or `target/web-dist`, where `scripts/build_web.sh` writes.
fn default_web_dir() -> Option<PathBuf> {
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| PathBuf::from("target"), PathBuf::from);
    let dir = target.join("web-dist");
    dir.join("index.html").is_file().then_some(dir)
}
