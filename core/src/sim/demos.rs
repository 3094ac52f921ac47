//! Generating the offline demo datasets with the scripted experts (two worker threads).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::expert::{DemoMix, Expert, Handling, RearrangeExpert, RearrangePlan, SquareExpert, SquarePlan};
use super::{make_task, run_episode};
use crate::data::{Episode, Outcome, Peg, Source, TaskKind};
use crate::rng::Rng;
use crate::{Error, Result};

/// Longest demo (control steps) per task.
fn max_demo_steps(kind: TaskKind) -> usize {
    match kind {
        TaskKind::ObjectRearrangement => 900,
        _ => 600,
    }
}

/// The seed of demo `index` in a dataset generated with `seed`.
pub fn demo_seed(seed: u64, index: usize) -> u64 {
    Rng::derive(seed, 0xDE30_0000 + index as u64).next_u64()
}

/// Runs the expert for one demo of `kind` with episode seed `ep_seed`.
pub fn one_demo(task: &mut dyn super::Task, ep_seed: u64, id: String) -> Episode {
    one_demo_mix(task, ep_seed, id, DemoMix::Placed)
}

/// [`one_demo`] in demo mix `mix` (Object Rearrangement only; Bimodal Square has one mix).
pub fn one_demo_mix(task: &mut dyn super::Task, ep_seed: u64, id: String, mix: DemoMix) -> Episode {
    let kind = task.kind();
    let mut plan_rng = Rng::derive(ep_seed, 1);
    let path_rng = Rng::derive(ep_seed, 2);
    let (mut expert, plan_json, mode): (Box<dyn Expert>, serde_json::Value, String) =
        if kind == TaskKind::ObjectRearrangement {
            let plan = RearrangePlan::sample_mix(&mut plan_rng, mix);
            let mode = plan.mode();
            let json = serde_json::to_value(&plan).unwrap_or_default();
            (Box::new(RearrangeExpert::new(plan, path_rng)), json, mode)
        } else {
            let plan = SquarePlan::sample(&mut plan_rng);
            let json = serde_json::to_value(plan).unwrap_or_default();
            (Box::new(SquareExpert::new(plan, path_rng)), json, plan.peg.name().to_owned())
        };
    let rec = run_episode(task, ep_seed, max_demo_steps(kind), |t, _| expert.act(t));
    let mut ep = rec.finish(task, id, Source::Demo, ep_seed);
    ep.meta.expert = Some(plan_json);
    ep.meta.mode = mode;
    ep
}

/// Generates `n` demos of `kind` from `seed`, calling `progress(done)` as they finish.
/// Demo `i` has id `demo-{i:05}` and is the same for the same (seed, i) whatever `n` is.
pub fn generate_demos(kind: TaskKind, n: usize, seed: u64, progress: &(dyn Fn(usize) + Sync)) -> Result<Vec<Episode>> {
    generate_demos_mix(kind, n, seed, DemoMix::Placed, progress)
}

/// [`generate_demos`] in demo mix `mix`.
pub fn generate_demos_mix(
    kind: TaskKind,
    n: usize,
    seed: u64,
    mix: DemoMix,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<Episode>> {
    if n == 0 {
        return Err(Error::Usage("--n must be at least 1".into()));
    }
    let kind = kind.data_task();
    let done = AtomicUsize::new(0);
    let workers = 2.min(n);
    let results: Vec<Result<Vec<(usize, Episode)>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let done = &done;
                std::thread::Builder::new().name(format!("fpl-demos-{w}")).spawn_scoped(s, move || {
                    let mut task = make_task(kind)?;
                    let mut out = Vec::new();
                    for i in (w..n).step_by(workers) {
                        out.push((i, one_demo_mix(task.as_mut(), demo_seed(seed, i), format!("demo-{i:05}"), mix)));
                        progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                    }
                    Ok(out)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| match h {
                Ok(h) => h.join().unwrap_or_else(|_| Err(Error::Sim("a demo worker thread panicked".into()))),
                Err(e) => Err(Error::Sim(format!("cannot start a demo worker thread: {e}"))),
            })
            .collect()
    });
    let mut all = Vec::with_capacity(n);
    for r in results {
        all.extend(r?);
    }
    all.sort_by_key(|(i, _)| *i);
    Ok(all.into_iter().map(|(_, e)| e).collect())
}

