//! Simulated annotators: per-axis verdicts from simulator ground truth, with an Equal band, an
//! optional mistake rate, and freeform wording drawn from a synonym list per axis.

mod annotate;
mod sampler;

pub use annotate::{annotate, annotate_with};
pub use sampler::{PairSampler, UncertaintySampler, UniformSampler, pair_key as sampler_key};

use crate::data::{AxisLabel, EpisodeMeta, EventKind, Mark, Outcome, Peg, Side, TaskKind, Verdict};
use crate::rng::Rng;

/// Normalising horizon of the speed axis (the longest demo).
pub const SPEED_T_MAX: f64 = 600.0;

/// One ground-truth axis: its canonical name, how people phrase it, and its Equal band.
#[derive(Clone, Copy, Debug)]
pub struct OracleAxis {
    pub name: &'static str,
    /// Wordings the oracle types (the first is the canonical one). "quickness" is kept out on
    /// purpose: the reward tests use it as a phrasing never seen in training.
    pub phrasings: &'static [&'static str],
    /// Sentences the descriptive annotator (`OracleConfig::descriptive`) also types: what the
    /// axis is about, in the direction it prefers, none of them among `descriptions`.
    pub wordings: &'static [&'static str],
    /// |value(A) - value(B)| at or below this is Equal.
    pub equal_band: f64,
    /// Sentences that say what the axis is about (in the direction it prefers) without being a
    /// synonym of its name; the oracle never types them. `fpl reward paraphrases` scores a
    /// text-mode model's held-out pairs with them, to see whether the conditioning carries
    /// meaning rather than words.
    pub descriptions: &'static [&'static str],
}

const SQUARE_AXES: &[OracleAxis] = &[
    OracleAxis {
        name: "speed",
        phrasings: &["speed", "fast", "how quickly it finishes", "faster completion"],
        wordings: &[
            "the robot finishes sooner",
            "which rollout completes the task in less time",
            "less time spent on the task",
            "the quicker of the two",
            "the arm wastes no time",
            "it is done earlier",
            "which one takes fewer steps to finish",
            "which robot is done first",
        ],
        equal_band: 0.015,
        descriptions: &[
            "how little time the robot needs to finish the task",
            "the arm gets the job done without dawdling",
            "which rollout is over sooner",
            "the nut reaches a peg after fewer steps",
            "the robot works briskly and finishes early",
        ],
    },
    OracleAxis {
        name: "right peg",
        phrasings: &["right peg", "nut on the right peg", "on the right peg"],
        wordings: &[
            "the nut goes on the peg at the right",
            "which rollout places the nut on the right-hand peg",
            "the right post gets the nut",
            "the nut finishes on the right side peg",
            "the robot picks the right peg over the left",
            "it puts the square nut on the right pole",
            "the nut is fitted onto the right peg",
        ],
        equal_band: 0.5,
        descriptions: &[
            "the nut ends up on the post on the right-hand side",
            "the robot slides the square nut over the rightmost post",
            "it chooses the right post and not the left one",
            "which rollout fits the nut onto the peg to the right",
            "the nut is threaded onto the pole at the right",
        ],
    },
];

