//! The real all-MiniLM-L6-v2 weights embed axis texts through candle.
#![cfg(feature = "encoder")]
#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions")]

use fpl_core::axes::{TextEncoder, cosine};

#[test]
fn embeddings_are_unit_norm_and_group_synonyms() {
    let enc = TextEncoder::load_default().unwrap();
    let texts = ["speed", "fast", "how quickly the robot finishes", "nut on left peg", "carefulness"];
    let e = enc.embed(&texts).unwrap();
    assert_eq!(e.len(), texts.len());
    for (t, v) in texts.iter().zip(&e) {
        assert_eq!(v.len(), TextEncoder::DIM);
        let norm: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "{t}: norm {norm}");
    }
    let speed_fast = cosine(&e[0], &e[1]);
    let speed_peg = cosine(&e[0], &e[3]);
    assert!(speed_fast > speed_peg + 0.2, "cos(speed, fast) = {speed_fast}, cos(speed, nut on left peg) = {speed_peg}");
}

#[test]
fn batch_padding_does_not_change_an_embedding() {
    let enc = TextEncoder::load_default().unwrap();
    let alone = enc.embed_one("speed").unwrap();
    let batched = enc.embed(&["speed", "how quickly the robot finishes the task"]).unwrap();
    let diff = alone.iter().zip(&batched[0]).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(diff < 1e-5, "padding changed the embedding by {diff}");
}

/// `tests/reference/minilm_reference.py` computes the same model in plain Python from the same
/// safetensors file; candle must agree to 1e-4 in every component.
#[test]
fn matches_independent_python_reference() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/reference/minilm_reference.json");
    let reference: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let enc = TextEncoder::load_default().unwrap();
    let entries = reference["embeddings"].as_object().unwrap();
    assert!(!entries.is_empty());
    for (text, entry) in entries {
        let expected: Vec<f32> =
            entry["embedding"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        let got = enc.embed_one(text).unwrap();
        assert_eq!(got.len(), expected.len());
        let max_diff = got.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(max_diff < 1e-4, "{text}: max |candle - reference| = {max_diff}");
    }
}

#[test]
fn missing_weights_folder_is_a_clear_error() {
    let Err(err) = TextEncoder::load(std::path::Path::new("/nonexistent/minilm")) else {
        panic!("loading from a missing folder must fail");
    };
    let msg = err.to_string();
    assert!(msg.contains("/nonexistent/minilm") && msg.contains("scripts/setup.sh"), "{msg}");
}