/// Per-mode statistics of a demo set.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeSummary {
    pub mode: String,
    pub count: usize,
    /// Episodes that did what their mode intended (nut on the intended peg; every object the plan
    /// places is in its compartment).
    pub intended_ok: usize,
    /// Episodes that are a success of the task itself (right peg; strict rearrangement success).
    pub task_success: usize,
    pub len_min: usize,
    pub len_median: usize,
    pub len_max: usize,
}

/// Statistics of a demo set, per mode and overall.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSummary {
    pub modes: Vec<ModeSummary>,
    pub total: ModeSummary,
    /// When each event happens, over the demos that have it.
    pub events: Vec<EventSteps>,
}

/// The steps at which one event happens across demos: the `k`-th event of a kind in an episode
/// ("grasped bread #1": the episode's first grasp, of whichever object).
#[derive(Clone, Debug, PartialEq)]
pub struct EventSteps {
    /// "grasped #1", "released #2", ... (kind and ordinal within the episode).
    pub event: String,
    /// Demos that have it.
    pub count: usize,
    pub min: usize,
    /// The lower and upper quartiles (nearest rank).
    pub q25: usize,
    pub median: usize,
    pub q75: usize,
    pub max: usize,
}

/// Per (event kind, ordinal) the min, median and max step over `episodes`, in order of first
/// appearance by median step.
pub fn event_steps(episodes: &[Episode]) -> Vec<EventSteps> {
    let mut steps: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for e in episodes {
        let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
        for ev in &e.meta.events {
            let kind = ev.kind.name();
            let k = seen.entry(kind).or_insert(0);
            *k += 1;
            steps.entry(format!("{kind} #{k}")).or_default().push(ev.step);
        }
    }
    let mut out: Vec<EventSteps> = steps
        .into_iter()
        .map(|(event, mut s)| {
            s.sort_unstable();
            let q = |f: f64| s[((s.len() - 1) as f64 * f).round() as usize];
            EventSteps {
                event,
                count: s.len(),
                min: s[0],
                q25: q(0.25),
                median: q(0.5),
                q75: q(0.75),
                max: s[s.len() - 1],
            }
        })
        .collect();
    out.sort_by_key(|e| (e.median, e.event.clone()));
    out
}

fn intended(ep: &Episode) -> bool {
    match ep.meta.outcome {
        Outcome::Square { peg } => peg != Peg::None && peg.name() == ep.meta.mode,
        Outcome::Rearrangement(o) => {
            let Some(plan) = ep.meta.expert.clone().and_then(|v| serde_json::from_value::<RearrangePlan>(v).ok())
            else {
                return false;
            };
            // Every object the plan moves into its own compartment is there at the end.
            let placed = [o.bread_placed, o.can_placed];
            plan.order.iter().take(plan.n_objects).all(|&i| plan.handling[i] != Handling::Place || placed[i])
        }
        Outcome::Unknown => false,
    }
}

fn summarize_group(mode: String, eps: &[&Episode]) -> ModeSummary {
    let mut lens: Vec<usize> = eps.iter().map(|e| e.meta.len).collect();
    lens.sort_unstable();
    ModeSummary {
        mode,
        count: eps.len(),
        intended_ok: eps.iter().filter(|e| intended(e)).count(),
        task_success: eps.iter().filter(|e| e.meta.success).count(),
        len_min: lens.first().copied().unwrap_or(0),
        len_median: lens.get(lens.len() / 2).copied().unwrap_or(0),
        len_max: lens.last().copied().unwrap_or(0),
    }
}

/// Summarises demos per mode.
pub fn summarize(episodes: &[Episode]) -> DemoSummary {
    let mut groups: BTreeMap<&str, Vec<&Episode>> = BTreeMap::new();
    for e in episodes {
        groups.entry(e.meta.mode.as_str()).or_default().push(e);
    }
    let modes = groups.into_iter().map(|(m, eps)| summarize_group(m.to_owned(), &eps)).collect();
    let all: Vec<&Episode> = episodes.iter().collect();
    DemoSummary { modes, total: summarize_group("all".into(), &all), events: event_steps(episodes) }
}