const REARRANGE_AXES: &[OracleAxis] = &[
    OracleAxis {
        name: "order",
        phrasings: &["order", "correct order", "order of the objects"],
        wordings: &[
            "the bread goes into its bin before the can does",
            "which rollout puts the objects away in the right sequence",
            "bread first, then the can",
            "the robot starts with the bread and finishes with the can",
            "the objects are placed in the order asked for",
            "the can is not moved before the bread is put away",
            "which one respects the sequence bread then can",
        ],
        equal_band: 0.5,
        descriptions: &[
            "the bread is put away before the can",
            "the loaf goes first and the tin second",
            "the robot handles the objects in the requested sequence",
            "which rollout follows the intended sequence of objects",
            "it puts the bread in its place and only then the can",
        ],
    },
    OracleAxis {
        name: "bread placed",
        phrasings: &["bread placed", "bread placed in its bin", "placed the bread"],
        wordings: &[
            "the bread ends in the right compartment",
            "which rollout gets the loaf into its bin",
            "the bread is put away where it should be",
            "the loaf lands in the bread compartment",
            "the robot places the bread successfully",
            "by the end the bread is in its bin",
            "the bread reaches its target compartment",
        ],
        equal_band: 0.5,
        descriptions: &[
            "the loaf ends up inside the bin meant for it",
            "the bread finishes in its own compartment",
            "it puts the bread where the bread belongs",
            "which rollout leaves the bread in the correct container",
            "at the end the bread sits in its compartment",
        ],
    },
    OracleAxis {
        name: "can placed",
        phrasings: &["can placed", "can placed in its bin", "placed the can"],
        wordings: &[
            "the can ends in the right compartment",
            "which rollout gets the tin into its bin",
            "the can is put away where it should be",
            "the tin lands in the can compartment",
            "the robot places the can successfully",
            "by the end the can is in its bin",
            "the can reaches its target compartment",
        ],
        equal_band: 0.5,
        descriptions: &[
            "the tin ends up inside the bin meant for it",
            "the can finishes in its own compartment",
            "it puts the can where the can belongs",
            "which rollout leaves the can in the correct container",
            "at the end the tin sits in its compartment",
        ],
    },
    OracleAxis {
        name: "bread dropped",
        phrasings: &["bread dropped", "dropped the bread", "bread drop"],
        wordings: &[
            "the bread is placed softly rather than dropped",
            "which rollout lets go of the loaf close to the bottom",
            "the robot puts the bread down without letting it fall",
            "a gentle release of the bread",
            "the loaf is not thrown into its bin",
            "the gripper opens low when it releases the bread",
            "which one sets the bread down more carefully",
        ],
        equal_band: 0.5,
        descriptions: &[
            "the bread is set down gently instead of being let fall",
            "the robot lowers the loaf carefully into its bin",
            "the bread is released close to the bottom, not from high up",
            "which rollout puts the bread down softly",
            "the loaf is not dropped from a height",
        ],
    },
    OracleAxis {
        name: "can dropped",
        phrasings: &["can dropped", "dropped the can", "can drop"],
        wordings: &[
            "the can is placed softly rather than dropped",
            "which rollout lets go of the tin close to the bottom",
            "the robot puts the can down without letting it fall",
            "a gentle release of the can",
            "the tin is not thrown into its bin",
            "the gripper opens low when it releases the can",
            "which one sets the can down more carefully",
        ],
        equal_band: 0.5,
        descriptions: &[
            "the can is set down gently instead of being let fall",
            "the robot lowers the tin carefully into its bin",
            "the can is released close to the bottom, not from high up",
            "which rollout puts the can down softly",
            "the tin is not dropped from a height",
        ],
    },
];

/// The single-preference axis.
pub const OVERALL: OracleAxis = OracleAxis {
    name: "overall quality",
    phrasings: &["overall quality", "overall", "which is better overall"],
    wordings: &[],
    equal_band: 0.01,
    descriptions: &[
        "which rollout does the whole task better",
        "the robot performs the job well from start to finish",
        "the better attempt all things considered",
        "which robot would you rather have doing this",
        "the more successful rollout of the two",
    ],
};

/// The ground-truth axes of a task (none for an imported dataset: no simulator knows them).
pub fn task_axes(task: TaskKind) -> &'static [OracleAxis] {
    match task.data_task() {
        TaskKind::ObjectRearrangement => REARRANGE_AXES,
        TaskKind::Dataset => &[],
        TaskKind::BimodalSquare | TaskKind::BimodalSquareInverted => SQUARE_AXES,
    }
}

/// The oracle's axis (of `task`, or the overall one) that types `text` (normalised), as a
/// phrasing or as one of its descriptive wordings.
fn owner_of(task: TaskKind, text: &str) -> Option<&'static OracleAxis> {
    let own = |o: &&OracleAxis| o.phrasings.iter().chain(o.wordings).any(|p| crate::axes::normalize(p) == text);
    task_axes(task).iter().chain([&OVERALL]).find(own)
}

