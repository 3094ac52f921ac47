//! The annotators of `fpl serve`: a text file of `name token` lines (`#` starts a comment), by
//! default `annotators.txt` in the project folder. `fpl serve add-annotator NAME` appends a line
//! with a new random token.

use std::collections::HashMap;
use std::io::Read as _;
use std::path::Path;

use anyhow::Context as _;

/// Token -> annotator name.
#[derive(Clone, Debug, Default)]
pub struct Annotators {
    by_token: HashMap<String, String>,
}

impl Annotators {
    /// Reads `path`; every problem names the file and the line.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut by_token = HashMap::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let at = || format!("{}:{}", path.display(), i + 1);
            let mut parts = line.split_whitespace();
            let (Some(name), Some(token), None) = (parts.next(), parts.next(), parts.next()) else {
                anyhow::bail!("{}: expected 'name token', found '{line}'", at());
            };
            fpl_core::data::check_id("annotator name", name).with_context(at)?;
            anyhow::ensure!(token.len() >= 16, "{}: the token of '{name}' is shorter than 16 characters", at());
            if let Some(other) = by_token.insert(token.to_owned(), name.to_owned()) {
                anyhow::bail!("{}: '{name}' has the same token as '{other}'", at());
            }
        }
        Ok(Self { by_token })
    }

    /// The annotator a token belongs to.
    pub fn name_of(&self, token: &str) -> Option<&str> {
        self.by_token.get(token).map(String::as_str)
    }

    pub fn len(&self) -> usize {
        self.by_token.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_token.is_empty()
    }

    /// Every name, sorted.
    pub fn names(&self) -> Vec<&str> {
        let mut n: Vec<&str> = self.by_token.values().map(String::as_str).collect();
        n.sort_unstable();
        n
    }
}

/// Appends `name` with a new token to `path` (created if missing); returns the token. A name
/// already in the file is refused (its token stays the only one).
pub fn add(path: &Path, name: &str) -> anyhow::Result<String> {
    fpl_core::data::check_id("annotator name", name)?;
    let existing = if path.exists() { Annotators::load(path)? } else { Annotators::default() };
    anyhow::ensure!(!existing.names().contains(&name), "{}: '{name}' is already an annotator", path.display());
    let token = new_token()?;
    let mut text = if path.exists() {
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?
    } else {
        "# fpl serve annotators: one 'name token' per line. Keep this file private.\n".to_owned()
    };
    if !text.is_empty() && !text.ends_with('\n') {
        text.push('\n');
    }
    text += &format!("{name} {token}\n");
    // Tokens are secrets: the file is its owner's only (0600), however it was before.
    fpl_core::data::write_private(path, text.as_bytes())?;
    Ok(token)
}

/// Makes the annotators file `path` its owner's only (0600) if others could read or write it;
/// returns a note saying so.
pub fn make_private(path: &Path) -> anyhow::Result<Option<String>> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode =
            std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?.permissions().mode();
        if mode & 0o077 != 0 {
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
                .with_context(|| format!("cannot make {} private (chmod 600 it)", path.display()))?;
            return Ok(Some(format!(
                "{}: others could read its tokens (mode {:o}); it is now mode 600",
                path.display(),
                mode & 0o777
            )));
        }
    }
    Ok(None)
}

/// 32 hex characters from the kernel's random source.
fn new_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("cannot read /dev/urandom for a token")?;
    Ok(bytes.iter().fold(String::with_capacity(32), |mut s, b| {
        use std::fmt::Write as _;
        let _ = write!(s, "{b:02x}");
        s
    }))
}

#[cfg(test)]
mod tests {
    use super::{Annotators, add};

    #[test]
    fn added_annotators_load_and_bad_lines_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("annotators.txt");
        let t1 = add(&path, "ann").unwrap();
        let t2 = add(&path, "bob").unwrap();
        assert_ne!(t1, t2);
        let a = Annotators::load(&path).unwrap();
        assert_eq!(a.name_of(&t1), Some("ann"));
        assert_eq!(a.name_of(&t2), Some("bob"));
        assert_eq!(a.name_of("nope"), None);
        assert!(add(&path, "ann").unwrap_err().to_string().contains("already"));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&path), 0o600, "the tokens are the owner's only");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
            add(&path, "cid").unwrap();
            assert_eq!(mode(&path), 0o600, "an add makes a readable file private again");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
            assert!(super::make_private(&path).unwrap().unwrap().contains("mode 600"));
            assert_eq!(mode(&path), 0o600);
            assert!(super::make_private(&path).unwrap().is_none());
        }
        std::fs::write(&path, "ann 0123456789abcdef0123\nbob\n").unwrap();
        let err = Annotators::load(&path).unwrap_err().to_string();
        assert!(err.contains("annotators.txt:2") && err.contains("name token"), "{err}");
    }
}
