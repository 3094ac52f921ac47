//! A flow-matching policy: network, weights (the EMA copy), normalisation and the sampler that
//! turns observations and a conditioning target into an action chunk (10 Euler steps from noise).

use std::sync::atomic::{AtomicUsize, Ordering};

use std::sync::{Arc, RwLock};

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use super::data::Normalizer;
use super::net::{FlowInputs, FlowNetConfig, PolicyNet};
use crate::data::TaskKind;
use crate::nn::{CandleOps, CandleParams, Params, Tape};
use crate::rng::Rng;
use crate::{Error, Result};

/// Euler steps from t = 1 (noise) to t = 0 (action) at inference.
pub const EULER_STEPS: usize = 10;

/// Everything needed to rebuild and run a policy (saved as `config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyConfig {
    pub net: FlowNetConfig,
    pub norm: Normalizer,
    /// Actions executed per chunk before the policy is asked again.
    pub n_exec: usize,
    /// The task the policy was trained on (its data task).
    pub task: TaskKind,
    /// The method that produced it (saved by its name: "fpl", "bc", ...).
    pub method: super::Method,
    /// Names of the conditioning axes, in order (empty: unconditioned).
    pub axes: Vec<String>,
    /// The reward model the conditioning came from, if any.
    #[serde(default)]
    pub reward_model: Option<String>,
    /// Sampling temperature: the scale of the starting noise of each chunk's Euler integration
    /// (1: the learned distribution; above 1 reaches further into its tails). Policies saved
    /// before this field read as 1.
    #[serde(default = "one")]
    pub temperature: f32,
    /// Guidance weight w: at each Euler step the sampler follows out(z0) + w (out(z) - out(z0))
    /// in the hand's position values ([`Normalizer::guided_values`]), out(z) the network's output
    /// under the target z and z0 the conditioning's mean (zero: every method's conditioning is
    /// standardised). 1: the target alone; above 1 pushes further along what the target changes,
    /// with the network's inputs inside its data. Ignored by an unconditioned policy; policies
    /// saved before this field read as 1.
    #[serde(default = "one")]
    pub guidance: f32,
}

fn one() -> f32 {
    1.0
}

/// The guidance weights a policy accepts.
pub const GUIDANCE: std::ops::RangeInclusive<f32> = 0.0..=8.0;

/// How a chunk is sampled: the starting noise's scale and the guidance weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampling {
    pub temperature: f32,
    pub guidance: f32,
}

impl Sampling {
    /// Refuses a temperature outside [`TEMPERATURES`] or a guidance outside [`GUIDANCE`].
    pub fn check(self) -> Result<Self> {
        check_temperature(self.temperature)?;
        check_guidance(self.guidance)?;
        Ok(self)
    }
}

/// Refuses a guidance weight outside [`GUIDANCE`] ("guidance W is outside ...").
pub fn check_guidance(w: f32) -> Result<()> {
    if GUIDANCE.contains(&w) {
        return Ok(());
    }
    Err(Error::Invalid(format!("guidance {w} is outside {}..={}", GUIDANCE.start(), GUIDANCE.end())))
}

/// The sampling temperatures a policy accepts.
pub const TEMPERATURES: std::ops::RangeInclusive<f32> = 0.01..=4.0;

/// Refuses a sampling temperature outside [`TEMPERATURES`] ("temperature T is outside ...").
pub fn check_temperature(t: f32) -> Result<()> {
    if TEMPERATURES.contains(&t) {
        return Ok(());
    }
    Err(Error::Invalid(format!("temperature {t} is outside {}..={}", TEMPERATURES.start(), TEMPERATURES.end())))
}

