//! Running a network's forward pass on plain buffers, and, when training, its backward pass:
//! every layer applied is recorded with its inputs and cache, then replayed in reverse.

use super::{Back, Buf, Cache, Grads, Layer, Ops, Params};
use crate::Result;

/// A value on the tape.
#[derive(Clone, Copy, Debug)]
pub struct Var(usize);

struct Record {
    layer: Box<dyn Layer + Send + Sync>,
    xs: Vec<usize>,
    out: usize,
    cache: Cache,
}

/// The values of one forward pass over `params`; with `train`, the record for [`Tape::backward`].
pub struct Tape<'p> {
    params: &'p Params,
    train: bool,
    nodes: Vec<Buf>,
    /// Whether a gradient flows into the node (some weight lies upstream of it).
    needs: Vec<bool>,
    records: Vec<Record>,
}

impl<'p> Tape<'p> {
    pub fn new(params: &'p Params, train: bool) -> Self {
        Self { params, train, nodes: Vec::new(), needs: Vec::new(), records: Vec::new() }
    }

    /// Data (no gradient flows into it).
    pub fn input(&mut self, data: Vec<f32>, cols: usize) -> Var {
        self.nodes.push(Buf::new(data, cols));
        self.needs.push(false);
        Var(self.nodes.len() - 1)
    }

    /// A value's buffer.
    pub fn value(&self, v: Var) -> &Buf {
        &self.nodes[v.0]
    }

    /// A value a gradient is wanted for though it is no layer's output (the gradient test's inputs).
    pub fn leaf(&mut self, data: Vec<f32>, cols: usize) -> Var {
        let v = self.input(data, cols);
        self.needs[v.0] = true;
        v
    }

    /// The gradient of every weight from `dy`, the gradient of the loss with respect to `out`
    /// (laid out as its buffer). Needs a tape made with `train`.
    pub fn backward(&self, out: Var, dy: Vec<f32>) -> Grads {
        self.backward_to(out, dy).0
    }

    /// [`Self::backward`], and the gradient of every value on the tape (None where none flows).
    pub fn backward_to(&self, out: Var, dy: Vec<f32>) -> (Grads, Vec<Option<Vec<f32>>>) {
        debug_assert!(self.train, "backward on a tape made without train");
        let mut g: Vec<Option<Vec<f32>>> = vec![None; self.nodes.len()];
        g[out.0] = Some(dy);
        let mut grads: Grads = vec![Vec::new(); self.params.len()];
        for r in self.records.iter().rev() {
            let Some(dy) = g[r.out].take() else { continue };
            let xs: Vec<&Buf> = r.xs.iter().map(|&i| &self.nodes[i]).collect();
            let need: Vec<bool> = r.xs.iter().map(|&i| self.needs[i]).collect();
            // The inputs' gradients so far, lent to the layer (`apply` made sure no value is
            // an input twice) and put back.
            let mut dx: Vec<Option<Vec<f32>>> = r.xs.iter().map(|&i| g[i].take()).collect();
            let back = Back {
                params: self.params,
                xs: &xs,
                y: &self.nodes[r.out],
                cache: &r.cache,
                dy: &dy,
                need: &need,
                dx: &mut dx,
                grads: &mut grads,
            };
            r.layer.backward(back);
            for (&i, d) in r.xs.iter().zip(dx) {
                g[i] = d;
            }
        }
        for (gr, v) in grads.iter_mut().zip(self.params.values()) {
            if gr.is_empty() {
                *gr = vec![0.0; v.len()];
            }
        }
        (grads, g)
    }
}

impl Ops for Tape<'_> {
    type V = Var;

    fn apply<L: Layer + 'static>(&mut self, layer: L, xs: &[&Var]) -> Result<Var> {
        if xs.iter().enumerate().any(|(k, a)| xs[..k].iter().any(|b| a.0 == b.0)) {
            return Err(crate::Error::Internal("a layer's inputs must be distinct values"));
        }
        let bufs: Vec<&Buf> = xs.iter().map(|v| &self.nodes[v.0]).collect();
        let (y, cache) = layer.forward(self.params, &bufs, self.train);
        let needs = layer.has_weights() || xs.iter().any(|v| self.needs[v.0]);
        self.nodes.push(y);
        self.needs.push(needs);
        let out = self.nodes.len() - 1;
        if self.train && needs {
            self.records.push(Record { layer: Box::new(layer), xs: xs.iter().map(|v| v.0).collect(), out, cache });
        }
        Ok(Var(out))
    }
}
