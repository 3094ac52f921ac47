//! The names that become file or folder names (episode ids, pair ids, model and policy names):
//! letters, digits, '_', '.', '-', no "..", so that no name read from a file or typed on the
//! command line can point a write or a delete outside its folder.

/// The longest id accepted.
pub const MAX_ID_LEN: usize = 128;

/// Why `id` cannot name a file, or `None` when it can.
pub fn id_problem(id: &str) -> Option<String> {
    if id.is_empty() {
        return Some("the id is empty".into());
    }
    if id.len() > MAX_ID_LEN {
        return Some(format!("the id is {} characters long (at most {MAX_ID_LEN})", id.len()));
    }
    if let Some(c) = id.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))) {
        return Some(format!(
            "id '{}' holds {c:?} (only letters, digits, '_', '.' and '-' are allowed)",
            id.escape_debug()
        ));
    }
    if id.contains("..") || id.starts_with('.') {
        return Some(format!("id '{id}' starts with '.' or holds \"..\""));
    }
    None
}

/// `Ok` when `id` can name a file; otherwise an error saying which `what` (e.g. "episode id")
/// and why.
pub fn check_id(what: &str, id: &str) -> crate::Result<()> {
    id_problem(id).map_or(Ok(()), |p| Err(crate::Error::Invalid(format!("{what}: {p}"))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_that_could_leave_their_folder_are_refused() {
        for ok in ["demo-00012", "reward-text-s0", "fpl_s1.v2", "A-b_9"] {
            assert_eq!(id_problem(ok), None, "{ok}");
        }
        for bad in ["", "..", "../x", "a/b", "a\\b", "/abs", ".hidden", "a..b", "tab\there", "é", &"x".repeat(129)] {
            assert!(id_problem(bad).is_some(), "{bad:?} was accepted");
        }
    }
}
