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

/// The packed forward pass gives candle-transformers' `BertModel` embeddings (padded batch,
/// attention mask, masked mean) to 1e-5, for texts of different lengths in one batch. Behind the
/// `candle-bert` feature (scripts/bench.sh: `cargo test -p fpl-core --features candle-bert`), so the
/// default build does not compile candle-transformers; `matches_independent_python_reference`
/// above checks the same encoder in every test run.
#[cfg(feature = "candle-bert")]
#[test]
fn matches_candle_bert_on_a_padded_batch() {
    use candle_core::{DType, Device, Tensor};
    use candle_transformers::models::bert::{BertModel, Config};
    let dir = fpl_core::paths::minilm_dir();
    let cfg: Config = serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap();
    let vb = candle_nn::VarBuilder::from_buffered_safetensors(
        std::fs::read(dir.join("model.safetensors")).unwrap(),
        DType::F32,
        &Device::Cpu,
    )
    .unwrap();
    let model = BertModel::load(vb, &cfg).unwrap();
    let mut tok = tokenizers::Tokenizer::from_file(dir.join("tokenizer.json")).unwrap();
    tok.with_padding(Some(tokenizers::PaddingParams {
        strategy: tokenizers::PaddingStrategy::BatchLongest,
        ..Default::default()
    }));
    let texts = ["speed", "placed the can gently on its target", "right peg", "how quickly it finishes the task"];
    let enc = tok.encode_batch(texts.to_vec(), true).unwrap();
    let (n, len) = (enc.len(), enc[0].len());
    let ids: Vec<u32> = enc.iter().flat_map(|e| e.get_ids().to_vec()).collect();
    let mask: Vec<u32> = enc.iter().flat_map(|e| e.get_attention_mask().to_vec()).collect();
    let ids = Tensor::from_vec(ids, (n, len), &Device::Cpu).unwrap();
    let mask = Tensor::from_vec(mask, (n, len), &Device::Cpu).unwrap();
    let hidden = model.forward(&ids, &ids.zeros_like().unwrap(), Some(&mask)).unwrap();
    let m = mask.to_dtype(DType::F32).unwrap().unsqueeze(2).unwrap();
    let mean = hidden.broadcast_mul(&m).unwrap().sum(1).unwrap().broadcast_div(&m.sum(1).unwrap()).unwrap();
    let unit = mean.broadcast_div(&mean.sqr().unwrap().sum_keepdim(1).unwrap().sqrt().unwrap()).unwrap();
    let want = unit.to_vec2::<f32>().unwrap();
    let got = TextEncoder::load_default().unwrap().embed(&texts).unwrap();
    for ((t, g), w) in texts.iter().zip(&got).zip(&want) {
        let diff = g.iter().zip(w).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(diff < 1e-5, "{t}: max |ours - candle| = {diff}");
    }
}