impl PolicyConfig {
    /// The sizes against each other and against caps far above any trained policy, so that a
    /// damaged `config.json` is an error, not a panic or a request for terabytes.
    pub fn check(&self) -> Result<()> {
        let (n, m) = (&self.net, &self.norm);
        let bad = |p: String| Err(Error::model("policy configuration", p));
        let cap = crate::data::MAX_DIM;
        for (name, v, lo, hi) in [
            ("obs_dim", n.obs_dim, 1, cap),
            ("n_obs", n.n_obs, 1, super::MAX_FRAMES),
            ("action_dim", n.action_dim, 4, cap),
            ("horizon", n.horizon, 1, 256),
            ("cond_dim", n.cond_dim, 0, 4096),
            ("width", n.width, 1, 8192),
            ("ctx_width", n.ctx_width, 1, 8192),
            ("n_blocks", n.n_blocks, 0, 64),
            ("time_dim", n.time_dim, 2, 1024),
            ("extra_obs", n.extra_obs, 0, cap),
            ("n_exec", self.n_exec, 1, n.horizon),
        ] {
            if !(lo..=hi).contains(&v) {
                return bad(format!("{name} {v} is outside {lo}..={hi}"));
            }
        }
        if let super::Arch::Transformer(t) = &n.arch
            && (t.heads == 0
                || t.d_model == 0
                || !t.d_model.is_multiple_of(2 * t.heads)
                || t.layers == 0
                || t.d_model > 4096
                || t.layers > 64)
        {
            return bad(format!(
                "transformer width {} must be a positive multiple of twice its {} heads (at most 4096), with 1 to 64 layers",
                t.d_model, t.heads
            ));
        }
        if let Err(e) = check_temperature(self.temperature).and(check_guidance(self.guidance)) {
            return bad(e.to_string());
        }
        if n.cond_dim != self.axes.len() {
            return bad(format!("{} axes named for a conditioning of {} values", self.axes.len(), n.cond_dim));
        }
        let frame = n.obs_dim + n.extra_obs;
        if m.obs_mean.len() != frame || m.obs_std.len() != frame {
            return bad(format!(
                "obs_mean ({}) and obs_std ({}) must have obs_dim + extra_obs = {frame} values",
                m.obs_mean.len(),
                m.obs_std.len()
            ));
        }
        if m.act_mean.len() != n.chunk_dim() || m.act_std.len() != n.chunk_dim() {
            return bad(format!(
                "act_mean ({}) and act_std ({}) must have horizon x action_dim = {} values",
                m.act_mean.len(),
                m.act_std.len(),
                n.chunk_dim()
            ));
        }
        if !m.obs_range.is_empty() && m.obs_range.len() != frame {
            return bad(format!("obs_range has {} values for frames of {frame}", m.obs_range.len()));
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        let positive = |v: &[f32]| v.iter().all(|s| s.is_finite() && *s > 0.0);
        if !(finite(&m.obs_mean) && finite(&m.act_mean) && positive(&m.obs_std) && positive(&m.act_std)) {
            return bad("the normaliser's means must be finite and its standard deviations finite and positive".into());
        }
        let reads_past = |off: usize, len: usize| off.checked_add(len).is_none_or(|end| end > n.obs_dim);
        if let Some(g) = m.grip_offset
            && reads_past(g, 3)
        {
            return bad(format!("grip_offset {g} reads past the {}-value observation", n.obs_dim));
        }
        if let Some(a) = m.anchors.iter().find(|a| reads_past(a.offset, 2)) {
            return bad(format!("an anchor at offset {} reads past the observation", a.offset));
        }
        if n.extra_obs != 2 * m.anchors.len() {
            return bad(format!("extra_obs {} for {} anchors (two values each)", n.extra_obs, m.anchors.len()));
        }
        if let Some(o) = m.relative_offsets.iter().chain(&m.object_offsets).find(|&&o| reads_past(o, 3)) {
            return bad(format!("an object offset {o} reads past the observation"));
        }
        Ok(())
    }
}

/// Network plus weights.
pub struct FlowPolicy {
    pub config: PolicyConfig,
    net: PolicyNet,
    /// The weights (the EMA copy once trained); replaced whole by training and checkpoints.
    weights: RwLock<Arc<Params>>,
    /// Chunks sampled, and of them those with a value at [`CHUNK_CLIP`] (see [`Self::chunk_counts`]).
    sampled: AtomicUsize,
    saturated: AtomicUsize,
}

/// Bound on normalised chunk values while sampling (the data's reach about 10): a network
/// extrapolating off its data cannot send the hand to absurd targets.
const CHUNK_CLIP: f32 = 15.0;

impl FlowPolicy {
    /// A freshly initialised policy.
    pub fn new(config: PolicyConfig, seed: u64) -> Result<Self> {
        config.check()?;
        let mut params = Params::new();
        let net = PolicyNet::new(&config.net, &mut params);
        params.init(seed, 0xF10F_0000);
        Ok(Self {
            config,
            net,
            weights: RwLock::new(Arc::new(params)),
            sampled: AtomicUsize::new(0),
            saturated: AtomicUsize::new(0),
        })
    }

