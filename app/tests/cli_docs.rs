//! docs/cli.md is the command line's own help, generated from its clap definitions: this fails
//! when the file is stale. `UPDATE_DOCS=1 cargo test -p fpl-app --test cli_docs` rewrites it.

#[test]
fn the_cli_reference_is_up_to_date() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli.md");
    let want = fpl_app::cli::command::reference();
    if std::env::var_os("UPDATE_DOCS").is_some() {
        std::fs::write(&path, &want).unwrap();
        return;
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "docs/cli.md is stale (a flag or its help changed): run UPDATE_DOCS=1 cargo test -p fpl-app --test cli_docs"
    );
    assert!(
        want.contains("## `fpl reward train`") && want.contains("--mark-weight"),
        "the reference covers subcommands"
    );
}
