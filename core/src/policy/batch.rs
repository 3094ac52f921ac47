//! Training batches of the policy: each sample's random draws (which sample, the hand
//! perturbation, the flow time, the chunk's noise, the conditioning noise).
//!
//! A row always takes the same number of random words, so a batch's words are drawn in one
//! serial pass and its rows are then built from them in parts on any number of threads: the
//! result is the same on any number of threads, and the same as drawing sample by sample.

use super::data::PolicyData;
use crate::rng::{Rng, below_of, normal_of, unit_of};

/// One training batch, row-major: `rows` samples of observation frames, noisy chunk x_t,
/// regression target, time t, conditioning z and sample weight.
pub(crate) struct Batch {
    pub rows: usize,
    pub obs: Vec<f32>,
    pub xt: Vec<f32>,
    pub target: Vec<f32>,
    pub t: Vec<f32>,
    pub z: Vec<f32>,
    pub w: Vec<f32>,
}

impl Batch {
    /// Rows `lo..hi` as a batch of their own.
    pub fn rows(&self, lo: usize, hi: usize) -> Self {
        let per = |v: &[f32]| {
            let width = v.len() / self.rows.max(1);
            v[lo * width..hi * width].to_vec()
        };
        Self {
            rows: hi - lo,
            obs: per(&self.obs),
            xt: per(&self.xt),
            target: per(&self.target),
            t: self.t[lo..hi].to_vec(),
            z: per(&self.z),
            w: self.w[lo..hi].to_vec(),
        }
    }
}

/// Where training samples come from and how they are perturbed.
pub(super) struct Sampler<'a> {
    pub data: &'a PolicyData,
    /// Standard deviation (m) of the hand perturbation (`PolicyTrainSettings::hand_noise_m`).
    pub hand_noise_m: f32,
    /// Half-width of the conditioning noise.
    pub cond_noise: f32,
    pub action_dim: usize,
}

/// A batch's random words, drawn by [`Sampler::draw`].
pub(super) struct Draw<'a> {
    sampler: &'a Sampler<'a>,
    words: Vec<u64>,
    per_row: usize,
}

impl Draw<'_> {
    /// Rows `lo..hi` of the batch.
    pub fn rows(&self, lo: usize, hi: usize) -> Batch {
        self.sampler.build(&self.words[lo * self.per_row..hi * self.per_row], hi - lo)
    }

    /// The sum of the batch's sample weights, in row order (what the rows' `w` add up to).
    pub fn weight_sum(&self) -> f32 {
        let data = self.sampler.data;
        self.words.chunks_exact(self.per_row.max(1)).map(|w| data.weights[below_of(w[0], data.n)]).sum()
    }
}

/// Random words read in order, turned into values as [`Rng`]'s methods would.
struct Words<'a>(std::slice::Iter<'a, u64>);

impl Words<'_> {
    fn word(&mut self) -> u64 {
        // `Sampler::draw` drew exactly `words_per_row` words for every row (a test checks that a
        // batch reads exactly the words it drew).
        self.0.next().copied().unwrap_or_default()
    }
    fn unit(&mut self) -> f64 {
        unit_of(self.word())
    }
    fn normal(&mut self) -> f64 {
        let w1 = self.word();
        normal_of(w1, self.word())
    }
}

