//! all-MiniLM-L6-v2 through candle: tokenise, run BERT, mean-pool with the attention mask, L2-normalise.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use candle_transformers::models::bert::{BertModel, Config};
use tokenizers::{PaddingParams, PaddingStrategy, Tokenizer};

use crate::{Error, Result};

/// The frozen sentence encoder that embeds axis texts (384-D, unit norm).
pub struct TextEncoder {
    model: BertModel,
    tokenizer: Tokenizer,
    device: Device,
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

        let mut tokenizer = Tokenizer::from_file(&tokenizer_path)
            .map_err(|e| Error::bad_file(&tokenizer_path, format!("not a tokenizer: {e}")))?;
        // The shipped tokenizer pads every input to 128 tokens; pad to the longest in the batch.
        tokenizer
            .with_padding(Some(PaddingParams { strategy: PaddingStrategy::BatchLongest, ..PaddingParams::default() }));

        let device = Device::Cpu;
        let bad_weights =
            |e: candle_core::Error| Error::bad_file(&weights_path, format!("cannot load BERT weights: {e}"));
        // SAFETY-free path: read the file into memory instead of memory-mapping it.
        let vb = VarBuilder::from_buffered_safetensors(
            std::fs::read(&weights_path).map_err(|e| Error::io(&weights_path, e))?,
            DType::F32,
            &device,
        )
        .map_err(bad_weights)?;
        let model = BertModel::load(vb, &config).map_err(bad_weights)?;
        Ok(Self { model, tokenizer, device })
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
        let n = encodings.len();
        let len = encodings.first().map_or(0, tokenizers::Encoding::len);
        let mut ids = Vec::with_capacity(n * len);
        let mut mask = Vec::with_capacity(n * len);
        for enc in &encodings {
            ids.extend(enc.get_ids().iter().copied());
            mask.extend(enc.get_attention_mask().iter().copied());
        }
        let ids = Tensor::from_vec(ids, (n, len), &self.device)?;
        let mask = Tensor::from_vec(mask, (n, len), &self.device)?;
        let type_ids = ids.zeros_like()?;
        let hidden = self.model.forward(&ids, &type_ids, Some(&mask))?; // (n, len, 384)

        let mask_f = mask.to_dtype(DType::F32)?.unsqueeze(2)?; // (n, len, 1)
        let summed = hidden.broadcast_mul(&mask_f)?.sum(1)?; // (n, 384)
        let counts = mask_f.sum(1)?; // (n, 1)
        let mean = summed.broadcast_div(&counts)?;
        let norm = mean.sqr()?.sum_keepdim(1)?.sqrt()?;
        let unit = mean.broadcast_div(&norm)?;
        Ok(unit.to_vec2::<f32>()?)
    }

    /// Embeds one text.
    pub fn embed_one(&self, text: &str) -> Result<Vec<f32>> {
        self.embed(&[text])?.pop().ok_or_else(|| Error::Invalid("encoder returned nothing".into()))
    }
}
