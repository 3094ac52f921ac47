//! The parameter registry: every weight of a network with its name, shape and initialisation,
//! declared once by the network's constructor, and the values as plain vectors.
//!
//! The names exist only for the file on disk (`model.safetensors`) and for candle's tensors in
//! the reference forward pass; code reaches a weight through the [`ParamId`] its layer holds.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};

use crate::{Error, Result};

/// A weight's index in its [`Params`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ParamId(pub(crate) usize);

impl ParamId {
    /// The weight's index in [`Params::values`] (and in gradients laid out alike).
    pub fn index(self) -> usize {
        self.0
    }
}

/// How a weight starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// U(+/- 1 / sqrt(fan_in)), drawn from the seeded generator.
    Uniform { fan_in: usize },
    /// Every value 0 (biases, the shift of a layer norm).
    Zeros,
    /// Every value 1 (the scale of a layer norm).
    Ones,
}

/// One weight's declaration.
#[derive(Clone, Debug)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<usize>,
    pub init: Init,
}

impl ParamSpec {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the weight holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The weights of one network.
#[derive(Clone, Debug, Default)]
pub struct Params {
    specs: Vec<ParamSpec>,
    values: Vec<Vec<f32>>,
}

/// One vector per weight of a [`Params`], indexed alike (gradients, moments, moving averages).
pub type Grads = Vec<Vec<f32>>;

impl Params {
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares a weight, at its initial value (uniform weights start at 0 until [`Self::init`]).
    /// Panics on a name declared twice: a network's constructor is wrong, not its input.
    pub fn add(&mut self, name: &str, shape: &[usize], init: Init) -> ParamId {
        assert!(self.specs.iter().all(|s| s.name != name), "weight {name} declared twice");
        let spec = ParamSpec { name: name.to_owned(), shape: shape.to_vec(), init };
        let fill = if init == Init::Ones { 1.0 } else { 0.0 };
        self.values.push(vec![fill; spec.len()]);
        self.specs.push(spec);
        ParamId(self.specs.len() - 1)
    }

    /// The declarations, in declaration order.
    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    /// Number of weights declared.
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Whether nothing is declared.
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// Number of values over every weight.
    pub fn count(&self) -> usize {
        self.values.iter().map(Vec::len).sum()
    }

    /// The values of a weight.
    pub fn get(&self, id: ParamId) -> &[f32] {
        &self.values[id.0]
    }

    /// The values of a weight, to change.
    pub fn get_mut(&mut self, id: ParamId) -> &mut [f32] {
        &mut self.values[id.0]
    }

    /// Every weight's values, in declaration order.
    pub fn values(&self) -> &[Vec<f32>] {
        &self.values
    }

    /// Every weight's values, to change (the optimiser's view).
    pub fn values_mut(&mut self) -> &mut [Vec<f32>] {
        &mut self.values
    }

    /// Replaces every value; `values` must be laid out as [`Self::values`].
    pub fn set_values(&mut self, values: &[Vec<f32>]) -> Result<()> {
        if values.len() != self.values.len() || values.iter().zip(&self.values).any(|(a, b)| a.len() != b.len()) {
            return Err(Error::Invalid("weights laid out unlike the network's".into()));
        }
        self.values.clone_from_slice(values);
        Ok(())
    }

    /// Zero vectors laid out as the weights.
    pub fn zeros_like(&self) -> Grads {
        self.values.iter().map(|v| vec![0.0; v.len()]).collect()
    }

    /// Draws every weight from the seeded generator (`seed`, `stream`): in name order, each
    /// uniform weight takes its values in turn; zeros and ones take no draws.
    pub fn init(&mut self, seed: u64, stream: u64) {
        let mut rng = crate::rng::Rng::derive(seed, stream);
        let mut order: Vec<usize> = (0..self.specs.len()).collect();
        order.sort_by(|&a, &b| self.specs[a].name.cmp(&self.specs[b].name));
        for i in order {
            let spec = &self.specs[i];
            self.values[i] = match spec.init {
                Init::Uniform { fan_in } => {
                    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
                    (0..spec.len()).map(|_| rng.uniform(-bound, bound) as f32).collect()
                }
                Init::Zeros => vec![0.0; spec.len()],
                Init::Ones => vec![1.0; spec.len()],
            };
        }
    }

    /// The weights as candle tensors, by name.
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>> {
        self.specs
            .iter()
            .zip(&self.values)
            .map(|(s, v)| Ok((s.name.clone(), Tensor::from_slice(v, s.shape.as_slice(), &Device::Cpu)?)))
            .collect()
    }

    /// Saves the weights as safetensors at `path`: written to a temporary file, synced, renamed
    /// into place and the folder synced; a failed sync is an error.
    pub fn save(&self, path: &Path) -> Result<()> {
        let tmp = crate::data::temp_sibling(path);
        let written = (|| {
            candle_core::safetensors::save(&self.tensors()?, &tmp).map_err(|e| Error::bad_file(&tmp, e.to_string()))?;
            std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| Error::io(&tmp, e))?;
            std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written?;
        crate::data::sync_dir(path.parent().unwrap_or_else(|| Path::new(".")))
    }

    /// Loads every declared weight from the safetensors file at `path`; a missing weight or one
    /// of another shape is an error naming the file and the weight, and changes nothing.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let tensors = candle_core::safetensors::load(path, &Device::Cpu)
            .map_err(|e| Error::bad_file(path, format!("not a safetensors file: {e}")))?;
        self.set_from(&tensors).map_err(|problem| Error::bad_file(path, problem))
    }

    /// Sets every declared weight from `tensors` (by name, any float type); on a missing weight
    /// or one of another shape, says which and changes nothing.
    pub fn set_from(&mut self, tensors: &HashMap<String, Tensor>) -> std::result::Result<(), String> {
        let mut values = Vec::with_capacity(self.specs.len());
        for spec in &self.specs {
            let t = tensors.get(&spec.name).ok_or_else(|| format!("no weight '{}'", spec.name))?;
            if t.dims() != spec.shape.as_slice() {
                return Err(format!(
                    "weight '{}' has shape {:?}, the network's is {:?}",
                    spec.name,
                    t.dims(),
                    spec.shape
                ));
            }
            let v = t
                .to_dtype(candle_core::DType::F32)
                .and_then(|t| t.flatten_all()?.to_vec1::<f32>())
                .map_err(|e| format!("weight '{}': {e}", spec.name))?;
            values.push(v);
        }
        self.values = values;
        Ok(())
    }
}