impl Sampler<'_> {
    /// Random words one sample takes: its index, three normals for the hand perturbation (when
    /// on), its time, a normal per chunk value and a uniform per conditioning value.
    fn words_per_row(&self) -> usize {
        let hand = if self.hand_noise_m > 0.0 { 6 } else { 0 };
        2 + hand + 2 * self.data.chunk_width + self.data.cond_dim
    }

    /// The random words of the next batch of `rows` samples, every row's in row order. Its rows are built from them by [`Draw::rows`], in any pieces (each
    /// part on a thread of its own), with the same samples.
    pub fn draw(&self, rng: &mut Rng, rows: usize) -> Draw<'_> {
        let per_row = self.words_per_row();
        let words: Vec<u64> = (0..rows * per_row).map(|_| rng.next_u64()).collect();
        Draw { sampler: self, words, per_row }
    }

    /// `rows` samples from their words (`words_per_row` each, in order).
    fn build(&self, words: &[u64], rows: usize) -> Batch {
        let (data, s) = (self.data, self);
        let (ow, cw, kd) = (data.obs_width, data.chunk_width, data.cond_dim);
        let mut b = Batch {
            rows,
            obs: Vec::with_capacity(rows * ow),
            xt: Vec::with_capacity(rows * cw),
            target: Vec::with_capacity(rows * cw),
            t: Vec::with_capacity(rows),
            z: Vec::with_capacity(rows * kd),
            w: Vec::with_capacity(rows),
        };
        let mut words = Words(words.iter());
        for _ in 0..rows {
            let i = below_of(words.word(), data.n);
            let mut o = data.obs[i * ow..(i + 1) * ow].to_vec();
            let mut chunk = data.chunks[i * cw..(i + 1) * cw].to_vec();
            if s.hand_noise_m > 0.0 {
                let delta: [f32; 3] = std::array::from_fn(|_| s.hand_noise_m * words.normal() as f32);
                perturb_hand(&data.norm, &mut o[..data.frames_width], &mut chunk, self.action_dim, delta, data.held[i]);
            }
            b.obs.extend_from_slice(&o);
            let t = time_of(words.unit());
            b.t.push(t);
            for a in chunk {
                let e = words.normal() as f32;
                b.xt.push(t * e + (1.0 - t) * a);
                b.target.push(a);
            }
            for &c in &data.cond[i * kd..(i + 1) * kd] {
                b.z.push(c + s.cond_noise * (2.0 * words.unit() as f32 - 1.0));
            }
            b.w.push(data.weights[i]);
        }
        b
    }
}

/// t = 0.999 * Beta(1.5, 1) + 0.001; Beta(a, 1) is U^(1/a).
pub fn sample_time(rng: &mut Rng) -> f32 {
    time_of(rng.unit())
}

/// [`sample_time`] from the uniform draw `u`.
fn time_of(u: f64) -> f32 {
    (0.999 * u.powf(1.0 / 1.5) + 0.001) as f32
}

