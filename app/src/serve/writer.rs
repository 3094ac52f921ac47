//! The store's one writer thread for `fpl serve`: handlers send a command and wait for its
//! answer, which comes only after the store has written and fsynced the line.

use std::sync::mpsc::{Sender, channel};

use fpl_core::data::{PairRecord, PreferenceStore, StoreEntry, submitted};
use tokio::sync::oneshot;

enum Command {
    /// Stores a pair (or finds the one its submission id already stored).
    Append(PairRecord, oneshot::Sender<Result<PairRecord, String>>),
    /// Retracts the annotator's active pair with this id (None: their newest); answers with it.
    Retract(String, Option<String>, oneshot::Sender<Result<Option<PairRecord>, String>>),
    /// The active pairs now.
    Active(oneshot::Sender<Vec<PairRecord>>),
    /// What became of a submission id.
    Find(String, oneshot::Sender<Found>),
}

/// What the store holds of a submission id.
pub enum Found {
    /// Never stored.
    No,
    /// Stored and active: this pair.
    Active(PairRecord),
    /// Stored, then undone (the pair's id): a replay of it is not stored again.
    Undone(String),
}

/// How often one annotator may undo their label on one pair: a submit-undo loop would otherwise
/// grow the store without bound (two lines per turn).
pub const MAX_UNDOS_PER_PAIR: usize = 3;

/// How many of `annotator`'s labels on the pair of `pair` (either order) the store has retracted.
fn undos_of(store: &PreferenceStore, annotator: &str, pair: &PairRecord) -> usize {
    let key = fpl_core::oracle::sampler_key(&pair.a, &pair.b);
    let on_pair: std::collections::HashSet<&str> = store
        .entries()
        .iter()
        .filter_map(|e| match e {
            StoreEntry::Pair(p) if p.annotator == annotator && fpl_core::oracle::sampler_key(&p.a, &p.b) == key => {
                Some(p.id.as_str())
            }
            _ => None,
        })
        .collect();
    store
        .entries()
        .iter()
        .filter(|e| matches!(e, StoreEntry::Retract { retracts, .. } if on_pair.contains(retracts.as_str())))
        .count()
}

/// Handle to the writer thread.
pub struct StoreWriter {
    commands: Sender<Command>,
}

impl StoreWriter {
    /// Moves `store` onto its own thread.
    pub fn start(mut store: PreferenceStore) -> anyhow::Result<Self> {
        let (commands, inbox) = channel::<Command>();
        std::thread::Builder::new().name("fpl-serve-store".into()).spawn(move || {
            for c in inbox {
                match c {
                    Command::Append(p, reply) => {
                        let _ = reply.send(store.append_pair(p).map_err(|e| e.to_string()));
                    }
                    Command::Retract(annotator, id, reply) => {
                        let pick = {
                            let mut theirs =
                                store.active_pairs().into_iter().rev().filter(|p| p.annotator == annotator);
                            match &id {
                                Some(id) => theirs.find(|p| &p.id == id).cloned(),
                                None => theirs.next().cloned(),
                            }
                        };
                        let done = match (pick, id) {
                            (Some(p), _) if undos_of(&store, &annotator, &p) >= MAX_UNDOS_PER_PAIR => Err(format!(
                                "{} / {} was undone {MAX_UNDOS_PER_PAIR} times already: this label stays",
                                p.a, p.b
                            )),
                            (Some(p), _) => {
                                store.retract(&p.id, &annotator).map(|()| Some(p)).map_err(|e| e.to_string())
                            }
                            (None, Some(id)) => Err(format!("'{id}' is not an active pair of yours (undone already?)")),
                            (None, None) => Ok(None),
                        };
                        let _ = reply.send(done);
                    }
                    Command::Active(reply) => {
                        let _ = reply.send(store.active_pairs().into_iter().cloned().collect());
                    }
                    Command::Find(submission, reply) => {
                        let found = match submitted(store.entries(), &submission) {
                            Some(p) => Found::Active(p.clone()),
                            None => store
                                .entries()
                                .iter()
                                .find_map(|e| match e {
                                    StoreEntry::Pair(p) if !submission.is_empty() && p.submission == submission => {
                                        Some(Found::Undone(p.id.clone()))
                                    }
                                    _ => None,
                                })
                                .unwrap_or(Found::No),
                        };
                        let _ = reply.send(found);
                    }
                }
            }
        })?;
        Ok(Self { commands })
    }

    pub async fn append(&self, pair: PairRecord) -> Result<PairRecord, String> {
        let (tx, rx) = oneshot::channel();
        self.send(Command::Append(pair, tx))?;
        rx.await.map_err(|_| gone())?
    }

    pub async fn retract(&self, annotator: &str, id: Option<String>) -> Result<Option<PairRecord>, String> {
        let (tx, rx) = oneshot::channel();
        self.send(Command::Retract(annotator.to_owned(), id, tx))?;
        rx.await.map_err(|_| gone())?
    }

    pub async fn active(&self) -> Result<Vec<PairRecord>, String> {
        let (tx, rx) = oneshot::channel();
        self.send(Command::Active(tx))?;
        rx.await.map_err(|_| gone())
    }

    pub async fn find(&self, submission: &str) -> Result<Found, String> {
        let (tx, rx) = oneshot::channel();
        self.send(Command::Find(submission.to_owned(), tx))?;
        rx.await.map_err(|_| gone())
    }

    fn send(&self, c: Command) -> Result<(), String> {
        self.commands.send(c).map_err(|_| gone())
    }
}

fn gone() -> String {
    "the store's writer thread stopped".into()
}
