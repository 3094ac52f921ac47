//! all-MiniLM-L6-v2: tokenise, run BERT (`bert.rs`), mean-pool over each text's tokens, L2-normalise.

use std::path::{Path, PathBuf};

use candle_core::Device;
use tokenizers::Tokenizer;

use super::bert::{Bert, Config};
use crate::{Error, Result};

/// The frozen sentence encoder that embeds axis texts (384-D, unit norm).
pub struct TextEncoder {
    model: Bert,
    tokenizer: Tokenizer,
}

impl TextEncoder {
    /// Dimension of the embeddings.
    pub const DIM: usize = 384;

    /// Loads the encoder from the folder `scripts/setup.sh` installs (see [`crate::paths::minilm_dir`]).
    pub fn load_default() -> Result<Self> {
        Self::load(&crate::paths::minilm_dir())
    }

    /// Loads `config.json`, `tokenizer.json` and `model.safetensors` from `dir`.
    pub fn load(dir: &Path) -> Result<Self> {
        let file = |name: &str| -> Result<PathBuf> {
            let path = dir.join(name);
            if path.is_file() { Ok(path) } else { Err(Error::MissingAsset { what: "all-MiniLM-L6-v2 file", path }) }
        };
        let config_path = file("config.json")?;
        let tokenizer_path = file("tokenizer.json")?;
        let weights_path = file("model.safetensors")?;

        let config_text = std::fs::read_to_string(&config_path).map_err(|e| Error::io(&config_path, e))?;
        let config: Config = serde_json::from_str(&config_text)
            .map_err(|e| Error::bad_file(&config_path, format!("not a BERT config: {e}")))?;
        if let Some(problem) = config.problem() {
            return Err(Error::bad_file(&config_path, problem));
        }
        if config.hidden_size != Self::DIM {
            return Err(Error::bad_file(&config_path, format!("width {}, not {}", config.hidden_size, Self::DIM)));
        }

        let mut tokenizer = Tokenizer::from_file(&tokenizer_path)
            .map_err(|e| Error::bad_file(&tokenizer_path, format!("not a tokenizer: {e}")))?;
        // The shipped tokenizer pads every input to 128 tokens; the texts of a batch are packed
        // without padding instead (`Bert::forward`).
        tokenizer.with_padding(None);

        let bad_weights =
            |e: candle_core::Error| Error::bad_file(&weights_path, format!("cannot load BERT weights: {e}"));
        let bytes = std::fs::read(&weights_path).map_err(|e| Error::io(&weights_path, e))?;
        let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(bad_weights)?;
        let model = Bert::new(&tensors, &config).map_err(|e| Error::bad_file(&weights_path, e.to_string()))?;
        Ok(Self { model, tokenizer })
    }

    /// Embeds each text; returns one unit-norm 384-D vector per text, in order.
    pub fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        if texts.is_empty() {
            return Ok(Vec::new());
        }
        let encodings = self
            .tokenizer
            .encode_batch(texts.to_vec(), true)
            .map_err(|e| Error::Invalid(format!("tokenizer failed: {e}")))?;
        let ids: Vec<&[u32]> = encodings.iter().map(tokenizers::Encoding::get_ids).collect();
        // Batches of 64 texts: one pass keeps every layer's output until it ends.
        let mut hidden = Vec::new();
        for batch in ids.chunks(64) {
            hidden.extend(self.model.forward(batch)?);
        }
        // Mean over each text's tokens, then unit length.
        let d = Self::DIM;
        let mut rows = hidden.chunks_exact(d);
        let mut out = Vec::with_capacity(ids.len());
        for t in &ids {
            let mut mean = vec![0f32; d];
            for row in rows.by_ref().take(t.len()) {
                mean.iter_mut().zip(row).for_each(|(m, v)| *m += v);
            }
            let n = t.len().max(1) as f32;
            for m in &mut mean {
                *m /= n;
            }
            let norm = mean.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
            for m in &mut mean {
                *m /= norm;
            }
            out.push(mean);
        }
        Ok(out)
    }

    /// Embeds one text.
    pub fn embed_one(&self, text: &str) -> Result<Vec<f32>> {
        self.embed(&[text])?.pop().ok_or_else(|| Error::Internal("encoder returned nothing"))
    }
}
