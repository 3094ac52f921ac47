//! Live steering: a policy drives a MuJoCo task on a worker thread at 20 Hz real time (times a
//! speed multiplier); the UI sends commands (run, pause, step, reset, new target, new temperature
//! and guidance) and reads a
//! shared snapshot of the episode, never waiting on the simulation.

use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex, MutexGuard};

use fpl_core::data::{Episode, Outcome};
use fpl_core::policy::Sampling;

use super::setup::SteerSetup;
use super::worker;

/// What the UI asks the worker to do.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    Run,
    Pause,
    /// One control step (while paused).
    Step,
    /// A new episode from this seed (paused).
    Reset(u64),
    /// A new target; the policy uses it from its next chunk.
    Target(Vec<f32>),
    /// New temperature and guidance, from the next chunk (and for the next episodes).
    Sampling(Sampling),
    /// Real-time factor (1 = 20 control steps a second).
    Speed(f64),
    /// Stream to Rerun from now on (true) or stop (false).
    Rerun(bool),
}

/// The end of an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeEnd {
    pub success: bool,
    pub outcome: Outcome,
    /// Time to first success (T1S), in control steps.
    pub first_success_step: Option<usize>,
    pub steps: usize,
}

/// The episode as the worker last published it.
#[derive(Clone, Debug, Default)]
pub struct LiveState {
    pub seed: u64,
    /// Control steps taken.
    pub step: usize,
    pub running: bool,
    pub speed: f64,
    /// Body poses now (`n_bodies x 7`).
    pub poses: Vec<f32>,
    /// The target asked for at each step it changed (the first at step 0).
    pub targets: Vec<(usize, Vec<f32>)>,
    /// The temperature and guidance asked for at each step they changed (the first at step 0).
    pub sampling: Vec<(usize, Sampling)>,
    /// The step at which each chunk was planned and the target it was planned with.
    pub planned: Vec<(usize, Vec<f32>)>,
    /// Per reward axis: (step, g) of the tokens scored so far.
    pub rewards: Vec<Vec<(usize, f32)>>,
    /// The last action.
    pub action: Option<[f32; 4]>,
    pub end: Option<EpisodeEnd>,
    /// The finished episode (source = rollout, targets recorded), ready to add to the project.
    pub episode: Option<Arc<Episode>>,
    /// A failure of the policy or the simulation.
    pub error: Option<String>,
    /// Where the Rerun recording goes (or why it does not).
    pub rerun: Option<String>,
    /// Control steps a second over the last second of running.
    pub steps_per_sec: f64,
}

/// A running steering session: the worker thread and its shared state.
pub struct LiveSession {
    tx: Sender<Command>,
    handle: Option<std::thread::JoinHandle<()>>,
    state: Arc<Mutex<LiveState>>,
    pub setup: Arc<SteerSetup>,
}

impl LiveSession {
    /// Starts the worker with a paused episode from `seed` and `target`; `ctx` is repainted on updates.
    pub fn start(setup: Arc<SteerSetup>, seed: u64, target: Vec<f32>, ctx: Option<egui::Context>) -> Self {
        let state = Arc::new(Mutex::new(LiveState { seed, speed: 1.0, ..LiveState::default() }));
        let (tx, rx) = std::sync::mpsc::channel();
        let (s, st) = (Arc::clone(&setup), Arc::clone(&state));
        let spawned = std::thread::Builder::new()
            .name("fpl-steer".into())
            .spawn(move || worker::run(&s, &st, &rx, seed, target, ctx.as_ref()));
        let handle = match spawned {
            Ok(h) => Some(h),
            Err(e) => {
                lock(&state).error = Some(format!("cannot start the simulation thread: {e}"));
                None
            }
        };
        Self { tx, handle, state, setup }
    }

    /// Stops the worker and waits for it (its Rerun recording is flushed and closed).
    pub fn stop(self) {
        let Self { tx, handle, .. } = self;
        drop(tx);
        if let Some(h) = handle {
            drop(h.join());
        }
    }

    /// Sends a command (ignored once the worker has stopped).
    pub fn send(&self, cmd: Command) {
        drop(self.tx.send(cmd));
    }

    /// A copy of the latest state.
    pub fn snapshot(&self) -> LiveState {
        lock(&self.state).clone()
    }

    /// The shared state, locked briefly by the caller.
    pub fn state(&self) -> MutexGuard<'_, LiveState> {
        lock(&self.state)
    }
}

pub(super) fn lock(m: &Mutex<LiveState>) -> MutexGuard<'_, LiveState> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