    /// Rebuilds a policy and loads weights saved with [`Self::save_weights`].
    pub fn load(config: PolicyConfig, weights: &std::path::Path) -> Result<Self> {
        let p = Self::new(config, 0)?;
        let mut params = (*p.params()).clone();
        params.load(weights)?;
        p.set_params(params);
        Ok(p)
    }

    /// The network's layers.
    pub fn net(&self) -> &PolicyNet {
        &self.net
    }

    /// The current weights.
    pub fn params(&self) -> Arc<Params> {
        // A poisoned lock only means a writer panicked after the swap; the value is whole.
        self.weights.read().map_or_else(|e| e.into_inner().clone(), |w| w.clone())
    }

    /// Replaces the weights.
    pub fn set_params(&self, params: Params) {
        let mut slot = self.weights.write().unwrap_or_else(std::sync::PoisonError::into_inner);
        *slot = Arc::new(params);
    }

    /// Saves the weights as safetensors (names as the network declares them).
    pub fn save_weights(&self, path: &std::path::Path) -> Result<()> {
        self.params().save(path)
    }

    /// Number of weight values.
    pub fn param_count(&self) -> usize {
        self.params().count()
    }

    /// The network's raw output for one sample (x: chunk, obs: network input, z: conditioning),
    /// on plain buffers.
    pub fn output_fast(&self, x: &[f32], t: f32, obs: &[f32], z: &[f32]) -> Result<Vec<f32>> {
        self.outputs_fast(x, t, obs, &[z])
    }

    /// [`Self::output_fast`] for the same x, t and obs under each conditioning of `zs`, in one
    /// pass of `zs.len()` rows; the outputs follow one another.
    pub fn outputs_fast(&self, x: &[f32], t: f32, obs: &[f32], zs: &[&[f32]]) -> Result<Vec<f32>> {
        let params = self.params();
        let mut tape = Tape::new(&params, false);
        let cfg = &self.config.net;
        let rows = zs.len();
        let inputs = FlowInputs {
            rows,
            x: tape.input(x.repeat(rows), cfg.chunk_dim()),
            t: tape.input(vec![t; rows], 1),
            obs: tape.input(obs.repeat(rows), obs.len()),
            z: (cfg.cond_dim > 0).then(|| tape.input(zs.concat(), cfg.cond_dim)),
        };
        let out = self.net.forward(&mut tape, &inputs)?;
        Ok(tape.value(out).data.clone())
    }

    /// Chunks sampled since the policy was built or loaded, and how many of them reached the
    /// sampling bound [`CHUNK_CLIP`] in some value. A saturated chunk means the network is far
    /// off its training data at that input (every value it was trained on lies within about 10),
    /// so its actions there are extrapolation, not imitation. Counted over every thread.
    pub fn chunk_counts(&self) -> (usize, usize) {
        (self.sampled.load(Ordering::Relaxed), self.saturated.load(Ordering::Relaxed))
    }

    /// The network's raw output (the clean action chunk) in candle,
    /// for x (B, chunk), t (B, 1), obs (B, obs_width), z (B, cond_dim or 0).
    pub fn output(&self, x: &Tensor, t: &Tensor, obs: &Tensor, z: Option<&Tensor>) -> Result<Tensor> {
        let vars = CandleParams::new(&self.params())?;
        let inputs = FlowInputs {
            rows: x.dim(0)?,
            x: x.clone(),
            t: t.clone(),
            obs: obs.clone(),
            z: z.filter(|_| self.config.net.cond_dim > 0).cloned(),
        };
        self.net.forward(&mut CandleOps { params: &vars }, &inputs)
    }