/// The oracle's descriptions of each policy axis (empty for an axis none of whose wordings the
/// oracle types), in the policy axes' order.
pub fn descriptions(task: TaskKind, axes: &crate::axes::PolicyAxes) -> Vec<Vec<String>> {
    let known = |t: &str| owner_of(task, t);
    axes.axes
        .iter()
        .map(|g| {
            let found = known(&crate::axes::normalize(&g.name)).or_else(|| g.phrasings.iter().find_map(|p| known(p)));
            found.map_or_else(Vec::new, |o| o.descriptions.iter().map(|d| (*d).to_owned()).collect())
        })
        .collect()
}

/// The policy axes as the simulated annotator groups its own wordings (as a person confirms
/// groups in the Axes panel): one group per task axis (or the overall axis) that `vocab` uses, in
/// the task's order, named by its canonical phrasing; a phrasing the oracle never types stays
/// alone.
pub fn confirmed_axes(task: TaskKind, vocab: &[(String, usize)]) -> crate::axes::PolicyAxes {
    use crate::axes::Group;
    let mut axes: Vec<Group> = Vec::new();
    let mut strangers = Vec::new();
    let known: Vec<&OracleAxis> = task_axes(task).iter().chain([&OVERALL]).collect();
    for (text, _) in vocab {
        match owner_of(task, text) {
            Some(o) => match axes.iter_mut().find(|g| g.name == o.name) {
                Some(g) => g.phrasings.push(text.clone()),
                None => axes.push(Group { name: o.name.to_owned(), phrasings: vec![text.clone()] }),
            },
            None => strangers.push(Group { name: text.clone(), phrasings: vec![text.clone()] }),
        }
    }
    let rank = |g: &Group| known.iter().position(|o| o.name == g.name).unwrap_or(usize::MAX);
    axes.sort_by_key(rank);
    axes.extend(strangers);
    for g in &mut axes {
        g.phrasings.sort();
    }
    crate::axes::PolicyAxes { axes }
}

/// Ground-truth value of each of the task's axes for an episode (higher is better), in
/// [`task_axes`] order.
pub fn axis_values(meta: &EpisodeMeta) -> Vec<f64> {
    match meta.outcome {
        Outcome::Square { peg } => {
            // Speed counts the first time the nut is on either peg (the settled-nut-aware test).
            let on_peg = meta.events.iter().find(|e| e.kind == EventKind::OnPeg).map(|e| e.step);
            let speed = on_peg.map_or(0.0, |s| 1.0 - 0.9 * s as f64 / SPEED_T_MAX);
            let peg = match peg {
                Peg::Right => 1.0,
                Peg::Left => -1.0,
                Peg::None => 0.0,
            };
            vec![speed, peg]
        }
        Outcome::Rearrangement(o) => vec![
            f64::from(o.order),
            f64::from(u8::from(o.bread_placed)),
            f64::from(u8::from(o.can_placed)),
            f64::from(o.bread_drop),
            f64::from(o.can_drop),
        ],
        // No oracle knows an imported episode ([`task_axes`] of a dataset is empty).
        Outcome::Unknown => Vec::new(),
    }
}

