//! BERT's encoder (inference only) on plain `f32` rows, for the sentence encoder: the same
//! arithmetic as candle-transformers' `BertModel` (a test compares the two) without its
//! per-operation overhead. A batch's texts are packed one after another with no padding, so the
//! dense layers are one matrix product over all tokens, and each text attends over its own tokens
//! only (what the attention mask does in the padded form).
//!
//! The profile this replaces (`perf record` on `fpl bench encoder`, one thread): gemm's
//! microkernel 29% of the samples, gemm's packing 23% (hundreds of tiny per-head attention
//! products a layer), libm's scalar `erff` inside GELU 15%, the rest candle's element-wise maps
//! and fresh buffers.

use std::collections::HashMap;

use candle_core::Tensor;
use candle_transformers::models::bert::Config;

use crate::nn::layer_norm_rows_eps as layer_norm;
use crate::nnutil::exp;
use crate::wide::{add_into, wide_fn};
use crate::{Error, Result};

/// A dense layer: weight (out, in) row-major as stored, bias (out).
struct Dense {
    w: Vec<f32>,
    b: Vec<f32>,
}

impl Dense {
    /// x (rows, in) times W^T plus the bias. A few rows (one short text) go through dot products
    /// that read each weight once; gemm would first copy (pack) the whole matrix.
    fn apply(&self, x: &[f32], rows: usize) -> Vec<f32> {
        if rows > 8 {
            return crate::matmul::linear(&self.w, &self.b, x, rows);
        }
        crate::matmul::few_rows(&self.w, &self.b, x, rows)
    }
}

/// A layer norm's scale and shift.
struct Norm {
    w: Vec<f32>,
    b: Vec<f32>,
}

struct Layer {
    query: Dense,
    key: Dense,
    value: Dense,
    attn_out: Dense,
    attn_norm: Norm,
    up: Dense,
    down: Dense,
    out_norm: Norm,
}

/// The weights of a BERT encoder.
pub(super) struct Bert {
    dim: usize,
    heads: usize,
    eps: f32,
    word: Vec<f32>,
    position: Vec<f32>,
    max_positions: usize,
    token_type: Vec<f32>,
    embed_norm: Norm,
    layers: Vec<Layer>,
}

