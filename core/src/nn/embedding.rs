//! A learned table looked up by index: row `index[r]` of the table for output row r.

use candle_core::Tensor;

use super::{Back, Buf, Cache, CandleParams, Init, Layer, ParamId, Params};
use crate::Result;

/// A table of `n` rows of width `d`.
#[derive(Clone, Copy, Debug)]
pub struct Embedding {
    pub table: ParamId,
    pub n: usize,
    pub d: usize,
}

/// The table looked up at `index` (the layer applied to no input).
#[derive(Clone, Debug)]
pub struct Lookup {
    pub table: Embedding,
    pub index: Vec<usize>,
}

impl Embedding {
    /// Declares `name.weight` (n, d), U(+/-1/sqrt(d)).
    pub fn new(p: &mut Params, name: &str, n: usize, d: usize) -> Self {
        Self { table: p.add(&format!("{name}.weight"), &[n, d], Init::Uniform { fan_in: d }), n, d }
    }

    /// The lookup of rows `index` (each below `n`).
    pub fn at(&self, index: Vec<usize>) -> Lookup {
        Lookup { table: *self, index }
    }
}

impl Layer for Lookup {
    fn forward(&self, p: &Params, _: &[&Buf], _train: bool) -> (Buf, Cache) {
        let (t, d) = (p.get(self.table.table), self.table.d);
        let y = self.index.iter().flat_map(|&i| &t[i * d..(i + 1) * d]).copied().collect();
        (Buf::new(y, d), Vec::new())
    }

    fn backward(&self, b: Back<'_>) {
        let d = self.table.d;
        let g = &mut b.grads[self.table.table.index()];
        if g.is_empty() {
            *g = vec![0.0; self.table.n * d];
        }
        for (&i, dy) in self.index.iter().zip(b.dy.chunks_exact(d.max(1))) {
            g[i * d..(i + 1) * d].iter_mut().zip(dy).for_each(|(a, x)| *a += x);
        }
    }

    fn has_weights(&self) -> bool {
        true
    }

    fn candle(&self, p: &CandleParams, _: &[&Tensor]) -> Result<Tensor> {
        let t = p.tensor(self.table.table);
        let index: Vec<u32> = self.index.iter().map(|&i| i as u32).collect();
        Ok(t.index_select(&Tensor::from_vec(index, self.index.len(), t.device())?, 0)?)
    }
}