    /// Samples one action chunk for the latest `config.net.frames_needed()` observation frames
    /// (oldest first; fewer at an episode's start are padded with the first) and the
    /// conditioning `z` (ignored by an unconditioned policy); `step` is the clock input's value
    /// (the episode's control step, or the grip timer for a policy with `net.grip_timer`);
    /// `rng` draws the starting noise.
    pub fn sample_chunk(&self, frames: &[&[f32]], step: usize, z: &[f32], rng: &mut Rng) -> Result<Vec<[f32; 4]>> {
        self.sample_chunk_with(frames, step, z, self.sampling(), rng)
    }

    /// The policy's saved sampling settings.
    pub fn sampling(&self) -> Sampling {
        Sampling { temperature: self.config.temperature, guidance: self.config.guidance }
    }

    /// [`Self::sample_chunk`] with other sampling settings (the Steer view's live controls).
    pub fn sample_chunk_with(
        &self,
        frames: &[&[f32]],
        step: usize,
        z: &[f32],
        sampling: Sampling,
        rng: &mut Rng,
    ) -> Result<Vec<[f32; 4]>> {
        let (x, latest) = self.sample_normalised(frames, step, z, sampling, rng)?;
        Ok(self.config.norm.chunk_to_actions(&x, latest, self.config.net.action_dim))
    }

    /// [`Self::sample_chunk`] with every action value (an imported dataset's actions are as wide
    /// as its recording's).
    pub fn sample_actions(&self, frames: &[&[f32]], step: usize, z: &[f32], rng: &mut Rng) -> Result<Vec<Vec<f32>>> {
        let (x, latest) = self.sample_normalised(frames, step, z, self.sampling(), rng)?;
        Ok(self.config.norm.chunk_to_rows(&x, latest, self.config.net.action_dim))
    }

    /// The sampled normalised chunk and the latest frame.
    fn sample_normalised<'f>(
        &self,
        frames: &[&'f [f32]],
        step: usize,
        z: &[f32],
        sampling: Sampling,
        rng: &mut Rng,
    ) -> Result<(Vec<f32>, &'f [f32])> {
        let cfg = &self.config.net;
        let needed = cfg.frames_needed();
        if frames.len() != needed || frames.iter().any(|f| f.len() != cfg.obs_dim) {
            return Err(Error::model(
                "the policy",
                format!(
                    "it reads {} frames of {}-D observations, got {} of {}",
                    needed,
                    cfg.obs_dim,
                    frames.len(),
                    frames.first().map_or(0, |f| f.len())
                ),
            ));
        }
        if cfg.cond_dim > 0 && z.len() != cfg.cond_dim {
            return Err(Error::model(
                "the policy",
                format!("it takes {} conditioning values, got {}", cfg.cond_dim, z.len()),
            ));
        }
        let obs = self.config.norm.obs_input(&frames[frames.len() - cfg.n_obs..], cfg.clock.then_some(step));
        let (temperature, w) = (sampling.temperature, sampling.guidance);
        let guide = w.to_bits() != 1f32.to_bits() && cfg.cond_dim > 0;
        // Guided, each pass runs the target's row and then the mean's.
        let mean = vec![0.0; cfg.cond_dim];
        let zs: &[&[f32]] = if guide { &[z, &mean] } else { &[z] };
        let guided = self.config.norm.guided_values(cfg.action_dim);
        let mut x: Vec<f32> = (0..cfg.chunk_dim()).map(|_| temperature * rng.normal() as f32).collect();
        let dt = 1.0 / EULER_STEPS as f32;
        for k in 0..EULER_STEPS {
            let t = 1.0 - k as f32 * dt;
            let mut out = self.outputs_fast(&x, t, &obs, zs)?;
            if guide {
                let base = out.split_off(cfg.chunk_dim());
                for (i, (o, b)) in out.iter_mut().zip(base).enumerate() {
                    if guided(i) {
                        *o = b + w * (*o - b);
                    }
                }
            }
            for (xi, oi) in x.iter_mut().zip(out) {
                let v = (*xi - oi.clamp(-CHUNK_CLIP, CHUNK_CLIP)) / t;
                *xi = (*xi - dt * v).clamp(-CHUNK_CLIP, CHUNK_CLIP);
            }
        }
        self.sampled.fetch_add(1, Ordering::Relaxed);
        if x.iter().any(|v| v.abs() >= CHUNK_CLIP) {
            self.saturated.fetch_add(1, Ordering::Relaxed);
        }
        Ok((x, frames[frames.len() - 1]))
    }
}