impl Bert {
    /// The weights named as in Hugging Face's BERT checkpoints (with or without a "bert." prefix).
    pub fn new(tensors: &HashMap<String, Tensor>, cfg: &Config) -> Result<Self> {
        let get = |name: &str, len: usize| -> Result<Vec<f32>> {
            let t = tensors
                .get(name)
                .or_else(|| tensors.get(&format!("bert.{name}")))
                .ok_or_else(|| Error::Invalid(format!("the BERT weights lack '{name}'")))?;
            let v = t.flatten_all()?.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>()?;
            if v.len() != len {
                return Err(Error::Invalid(format!("BERT weight '{name}' holds {} values, not {len}", v.len())));
            }
            Ok(v)
        };
        let (d, inner) = (cfg.hidden_size, cfg.intermediate_size);
        if cfg.num_attention_heads == 0 || d % cfg.num_attention_heads != 0 {
            return Err(Error::Invalid(format!("{} attention heads do not divide width {d}", cfg.num_attention_heads)));
        }
        let dense = |name: &str, n_out: usize, n_in: usize| -> Result<Dense> {
            Ok(Dense { w: get(&format!("{name}.weight"), n_out * n_in)?, b: get(&format!("{name}.bias"), n_out)? })
        };
        let norm = |name: &str| -> Result<Norm> {
            Ok(Norm { w: get(&format!("{name}.weight"), d)?, b: get(&format!("{name}.bias"), d)? })
        };
        let layers = (0..cfg.num_hidden_layers)
            .map(|i| {
                let p = format!("encoder.layer.{i}");
                Ok(Layer {
                    query: dense(&format!("{p}.attention.self.query"), d, d)?,
                    key: dense(&format!("{p}.attention.self.key"), d, d)?,
                    value: dense(&format!("{p}.attention.self.value"), d, d)?,
                    attn_out: dense(&format!("{p}.attention.output.dense"), d, d)?,
                    attn_norm: norm(&format!("{p}.attention.output.LayerNorm"))?,
                    up: dense(&format!("{p}.intermediate.dense"), inner, d)?,
                    down: dense(&format!("{p}.output.dense"), d, inner)?,
                    out_norm: norm(&format!("{p}.output.LayerNorm"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            dim: d,
            heads: cfg.num_attention_heads,
            eps: cfg.layer_norm_eps as f32,
            word: get("embeddings.word_embeddings.weight", cfg.vocab_size * d)?,
            position: get("embeddings.position_embeddings.weight", cfg.max_position_embeddings * d)?,
            max_positions: cfg.max_position_embeddings,
            token_type: get("embeddings.token_type_embeddings.weight", cfg.type_vocab_size.max(1) * d)?,
            embed_norm: norm("embeddings.LayerNorm")?,
            layers,
        })
    }

    /// The last hidden state of every token of `texts` (token ids each, token type 0), packed:
    /// text after text, `dim` values a token.
    pub fn forward(&self, texts: &[&[u32]]) -> Result<Vec<f32>> {
        let d = self.dim;
        let vocab = self.word.len() / d;
        let rows: usize = texts.iter().map(|t| t.len()).sum();
        let mut x = Vec::with_capacity(rows * d);
        for ids in texts {
            if ids.len() > self.max_positions {
                return Err(Error::Invalid(format!("a text of {} tokens exceeds {}", ids.len(), self.max_positions)));
            }
            for (p, &id) in ids.iter().enumerate() {
                let id = id as usize;
                if id >= vocab {
                    return Err(Error::Invalid(format!("token id {id} is outside the vocabulary of {vocab}")));
                }
                let (w, pos, ty) = (&self.word[id * d..][..d], &self.position[p * d..][..d], &self.token_type[..d]);
                x.extend(w.iter().zip(pos).zip(ty).map(|((a, b), c)| a + b + c));
            }
        }
        let mut h = vec![0f32; rows * d];
        layer_norm(&x, &self.embed_norm.w, &self.embed_norm.b, self.eps, &mut h);
        let spans: Vec<(usize, usize)> = texts
            .iter()
            .scan(0, |start, t| {
                let span = (*start, t.len());
                *start += t.len();
                Some(span)
            })
            .collect();
        for l in &self.layers {
            let q = l.query.apply(&h, rows);
            let k = l.key.apply(&h, rows);
            let v = l.value.apply(&h, rows);
            let mut ctx = vec![0f32; rows * d];
            for &(start, len) in &spans {
                let range = start * d..(start + len) * d;
                let span = Span { q: &q[range.clone()], k: &k[range.clone()], v: &v[range.clone()], len, dim: d };
                attend(&span, self.heads, &mut ctx[range]);
            }
            let mut a = l.attn_out.apply(&ctx, rows);
            add_into(&mut a, &h);
            layer_norm(&a, &l.attn_norm.w, &l.attn_norm.b, self.eps, &mut h);
            let mut up = l.up.apply(&h, rows);
            gelu_erf(&mut up);
            let mut out = l.down.apply(&up, rows);
            add_into(&mut out, &h);
            layer_norm(&out, &l.out_norm.w, &l.out_norm.b, self.eps, &mut h);
        }
        Ok(h)
    }
}

/// One text's queries, keys and values (`len` tokens of `dim` values each).
struct Span<'a> {
    q: &'a [f32],
    k: &'a [f32],
    v: &'a [f32],
    len: usize,
    dim: usize,
}

wide_fn! {
    /// Softmax attention of every head of one text over its own tokens, into `ctx`.
    fn attend(s: &Span<'_>, heads: usize, ctx: &mut [f32]) {
        let hd = s.dim / heads;
        let scale = 1.0 / (hd as f32).sqrt();
        let mut p = vec![0f32; s.len];
        for h in 0..heads {
            let cols = h * hd..(h + 1) * hd;
            for i in 0..s.len {
                let qi = &s.q[i * s.dim..][cols.clone()];
                for (j, pj) in p.iter_mut().enumerate() {
                    let kj = &s.k[j * s.dim..][cols.clone()];
                    *pj = qi.iter().zip(kj).map(|(a, b)| a * b).sum::<f32>() * scale;
                }
                let max = p.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
                let mut total = 0.0;
                for pj in &mut p {
                    *pj = exp(*pj - max);
                    total += *pj;
                }
                let out = &mut ctx[i * s.dim..][cols.clone()];
                for (j, pj) in p.iter().enumerate() {
                    let w = pj / total;
                    for (o, vj) in out.iter_mut().zip(&s.v[j * s.dim..][cols.clone()]) {
                        *o += w * vj;
                    }
                }
            }
        }
    }
}

wide_fn! {
    /// GELU in its erf form, x / 2 * (1 + erf(x / sqrt 2)), in place.
    fn gelu_erf(x: &mut [f32]) {
        for v in x.iter_mut() {
            *v = 0.5 * *v * (1.0 + erf(*v * std::f32::consts::FRAC_1_SQRT_2));
        }
    }
}

/// erf(x) within 6e-7: Abramowitz and Stegun's 7.1.26 (1.5e-7) plus rounding in f32, in plain
/// arithmetic that vectorises. GELU multiplies the error by x / 2.
#[inline]
fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = t * (0.254_829_6 + t * (-0.284_496_72 + t * (1.421_413_8 + t * (-1.453_152 + t * 1.061_405_4))));
    (1.0 - poly * exp(-a * a)).copysign(x)
}

#[cfg(test)]
mod tests {
    #[test]
    fn erf_is_within_6e7_of_its_series() {
        let worst = (-30_000..=30_000)
            .map(|i| i as f32 * 1e-4)
            .map(|x| (super::erf(x) - series_erf(x)).abs())
            .fold(0f32, f32::max);
        assert!(worst < 6e-7, "worst error {worst}");
        // erf(4) = 0.99999998458..., erf(-6) = -1 to within 3e-17.
        assert!((super::erf(4.0) - 0.999_999_98).abs() < 6e-7 && (super::erf(-6.0) + 1.0).abs() < 6e-7);
    }

    /// erf by its Maclaurin series in f64 (the terms stay below e^9, so about 12 digits survive).
    fn series_erf(x: f32) -> f32 {
        let x = f64::from(x);
        let (mut term, mut sum, mut n) = (x, x, 0.0);
        while term.abs() > 1e-18 {
            n += 1.0;
            term *= -x * x / n;
            sum += term / (2.0 * n + 1.0);
        }
        (sum * 2.0 / std::f64::consts::PI.sqrt()) as f32
    }
}
