//! BERT's encoder (inference only), declared on the layers of `crate::nn`, for the sentence
//! encoder: the same arithmetic as Hugging Face's `BertModel` (tests compare it with a plain-Python
//! reference and, behind the `candle-bert` feature, with candle-transformers' `BertModel`).
//! A batch's texts are packed one after another with no padding, so the dense layers are one
//! matrix product over all tokens, and each text attends over its own tokens only (what the
//! attention mask does in the padded form).

use std::collections::HashMap;

use candle_core::Tensor;
use serde::Deserialize;

use crate::nn::{Add, Attention, AttnMask, Embedding, GeluErf, LayerNorm, Linear, Ops, Params, Tape};
use crate::{Error, Result};

struct Layer {
    query: Linear,
    key: Linear,
    value: Linear,
    attn_out: Linear,
    attn_norm: LayerNorm,
    up: Linear,
    down: Linear,
    out_norm: LayerNorm,
}

/// The fields of a Hugging Face BERT `config.json` the encoder uses; the others are ignored.
#[derive(Debug, Clone, Deserialize)]
pub(super) struct Config {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub max_position_embeddings: usize,
    #[serde(default = "one")]
    pub type_vocab_size: usize,
    pub layer_norm_eps: f64,
    #[serde(default = "gelu")]
    pub hidden_act: String,
    #[serde(default = "absolute")]
    pub position_embedding_type: String,
}

fn one() -> usize {
    1
}
fn gelu() -> String {
    "gelu".to_owned()
}
fn absolute() -> String {
    "absolute".to_owned()
}

impl Config {
    /// What this encoder cannot compute: another activation, another position embedding, or
    /// widths that do not fit together.
    pub fn problem(&self) -> Option<String> {
        if self.hidden_act != "gelu" {
            return Some(format!("hidden_act {:?}: only \"gelu\" (erf) is implemented", self.hidden_act));
        }
        if self.position_embedding_type != "absolute" {
            return Some(format!(
                "position_embedding_type {:?}: only \"absolute\" is implemented",
                self.position_embedding_type
            ));
        }
        if self.num_attention_heads == 0 || !self.hidden_size.is_multiple_of(self.num_attention_heads) {
            return Some(format!(
                "{} attention heads do not divide width {}",
                self.num_attention_heads, self.hidden_size
            ));
        }
        let dims = [self.vocab_size, self.hidden_size, self.intermediate_size, self.max_position_embeddings];
        if dims.iter().any(|&d| d == 0 || d > 1 << 20) || self.num_hidden_layers > 256 {
            return Some(format!("implausible sizes {dims:?}, {} layers", self.num_hidden_layers));
        }
        None
    }
}

/// A BERT encoder and its weights.
pub(super) struct Bert {
    heads: usize,
    max_positions: usize,
    vocab: usize,
    word: Embedding,
    position: Embedding,
    token_type: Embedding,
    embed_norm: LayerNorm,
    layers: Vec<Layer>,
    params: Params,
}

impl Bert {
    /// The network of `cfg` with the weights named as in Hugging Face's BERT checkpoints (with or
    /// without a "bert." prefix).
    pub fn new(tensors: &HashMap<String, Tensor>, cfg: &Config) -> Result<Self> {
        let (d, inner) = (cfg.hidden_size, cfg.intermediate_size);
        if let Some(problem) = cfg.problem() {
            return Err(Error::model("the MiniLM weights", problem));
        }
        let eps = cfg.layer_norm_eps as f32;
        let mut p = Params::new();
        let layers = (0..cfg.num_hidden_layers)
            .map(|i| {
                let n = |part: &str| format!("encoder.layer.{i}.{part}");
                Layer {
                    query: Linear::new(&mut p, &n("attention.self.query"), d, d),
                    key: Linear::new(&mut p, &n("attention.self.key"), d, d),
                    value: Linear::new(&mut p, &n("attention.self.value"), d, d),
                    attn_out: Linear::new(&mut p, &n("attention.output.dense"), d, d),
                    attn_norm: LayerNorm::with_eps(&mut p, &n("attention.output.LayerNorm"), d, eps),
                    up: Linear::new(&mut p, &n("intermediate.dense"), d, inner),
                    down: Linear::new(&mut p, &n("output.dense"), inner, d),
                    out_norm: LayerNorm::with_eps(&mut p, &n("output.LayerNorm"), d, eps),
                }
            })
            .collect();
        let word = Embedding::new(&mut p, "embeddings.word_embeddings", cfg.vocab_size, d);
        let position = Embedding::new(&mut p, "embeddings.position_embeddings", cfg.max_position_embeddings, d);
        let token_type = Embedding::new(&mut p, "embeddings.token_type_embeddings", cfg.type_vocab_size.max(1), d);
        let embed_norm = LayerNorm::with_eps(&mut p, "embeddings.LayerNorm", d, eps);
        let named: HashMap<String, Tensor> =
            tensors.iter().map(|(k, v)| (k.strip_prefix("bert.").unwrap_or(k).to_owned(), v.clone())).collect();
        p.set_from(&named).map_err(|e| Error::model("the MiniLM weights", e))?;
        Ok(Self {
            heads: cfg.num_attention_heads,
            max_positions: cfg.max_position_embeddings,
            vocab: cfg.vocab_size,
            word,
            position,
            token_type,
            embed_norm,
            layers,
            params: p,
        })
    }

