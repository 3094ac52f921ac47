//! Synonym suggestions with the real MiniLM encoder (installed by scripts/setup.sh into .cache/).
#![allow(clippy::unwrap_used, reason = "tests")]

use fpl_app::synonyms::SynonymWorker;

fn ask(worker: &SynonymWorker, typed: &str, vocab: &[&str]) -> Option<(String, f32)> {
    worker.ask(typed, vocab.iter().map(|s| (*s).to_owned()).collect());
    let start = std::time::Instant::now();
    loop {
        if let Some(answer) = worker.poll().pop() {
            return answer.unwrap().known;
        }
        assert!(start.elapsed().as_secs() < 120, "no answer");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn a_new_phrasing_is_matched_to_the_known_axis_it_means() {
    let worker = SynonymWorker::spawn(egui::Context::default());
    let vocab = ["speed", "right peg", "gentle placement"];
    for (typed, want) in [
        ("quickness", "speed"),
        ("fast", "speed"),
        ("peg on the right", "right peg"),
        ("placed it softly", "gentle placement"),
    ] {
        let got = ask(&worker, typed, &vocab);
        eprintln!("{typed} -> {got:?}");
        assert_eq!(got.as_ref().map(|g| g.0.as_str()), Some(want), "{typed}");
    }
    // Opposites are never proposed even when the embeddings are close ("left peg" vs "right peg").
    let got = ask(&worker, "left peg", &vocab);
    eprintln!("left peg -> {got:?}");
    assert!(got.as_ref().is_none_or(|g| g.0 != "right peg"), "{got:?}");
    // Something unrelated gets no suggestion.
    let got = ask(&worker, "colour of the table", &vocab);
    eprintln!("colour of the table -> {got:?}");
    assert!(got.is_none(), "{got:?}");
}
