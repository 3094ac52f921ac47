//! `fpl serve` and `fpl serve add-annotator`: the arguments and what they print.

use std::path::Path;
use std::time::Duration;

/// `fpl serve --lease`: a number of seconds, or a number with `s`, `m` or `h`.
pub fn parse_lease(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let (num, unit) = match t.char_indices().find(|(_, c)| !c.is_ascii_digit() && *c != '.') {
        Some((i, _)) => t.split_at(i),
        None => (t, "s"),
    };
    let n: f64 = num.parse().map_err(|_| format!("'{text}' is not a duration (e.g. 90s, 10m, 1h)"))?;
    let scale = match unit {
        "s" => 1.0,
        "m" => 60.0,
        "h" => 3600.0,
        _ => return Err(format!("'{text}': the unit must be s, m or h")),
    };
    let secs = n * scale;
    if !(1.0..=7.0 * 86400.0).contains(&secs) {
        return Err(format!("'{text}': a lease is between one second and seven days"));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// Adds an annotator to the project's annotators file (annotators.txt); prints the token and
/// the URL that carries it.
pub fn add_annotator(project: &Path, name: &str, url: &str) -> anyhow::Result<String> {
    fpl_core::data::Project::open(project)?;
    let path = crate::serve::annotators_path(project);
    let token = crate::serve::annotators::add(&path, name)?;
    Ok(format!(
        "added annotator '{name}' to {}\ntoken {token}\nopen {}/?token={token}\n",
        path.display(),
        url.trim_end_matches('/')
    ))
}

#[cfg(test)]
mod tests {
    use super::parse_lease;

    #[test]
    fn leases_parse_with_units_and_refuse_nonsense() {
        assert_eq!(parse_lease("10m").unwrap().as_secs(), 600);
        assert_eq!(parse_lease("90").unwrap().as_secs(), 90);
        assert_eq!(parse_lease("1.5h").unwrap().as_secs(), 5400);
        assert!(parse_lease("0s").is_err());
        assert!(parse_lease("ten").is_err());
        assert!(parse_lease("5d").is_err());
        assert!(parse_lease("99999999999999999999").is_err());
        assert!(parse_lease("200h").is_err());
    }
}
