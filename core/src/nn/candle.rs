//! Running a network's forward pass on candle tensors: the reference the hand-written passes are
//! compared against (candle's autograd gives the gradients), and the layout PyTorch reads.

use candle_core::{Device, Tensor, Var};

use super::{Layer, Ops, ParamId, Params};
use crate::Result;

/// A network's weights as candle variables, indexed like its [`Params`].
pub struct CandleParams {
    vars: Vec<Var>,
}

impl CandleParams {
    /// Copies the weights into fresh variables.
    pub fn new(p: &Params) -> Result<Self> {
        let vars = p
            .specs()
            .iter()
            .zip(p.values())
            .map(|(s, v)| Ok(Var::from_tensor(&Tensor::from_slice(v, s.shape.as_slice(), &Device::Cpu)?)?))
            .collect::<Result<_>>()?;
        Ok(Self { vars })
    }

    /// A weight's tensor.
    pub fn tensor(&self, id: ParamId) -> &Tensor {
        self.vars[id.0].as_tensor()
    }

    /// Every variable, in declaration order.
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }
}

/// The forward pass on tensors.
pub struct CandleOps<'a> {
    pub params: &'a CandleParams,
}

impl Ops for CandleOps<'_> {
    type V = Tensor;

    fn apply<L: Layer + 'static>(&mut self, layer: L, xs: &[&Tensor]) -> Result<Tensor> {
        layer.candle(self.params, xs)
    }
}
