//! The browser's local storage: what the annotator entered, per bundle, until it is downloaded.

use fpl_core::data::{StoreEntry, parse_store, store_line};

fn storage() -> Option<web_sys::Storage> {
    web_sys::window()?.local_storage().ok()?
}

fn key(bundle_id: &str, what: &str) -> String {
    format!("fpl-web/{bundle_id}/{what}")
}

/// Reads `what` of `bundle_id` (None if absent or storage is off).
pub fn get(bundle_id: &str, what: &str) -> Option<String> {
    storage()?.get_item(&key(bundle_id, what)).ok()?
}

/// Writes (`Some`) or removes (`None`) `what` of `bundle_id`; false if the browser refused.
pub fn set(bundle_id: &str, what: &str, value: Option<&str>) -> bool {
    let Some(s) = storage() else { return false };
    let k = key(bundle_id, what);
    match value {
        Some(v) => s.set_item(&k, v).is_ok(),
        None => s.remove_item(&k).is_ok(),
    }
}

/// The entries as store JSONL (one line each, newline-terminated): the preference file.
pub fn to_jsonl(entries: &[StoreEntry]) -> String {
    entries.iter().filter_map(|e| store_line(e).ok()).map(|l| l + "\n").collect()
}

/// The entries of store JSONL, and the problems of lines that did not parse.
pub fn from_jsonl(text: &str) -> (Vec<StoreEntry>, Vec<String>) {
    let (entries, problems) = parse_store(text.as_bytes(), 1, 0);
    (entries.into_iter().map(|(_, e)| e).collect(), problems.iter().map(ToString::to_string).collect())
}
