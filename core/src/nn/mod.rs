//! The layer library of the learning code: every network is declared once, as a composition of
//! the layers here, and that one declaration gives its training step, its single-sample
//! inference and its candle forward pass.
//!
//! - [`Params`] owns every weight: name (for the file on disk only), shape, initialisation and
//!   values; layers hold [`ParamId`]s, never names.
//! - A [`Layer`] is one file: its forward pass on plain row-major buffers, its backward pass, and
//!   the same forward pass in candle (the reference the gradient test compares against).
//! - A network writes its forward pass once, generically over [`Ops`]: a [`Tape`] runs it on
//!   buffers (recording, for the backward pass, when training), [`CandleOps`] runs it on tensors.
//! - [`AdamW`] keeps the optimiser's moments and the weights' moving average; [`parallel`]
//!   splits a batch into parts that depend on the batch alone and adds their gradients in a
//!   fixed order, so a step gives the same bits on any number of threads.

mod add;
mod attention;
mod candle;
#[cfg(test)]
pub(crate) mod check;
mod columns;
mod concat;
mod dot;
mod embedding;
mod film_gelu;
mod gelu;
mod gelu_erf;
mod kernels;
mod layer_norm;
mod linear;
mod optim;
pub mod parallel;
mod params;
mod position;
mod relu;
mod reshape;
mod rows;
mod sincos;
mod stack;
mod tape;

pub use add::Add;
pub use attention::{Attention, AttnMask, Seqs};
pub use candle::{CandleOps, CandleParams};
pub use columns::Columns;
pub use concat::Concat;
pub use dot::Dot;
pub use embedding::{Embedding, Lookup};
pub use film_gelu::FilmGelu;
pub use gelu::Gelu;
pub use gelu_erf::GeluErf;
pub use layer_norm::LayerNorm;
pub use linear::Linear;
pub use optim::{AdamSettings, AdamW};
pub use params::{Grads, Init, ParamId, ParamSpec, Params};
pub use position::Position;
pub use relu::Relu;
pub use reshape::Reshape;
pub use rows::Rows;
pub use sincos::SinCos;
pub use stack::Stack;
pub use tape::{Tape, Var};

use crate::Result;

/// A row-major matrix of `cols` columns (its rows: `data.len() / cols`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Buf {
    pub data: Vec<f32>,
    pub cols: usize,
}

impl Buf {
    pub fn new(data: Vec<f32>, cols: usize) -> Self {
        Self { data, cols }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.data.len() / self.cols.max(1)
    }
}

/// What a layer's forward pass keeps for its backward pass.
pub type Cache = Vec<Vec<f32>>;

/// The gradients a layer's backward pass sees and produces.
pub struct Back<'a> {
    pub params: &'a Params,
    /// The layer's inputs, as in the forward pass.
    pub xs: &'a [&'a Buf],
    /// Its output.
    pub y: &'a Buf,
    pub cache: &'a Cache,
    /// The gradient of the output.
    pub dy: &'a [f32],
    /// Which inputs need a gradient (data inputs do not).
    pub need: &'a [bool],
    /// The gradient of each input so far (None: zero): a layer adds its share into those it
    /// [`Back::need`]s, with [`add_grad`] or in place through [`grad_zeros`].
    pub dx: &'a mut [Option<Vec<f32>>],
    /// The weights' gradients: a layer adds its own into them (an empty vector is zeros).
    pub grads: &'a mut Grads,
}

/// One layer: forward on buffers, backward, and forward in candle, with the same arithmetic.
pub trait Layer: Send + Sync {
    /// The output for inputs `xs`; with `train`, also what the backward pass needs.
    fn forward(&self, p: &Params, xs: &[&Buf], train: bool) -> (Buf, Cache);
    /// Adds the gradient of each input that [`Back::need`]s one into [`Back::dx`], and the
    /// layer's weight gradients into [`Back::grads`].
    fn backward(&self, b: Back<'_>);
    /// Whether the layer has weights of its own (a gradient flows into its output).
    fn has_weights(&self) -> bool {
        false
    }
    /// The forward pass in candle, on the weights' tensors.
    fn candle(&self, p: &CandleParams, xs: &[&candle_core::Tensor]) -> Result<candle_core::Tensor>;
}

/// How a network's forward pass is run: on buffers ([`Tape`]) or on candle tensors ([`CandleOps`]).
pub trait Ops {
    type V: Clone;
    /// `layer` applied to `xs`.
    fn apply<L: Layer + 'static>(&mut self, layer: L, xs: &[&Self::V]) -> Result<Self::V>;
}

/// Adds `new` into an input's gradient (a zero one takes it as it is).
pub fn add_grad(slot: &mut Option<Vec<f32>>, new: Vec<f32>) {
    match slot {
        Some(g) => crate::wide::add_into(g, &new),
        None => *slot = Some(new),
    }
}

/// An input's gradient of `len` values, zeros if none has been added yet, to add into in place.
pub fn grad_zeros(slot: &mut Option<Vec<f32>>, len: usize) -> &mut Vec<f32> {
    slot.get_or_insert_with(|| vec![0.0; len])
}

/// Adds `new` into the gradient slot `g` (an empty slot takes it as it is).
pub(crate) fn accumulate(g: &mut Vec<f32>, new: Vec<f32>) {
    if g.is_empty() {
        *g = new;
    } else {
        crate::wide::add_into(g, &new);
    }
}
