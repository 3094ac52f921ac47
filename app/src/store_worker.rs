//! The preference store on its own thread. [`StoreThread`] is the one writer of a store file:
//! it runs the jobs sent to it in order, each with the store, so every append is written and
//! fsynced before the next job starts. The desktop's Annotate view talks to it through
//! [`StoreWorker`] (the UI never waits for the file lock or the fsync; replies come back in
//! order), `fpl serve` through its async handlers (serve/writer.rs). The web build keeps the
//! store in memory instead ([`StoreWorker::in_memory`]), with a hook that persists it.

use std::sync::mpsc::{Receiver, Sender, channel};

use fpl_core::data::{PairRecord, PreferenceStore, StoreEntry, active_pairs, next_id_number, submitted, validate_pair};

/// A job of the store's thread.
type Job = Box<dyn FnOnce(&mut PreferenceStore) + Send>;

/// The thread that owns a preference store and runs jobs on it, one at a time, in the order
/// sent. Dropping it waits for the jobs already sent.
pub struct StoreThread {
    jobs: Option<Sender<Job>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl StoreThread {
    /// Moves `store` onto a new thread called `name`.
    pub fn start(mut store: PreferenceStore, name: &str) -> std::io::Result<Self> {
        let (jobs, inbox) = channel::<Job>();
        let thread = std::thread::Builder::new().name(name.to_owned()).spawn(move || {
            for job in inbox {
                job(&mut store);
            }
        })?;
        Ok(Self { jobs: Some(jobs), thread: Some(thread) })
    }

    /// Queues `job`; an error when the thread has stopped.
    pub fn send(&self, job: impl FnOnce(&mut PreferenceStore) + Send + 'static) -> Result<(), String> {
        let Some(jobs) = &self.jobs else { return Err("the preference store is closed".into()) };
        jobs.send(Box::new(job)).map_err(|_| "the preference store's thread stopped; reopen the project".to_owned())
    }

    /// Runs the jobs already sent, then ends the thread.
    pub fn close(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for StoreThread {
    fn drop(&mut self) {
        self.close();
    }
}

enum Command {
    Append(PairRecord),
    RetractLast { annotator: String },
    Reload,
}

/// What the store did.
#[derive(Debug)]
pub enum StoreEvent {
    /// A pair was stored (with its id), or why not (with the pair, so it is not lost).
    Appended(Result<PairRecord, (PairRecord, String)>),
    /// The last pair of the annotator was retracted (the pair as it was), nothing to undo, or an error.
    Retracted(Result<Option<PairRecord>, String>),
    /// The store was re-read from disk (after an import); the warnings of bad lines.
    Reloaded(Result<Vec<String>, String>),
}

/// A reply: the event and the active pairs after it.
#[derive(Debug)]
pub struct StoreReply {
    pub event: StoreEvent,
    pub active: Vec<PairRecord>,
}

/// Handle to the store thread, or the store itself when it lives in memory.
pub struct StoreWorker {
    thread: Option<StoreThread>,
    /// Where the thread's jobs answer.
    reply_tx: Sender<StoreReply>,
    replies: Receiver<StoreReply>,
    pending: usize,
    ctx: Option<egui::Context>,
    memory: Option<MemoryStore>,
}

/// What one command does to the store on its thread.
fn run(store: &mut PreferenceStore, cmd: Command) -> StoreEvent {
    match cmd {
        Command::Append(pair) => {
            StoreEvent::Appended(store.append_pair(pair.clone()).map_err(|e| (pair, e.to_string())))
        }
        Command::RetractLast { annotator } => {
            let last = store.active_pairs().iter().rev().find(|p| p.annotator == annotator).map(|p| (*p).clone());
            StoreEvent::Retracted(match last {
                None => Ok(None),
                Some(p) => store.retract(&p.id, &annotator).map(|()| Some(p)).map_err(|e| e.to_string()),
            })
        }
        Command::Reload => StoreEvent::Reloaded(match PreferenceStore::open(store.path()) {
            Ok(s) => {
                *store = s;
                Ok(store.problems().iter().map(|p| format!("{}: {p}", store.path().display())).collect())
            }
            Err(e) => Err(e.to_string()),
        }),
    }
}

/// Called with the entries added in memory (not the base ones) after every change.
pub type PersistHook = Box<dyn FnMut(&[StoreEntry])>;

/// A store in memory: the project's entries (read-only) and the ones added here.
struct MemoryStore {
    base: Vec<StoreEntry>,
    added: Vec<StoreEntry>,
    answered: Vec<StoreReply>,
    persist: PersistHook,
}

impl MemoryStore {
    fn all(&self) -> Vec<StoreEntry> {
        self.base.iter().chain(&self.added).cloned().collect()
    }

    fn active(&self) -> Vec<PairRecord> {
        active_pairs(&self.all()).into_iter().cloned().collect()
    }

    fn run(&mut self, cmd: Command) {
        let all = self.all();
        let Some(n) = next_id_number(&all, 0, 0) else {
            let e = "an id number of the store is the largest there is: no new id is left above it".to_owned();
            let event = match cmd {
                Command::Append(pair) => StoreEvent::Appended(Err((pair, e))),
                Command::RetractLast { .. } => StoreEvent::Retracted(Err(e)),
                Command::Reload => StoreEvent::Reloaded(Ok(Vec::new())),
            };
            self.answered.push(StoreReply { event, active: self.active() });
            return;
        };
        let event = match cmd {
            Command::Append(mut pair) => {
                // A retry of a submission already stored: the stored pair, nothing added.
                if let Some(stored) = submitted(&all, &pair.submission) {
                    StoreEvent::Appended(Ok(stored.clone()))
                } else {
                    pair.id = format!("p-{n:06}");
                    StoreEvent::Appended(match validate_pair(&pair) {
                        Ok(()) => {
                            self.added.push(StoreEntry::Pair(pair.clone()));
                            (self.persist)(&self.added);
                            Ok(pair)
                        }
                        Err(e) => Err((pair, e)),
                    })
                }
            }
            Command::RetractLast { annotator } => {
                // Only pairs added here can be undone: the project's own are not ours to retract.
                let active = active_pairs(&all);
                let last = active.iter().rev().find(|p| {
                    p.annotator == annotator
                        && self.added.iter().any(|e| matches!(e, StoreEntry::Pair(q) if q.id == p.id))
                });
                let last = last.map(|p| (*p).clone());
                if let Some(p) = &last {
                    self.added.push(StoreEntry::Retract {
                        id: format!("r-{n:06}"),
                        retracts: p.id.clone(),
                        annotator,
                        at_unix_ms: fpl_core::data::now_unix_ms(),
                    });
                    (self.persist)(&self.added);
                }
                StoreEvent::Retracted(Ok(last))
            }
            Command::Reload => StoreEvent::Reloaded(Ok(Vec::new())),
        };
        self.answered.push(StoreReply { event, active: self.active() });
    }
}

impl StoreWorker {
    /// Moves `store` to a new thread; `ctx` is woken when a reply arrives. A thread that cannot
    /// be started leaves a worker whose every command is refused with the reason.
    pub fn spawn(store: PreferenceStore, ctx: egui::Context) -> Self {
        let (reply_tx, replies) = channel();
        let thread = StoreThread::start(store, "fpl-store").ok();
        Self { thread, reply_tx, replies, pending: 0, ctx: Some(ctx), memory: None }
    }

    /// A store in memory holding the project's `base` entries and the `added` ones (restored from
    /// browser storage); `persist` is called with every new state of the added entries.
    pub fn in_memory(base: Vec<StoreEntry>, added: Vec<StoreEntry>, persist: PersistHook) -> Self {
        let (reply_tx, replies) = channel();
        let memory = MemoryStore { base, added, answered: Vec::new(), persist };
        Self { thread: None, reply_tx, replies, pending: 0, ctx: None, memory: Some(memory) }
    }

    /// The active pairs of an in-memory store (None for the thread-backed one: it answers in replies).
    pub fn active_pairs(&self) -> Option<Vec<PairRecord>> {
        self.memory.as_ref().map(MemoryStore::active)
    }

    /// The entries added to an in-memory store (what the web build downloads).
    pub fn added_entries(&self) -> &[StoreEntry] {
        self.memory.as_ref().map_or(&[], |m| &m.added)
    }

    fn send(&mut self, cmd: Command) -> Result<(), String> {
        if let Some(m) = &mut self.memory {
            m.run(cmd);
            return Ok(());
        }
        let Some(thread) = &self.thread else { return Err("the preference store could not be opened".into()) };
        let (reply_tx, ctx) = (self.reply_tx.clone(), self.ctx.clone());
        thread.send(move |store| {
            let event = run(store, cmd);
            let active = store.active_pairs().into_iter().cloned().collect();
            if reply_tx.send(StoreReply { event, active }).is_ok()
                && let Some(ctx) = ctx
            {
                ctx.request_repaint();
            }
        })?;
        self.pending += 1;
        Ok(())
    }

    /// Queues a pair to append.
    pub fn append(&mut self, pair: PairRecord) -> Result<(), String> {
        self.send(Command::Append(pair))
    }

    /// Queues an undo of `annotator`'s last pair.
    pub fn retract_last(&mut self, annotator: &str) -> Result<(), String> {
        self.send(Command::RetractLast { annotator: annotator.to_owned() })
    }

    /// Queues a re-read of the store file.
    pub fn reload(&mut self) -> Result<(), String> {
        self.send(Command::Reload)
    }

    /// The replies that arrived since the last call.
    pub fn poll(&mut self) -> Vec<StoreReply> {
        if let Some(m) = &mut self.memory {
            return std::mem::take(&mut m.answered);
        }
        let replies: Vec<_> = self.replies.try_iter().collect();
        self.pending = self.pending.saturating_sub(replies.len());
        replies
    }

    /// Commands sent but not answered yet.
    pub fn pending(&self) -> usize {
        self.pending
    }

    /// Waits until every queued command is done (used when the window closes).
    pub fn flush(&mut self) -> Vec<StoreReply> {
        if let Some(t) = &mut self.thread {
            t.close();
        }
        self.poll()
    }
}
