//! Data: episodes (observations, actions, body poses, events, metadata) in safetensors files, the
//! project folder that holds them, and the scene description the renderer draws. Wasm-safe.

mod agreement;
mod dataset_info;
mod episode;
mod episode_io;
mod fsutil;
mod ids;
mod prefs;
mod prefs_io;
mod prefs_store;
mod project;
mod scene;
mod seeds;
mod transfer;

pub use agreement::{AnnotatorSummary, AxisAgreement, agreement, annotators};
pub use dataset_info::{DATASET_FILE, DatasetFormat, DatasetInfo, ObsKey};
pub use episode::{
    CameraRef, Episode, EpisodeMeta, Event, EventKind, MAX_DIM, MAX_EPISODE_LEN, Origin, Outcome, Peg,
    RearrangeOutcome, Source, TaskKind,
};
pub use episode_io::{decode_episode, encode_episode};
pub use fsutil::{
    fnv1a_bytes_hex, fnv1a_hex, read_json, status_kib, sync_dir, temp_sibling, write_atomic, write_json, write_private,
};
pub use ids::{MAX_ID_LEN, check_id, id_problem};
pub use prefs::{
    AxisLabel, Mark, PREFS_SCHEMA, PairRecord, Side, StoreEntry, Verdict, new_submission_id, now_unix_ms, submitted,
};
#[cfg(all(feature = "mujoco", not(target_arch = "wasm32")))]
pub(crate) use prefs_io::{csv_document, text_cell};
pub use prefs_io::{export_csv, export_fpl_layout, import_fpl_layout, marks_cell, same_judgement};
pub use prefs_store::{
    LineProblem, PreferenceStore, active_pairs, id_number, next_id_number, parse_store, store_line, validate_pair,
};
pub use project::{PROJECT_FILE, Project, ProjectConfig, SCHEMA_VERSION};
pub use scene::{GeomDesc, GeomShape, SceneDesc};
pub use seeds::{ACCEPTANCE_SEED, DEV_SEEDS, Split, TEST_SEEDS};
pub use transfer::{Exported, Imported, PrefsFormat, export_prefs, import_prefs};