    /// The weights.
    #[cfg(test)]
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The last hidden state of every token of `texts` (token ids each, token type 0), packed.
    pub fn hidden<O: Ops>(&self, o: &mut O, texts: &[&[u32]]) -> Result<O::V> {
        let mut ids = Vec::new();
        let mut positions = Vec::new();
        for t in texts {
            if t.len() > self.max_positions {
                return Err(Error::Invalid(format!("a text of {} tokens exceeds {}", t.len(), self.max_positions)));
            }
            if let Some(&id) = t.iter().find(|&&id| id as usize >= self.vocab) {
                return Err(Error::Invalid(format!("token id {id} is outside the vocabulary of {}", self.vocab)));
            }
            ids.extend(t.iter().map(|&id| id as usize));
            positions.extend(0..t.len());
        }
        let rows = ids.len();
        let w = o.apply(self.word.at(ids), &[])?;
        let pos = o.apply(self.position.at(positions), &[])?;
        let ty = o.apply(self.token_type.at(vec![0; rows]), &[])?;
        let x = o.apply(Add, &[&w, &pos])?;
        let x = o.apply(Add, &[&x, &ty])?;
        let mut h = o.apply(self.embed_norm, &[&x])?;
        let lens: Vec<usize> = texts.iter().map(|t| t.len()).collect();
        for l in &self.layers {
            let q = o.apply(l.query, &[&h])?;
            let k = o.apply(l.key, &[&h])?;
            let v = o.apply(l.value, &[&h])?;
            let ctx = o.apply(Attention::packed(self.heads, lens.clone(), AttnMask::Full), &[&q, &k, &v])?;
            let a = o.apply(l.attn_out, &[&ctx])?;
            let a = o.apply(Add, &[&a, &h])?;
            h = o.apply(l.attn_norm, &[&a])?;
            let up = o.apply(l.up, &[&h])?;
            let up = o.apply(GeluErf, &[&up])?;
            let out = o.apply(l.down, &[&up])?;
            let out = o.apply(Add, &[&out, &h])?;
            h = o.apply(l.out_norm, &[&out])?;
        }
        Ok(h)
    }

    /// [`Self::hidden`] on buffers: `dim` values a token, text after text.
    pub fn forward(&self, texts: &[&[u32]]) -> Result<Vec<f32>> {
        let mut tape = Tape::new(&self.params, false);
        let h = self.hidden(&mut tape, texts)?;
        Ok(tape.value(h).data.clone())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use candle_core::{Device, Tensor};

    use super::Bert;
    use crate::nn::check::{NET_TOL, close, flat};
    use crate::nn::{CandleOps, CandleParams};
    use crate::rng::Rng;

    /// A small random BERT: the declaration run on buffers and in candle gives the same hidden
    /// states for texts of different lengths packed in one batch (the real weights against
    /// the Python reference and candle-transformers' `BertModel`: `tests/encoder_smoke.rs`).
    #[test]
    fn the_buffer_and_candle_passes_agree() {
        let cfg: super::Config = serde_json::from_str(
            r#"{"vocab_size": 30, "hidden_size": 8, "num_hidden_layers": 2, "num_attention_heads": 2,
                "intermediate_size": 12, "hidden_act": "gelu", "hidden_dropout_prob": 0.0,
                "max_position_embeddings": 16, "type_vocab_size": 2, "initializer_range": 0.02,
                "layer_norm_eps": 1e-12, "pad_token_id": 0}"#,
        )
        .unwrap();
        let mut rng = Rng::new(3);
        let mut tensors = HashMap::new();
        let mut shapes = vec![
            ("embeddings.word_embeddings.weight".to_owned(), vec![30, 8]),
            ("embeddings.position_embeddings.weight".to_owned(), vec![16, 8]),
            ("embeddings.token_type_embeddings.weight".to_owned(), vec![2, 8]),
            ("embeddings.LayerNorm.weight".to_owned(), vec![8]),
            ("embeddings.LayerNorm.bias".to_owned(), vec![8]),
        ];
        for i in 0..2 {
            for (part, shape) in [
                ("attention.self.query", [8, 8]),
                ("attention.self.key", [8, 8]),
                ("attention.self.value", [8, 8]),
                ("attention.output.dense", [8, 8]),
                ("intermediate.dense", [12, 8]),
                ("output.dense", [8, 12]),
            ] {
                shapes.push((format!("encoder.layer.{i}.{part}.weight"), shape.to_vec()));
                shapes.push((format!("encoder.layer.{i}.{part}.bias"), vec![shape[0]]));
            }
            for part in ["attention.output.LayerNorm", "output.LayerNorm"] {
                shapes.push((format!("encoder.layer.{i}.{part}.weight"), vec![8]));
                shapes.push((format!("encoder.layer.{i}.{part}.bias"), vec![8]));
            }
        }
        for (name, shape) in shapes {
            let n: usize = shape.iter().product();
            let v: Vec<f32> = (0..n).map(|_| 0.5 * rng.normal() as f32).collect();
            tensors.insert(format!("bert.{name}"), Tensor::from_vec(v, shape, &Device::Cpu).unwrap());
        }
        let bert = Bert::new(&tensors, &cfg).unwrap();
        let texts: [&[u32]; 3] = [&[1, 5, 7, 2], &[1, 2], &[1, 29, 3, 3, 4, 9, 2]];
        let ours = bert.forward(&texts).unwrap();
        let cp = CandleParams::new(bert.params()).unwrap();
        let theirs = bert.hidden(&mut CandleOps { params: &cp }, &texts).unwrap();
        close(&ours, &flat(&theirs), NET_TOL, "hidden states");
        assert!(bert.forward(&[&[1, 30]]).unwrap_err().to_string().contains("outside the vocabulary"));
    }
}