/// Moves the hand of one normalised sample by `delta` (m): the grip point of every frame by
/// +delta, and the chunk's targets (relative to the grip point) by -delta, so they still point
/// where the demo went. Objects lying free stay put (their positions relative to the grip point
/// move by -delta); the object held in the sample (`held`, an index into the task's objects)
/// moves with the hand (its world position and its anchor differences by +delta), so a carried
/// nut that is off course learns to be steered back onto the demo's path.
pub fn perturb_hand(
    norm: &super::data::Normalizer,
    obs: &mut [f32],
    chunk: &mut [f32],
    action_dim: usize,
    delta: [f32; 3],
    held: Option<u8>,
) {
    let Some(grip) = norm.grip_offset else { return };
    let dim = norm.obs_mean.len();
    let raw_dim = dim - 2 * norm.anchors.len();
    let held = held.map(usize::from);
    for frame in obs.chunks_exact_mut(dim) {
        for (d, dv) in delta.iter().enumerate() {
            let g = grip + d;
            frame[g] += dv / norm.obs_std[g];
            for (k, &r) in norm.relative_offsets.iter().enumerate() {
                if held != Some(k) {
                    frame[r + d] -= dv / norm.obs_std[r + d];
                }
            }
        }
        let Some(k) = held else { continue };
        let Some(&off) = norm.object_offsets.get(k) else { continue };
        for (d, dv) in delta.iter().enumerate() {
            frame[off + d] += dv / norm.obs_std[off + d];
        }
        for (i, a) in norm.anchors.iter().enumerate() {
            if a.offset == off {
                for (d, dv) in delta.iter().take(2).enumerate() {
                    let j = raw_dim + 2 * i + d;
                    frame[j] += dv / norm.obs_std[j];
                }
            }
        }
    }
    for (j, step) in chunk.chunks_exact_mut(action_dim.max(3)).enumerate() {
        for (d, dv) in delta.iter().enumerate() {
            step[d] -= dv / norm.act_std[j * action_dim + d];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Sampler;
    use super::{perturb_hand, sample_time};
    use crate::policy::train::PolicyTrainSettings;
    use crate::policy::{Anchor, Normalizer, PolicyData};
    use crate::rng::Rng;

    fn data(n: usize) -> PolicyData {
        let (frame, cw, kd) = (9, 12, 2);
        let mut rng = Rng::new(3);
        let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.normal() as f32).collect() };
        let norm = Normalizer {
            obs_mean: vec![0.0; frame],
            obs_std: vec![0.5; frame],
            act_mean: vec![0.0; cw],
            act_std: vec![2.0; cw],
            grip_offset: Some(0),
            relative_offsets: vec![3],
            anchors: vec![Anchor { offset: 3, xy: [0.1, 0.2] }],
            object_offsets: vec![3],
            obs_range: Vec::new(),
        };
        PolicyData {
            obs: draw(n * 2 * frame),
            chunks: draw(n * cw),
            cond: draw(n * kd),
            weights: (0..n).map(|i| 0.5 + i as f32 / n as f32).collect(),
            held: (0..n).map(|i| (i % 3 == 0).then_some(0)).collect(),
            norm,
            n,
            obs_width: 2 * frame,
            frames_width: 2 * frame,
            chunk_width: cw,
            cond_dim: kd,
        }
    }

    /// A batch drawn in two parts is the batch drawn whole, and both are the samples of drawing
    /// sample by sample from the generator (index, hand offset, time, chunk noise, conditioning
    /// noise), bit for bit.
    #[test]
    fn parts_and_whole_match_drawing_sample_by_sample() {
        let data = data(50);
        let s = PolicyTrainSettings::default();
        let sampler = Sampler { data: &data, hand_noise_m: s.hand_noise_m, cond_noise: s.cond_noise, action_dim: 4 };
        let rows = 37;
        let (mut r1, mut r2) = (Rng::new(9), Rng::new(9));
        let whole = [sampler.draw(&mut r1, rows).rows(0, rows)];
        let draw = sampler.draw(&mut r2, rows);
        let parts = [draw.rows(0, 18), draw.rows(18, rows)];
        assert_eq!((parts[0].rows, parts[1].rows), (18, 19));
        assert_eq!(draw.weight_sum().to_bits(), whole[0].w.iter().sum::<f32>().to_bits());
        let glue =
            |f: fn(&super::Batch) -> &Vec<f32>| -> Vec<f32> { parts.iter().flat_map(|p| f(p).clone()).collect() };
        let w = &whole[0];
        for (name, f) in [
            ("obs", (|b| &b.obs) as fn(&super::Batch) -> &Vec<f32>),
            ("xt", |b| &b.xt),
            ("target", |b| &b.target),
            ("t", |b| &b.t),
            ("z", |b| &b.z),
            ("w", |b| &b.w),
        ] {
            assert_eq!(f(w), &glue(f), "{name}");
        }
        let mut rng = Rng::new(9);
        let (ow, cw, kd) = (data.obs_width, data.chunk_width, data.cond_dim);
        let (mut obs, mut xt, mut target, mut z) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut t = Vec::new();
        for _ in 0..rows {
            let i = rng.below(data.n);
            let mut o = data.obs[i * ow..(i + 1) * ow].to_vec();
            let mut chunk = data.chunks[i * cw..(i + 1) * cw].to_vec();
            let delta: [f32; 3] = std::array::from_fn(|_| s.hand_noise_m * rng.normal() as f32);
            perturb_hand(&data.norm, &mut o, &mut chunk, 4, delta, data.held[i]);
            obs.extend(o);
            let ti = sample_time(&mut rng);
            t.push(ti);
            for a in chunk {
                let e = rng.normal() as f32;
                xt.push(ti * e + (1.0 - ti) * a);
                target.push(a);
            }
            z.extend(
                data.cond[i * kd..(i + 1) * kd].iter().map(|c| c + s.cond_noise * (2.0 * rng.unit() as f32 - 1.0)),
            );
        }
        assert_eq!((&w.obs, &w.xt, &w.target, &w.t, &w.z), (&obs, &xt, &target, &t, &z));
        assert_eq!(r1.next_u64(), rng.next_u64(), "the batch took exactly its words");
    }
}