/// The single "overall quality" value: the mean of the task's axis values (as the reference).
pub fn overall_value(meta: &EpisodeMeta) -> f64 {
    let v = axis_values(meta);
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Settings of a simulated annotator.
#[derive(Clone, Debug)]
pub struct OracleConfig {
    /// One "overall quality" verdict instead of one per axis.
    pub single: bool,
    /// Probability that a non-Equal verdict is flipped.
    pub mistake_rate: f64,
    pub seed: u64,
    /// Share of the labels on an axis with an event (not speed) that carry marks: the step of
    /// the axis's event in each episode of the pair that has it, off by N(0, [`MARK_NOISE_STEPS`]^2)
    /// steps. 0: no marks, and the labels are those of an oracle without this field.
    pub marks: f64,
    /// Also types each axis's descriptive sentences ([`OracleAxis::wordings`]): ten or eleven
    /// wordings per axis instead of three or four. MiniLM's grouping cannot put such sentences
    /// with their axis, so this annotator confirms its own groups ([`confirmed_axes`]).
    pub descriptive: bool,
}

/// Standard deviation of the simulated annotator's marks around the true event step.
pub const MARK_NOISE_STEPS: f64 = 3.0;

/// A simulated annotator.
pub struct Oracle {
    task: TaskKind,
    config: OracleConfig,
    rng: Rng,
    /// Draws for the marks only, so that the verdicts and phrasings do not depend on them.
    mark_rng: Rng,
}

impl Oracle {
    /// An oracle for `task`.
    pub fn new(task: TaskKind, config: OracleConfig) -> Self {
        let rng = Rng::derive(config.seed, 0x0AC1_E000);
        let mark_rng = Rng::derive(config.seed, 0x0AC1_E3A4);
        Self { task, config, rng, mark_rng }
    }

    /// The annotator id written into the store.
    pub fn annotator_id(&self) -> String {
        let kind = if self.config.single { "oracle-single" } else { "oracle" };
        format!("{kind}-s{}", self.config.seed)
    }

    fn verdict(&mut self, va: f64, vb: f64, band: f64) -> Verdict {
        let v = if (va - vb).abs() <= band {
            Verdict::Equal
        } else if va > vb {
            Verdict::A
        } else {
            Verdict::B
        };
        if v != Verdict::Equal && self.config.mistake_rate > 0.0 && self.rng.chance(self.config.mistake_rate) {
            v.flipped()
        } else {
            v
        }
    }

    fn phrase(&mut self, axis: &OracleAxis) -> String {
        let extra = if self.config.descriptive { axis.wordings.len() } else { 0 };
        let i = self.rng.below(axis.phrasings.len() + extra);
        axis.phrasings.get(i).unwrap_or_else(|| &axis.wordings[i - axis.phrasings.len()]).to_string()
    }

    /// With probability `marks` (and an axis with an event): a mark at the event of each episode
    /// that has it, off by the annotator's noise and kept within the episode.
    fn marks(&mut self, axis: &OracleAxis, a: &EpisodeMeta, b: &EpisodeMeta) -> Vec<Mark> {
        let events = [(Side::A, a), (Side::B, b)].map(|(side, m)| {
            let e = crate::axes::matching_event(axis.name, m).filter(|e| e.kind != "success");
            (side, m.len, e.map(|e| e.step))
        });
        if self.config.marks <= 0.0 || events.iter().all(|e| e.2.is_none()) || !self.mark_rng.chance(self.config.marks)
        {
            return Vec::new();
        }
        let mut out = Vec::new();
        for (side, len, step) in events {
            if let Some(s) = step {
                let off = (MARK_NOISE_STEPS * self.mark_rng.normal()).round() as i64;
                let step = (s as i64 + off).clamp(0, len as i64) as usize;
                out.push(Mark { side, step, end: None });
            }
        }
        out
    }

    /// Labels a pair: one label per axis (or one overall label), worded freely.
    pub fn label(&mut self, a: &EpisodeMeta, b: &EpisodeMeta) -> Vec<AxisLabel> {
        let started = now_secs();
        if self.config.single {
            let v = self.verdict(overall_value(a), overall_value(b), OVERALL.equal_band);
            let axis = self.phrase(&OVERALL);
            return vec![AxisLabel { axis, verdict: v, seconds: (now_secs() - started) as f32, marks: Vec::new() }];
        }
        let (va, vb) = (axis_values(a), axis_values(b));
        let mut out = Vec::new();
        for (i, axis) in task_axes(self.task).iter().enumerate() {
            let verdict = self.verdict(va[i], vb[i], axis.equal_band);
            let text = self.phrase(axis);
            let marks = self.marks(axis, a, b);
            out.push(AxisLabel { axis: text, verdict, seconds: (now_secs() - started) as f32, marks });
        }
        out
    }
}

fn now_secs() -> f64 {
    crate::data::now_unix_ms() as f64 / 1000.0
}
