//! `fpl serve`'s side of the store's one writer thread ([`StoreThread`]): a handler sends a job
//! and awaits its answer, which comes only after the store has written and fsynced the line.

use fpl_core::data::{PairRecord, PreferenceStore, StoreEntry, submitted};
use tokio::sync::oneshot;

use crate::store_worker::StoreThread;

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
    thread: StoreThread,
}

impl StoreWriter {
    /// Moves `store` onto its own thread.
    pub fn start(store: PreferenceStore) -> anyhow::Result<Self> {
        Ok(Self { thread: StoreThread::start(store, "fpl-serve-store")? })
    }

    /// Runs `job` on the store's thread, after the jobs sent before it, and answers with its result.
    async fn call<T: Send + 'static>(
        &self,
        job: impl FnOnce(&mut PreferenceStore) -> T + Send + 'static,
    ) -> Result<T, String> {
        let (tx, rx) = oneshot::channel();
        self.thread.send(move |store| {
            let _ = tx.send(job(store));
        })?;
        rx.await.map_err(|_| "the store's writer thread stopped".to_owned())
    }

    /// Stores a pair (or finds the one its submission id already stored).
    pub async fn append(&self, pair: PairRecord) -> Result<PairRecord, String> {
        self.call(move |store| store.append_pair(pair).map_err(|e| e.to_string())).await?
    }

    /// Retracts the annotator's active pair with this id (None: their newest); answers with it.
    pub async fn retract(&self, annotator: &str, id: Option<String>) -> Result<Option<PairRecord>, String> {
        let annotator = annotator.to_owned();
        self.call(move |store| retract(store, &annotator, id)).await?
    }

    /// The active pairs now.
    pub async fn active(&self) -> Result<Vec<PairRecord>, String> {
        self.call(|store| store.active_pairs().into_iter().cloned().collect()).await
    }

    /// What became of a submission id.
    pub async fn find(&self, submission: &str) -> Result<Found, String> {
        let submission = submission.to_owned();
        self.call(move |store| find(store, &submission)).await
    }
}

fn retract(store: &mut PreferenceStore, annotator: &str, id: Option<String>) -> Result<Option<PairRecord>, String> {
    let pick = {
        let mut theirs = store.active_pairs().into_iter().rev().filter(|p| p.annotator == annotator);
        match &id {
            Some(id) => theirs.find(|p| &p.id == id).cloned(),
            None => theirs.next().cloned(),
        }
    };
    match (pick, id) {
        (Some(p), _) if undos_of(store, annotator, &p) >= MAX_UNDOS_PER_PAIR => {
            Err(format!("{} / {} was undone {MAX_UNDOS_PER_PAIR} times already: this label stays", p.a, p.b))
        }
        (Some(p), _) => store.retract(&p.id, annotator).map(|()| Some(p)).map_err(|e| e.to_string()),
        (None, Some(id)) => Err(format!("'{id}' is not an active pair of yours (undone already?)")),
        (None, None) => Ok(None),
    }
}

fn find(store: &PreferenceStore, submission: &str) -> Found {
    match submitted(store.entries(), submission) {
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
    }
}
