//! Scratch: run a few demos and print what happens.
#![allow(clippy::print_stdout)]
use fpl_core::data::TaskKind;
use fpl_core::sim::{make_task, expert::*};
use fpl_core::rng::Rng;

fn main() {
    let mut task = make_task(TaskKind::BimodalSquare).unwrap();
    for (peg, sf) in [(fpl_core::data::Peg::Right, 3.0), (fpl_core::data::Peg::Left, 1.0)] {
        let plan = SquarePlan { peg, speed_factor: sf, jitter_m: 0.1 };
        let mut ex = SquareExpert::new(plan, Rng::new(3));
        let mut max_err: f64 = 0.0;
        let rec = fpl_core::sim::run_episode(task.as_mut(), 7, 600, |t, obs| {
            if t.held_object().is_some() {
                let nut = t.object_pos("nut").unwrap();
                let h = t.hand_pos();
                let _ = obs;
                let d = ((nut[0]-h[0]+0.054).powi(2) + (nut[1]-h[1]).powi(2) + (nut[2]-h[2]).powi(2)).sqrt();
                max_err = max_err.max(d);
            }
            ex.act(t)
        });
        let ep = rec.finish(task.as_ref(), "x".into(), fpl_core::data::Source::Demo, 7);
        println!("{peg:?} sf {sf}: len {} outcome {:?} success {} first {:?} max nut dev {max_err:.4}", ep.meta.len, ep.meta.outcome, ep.meta.success, ep.meta.first_success_step);
        for e in &ep.meta.events { println!("   {} {e}", e.step); }
        let o = ep.obs(ep.meta.len);
        println!("   final nut {:?}", &o[0..3]);
    }
    let mut task = make_task(TaskKind::ObjectRearrangement).unwrap();
    let plan = RearrangePlan::careful_canonical();
    let mut ex = RearrangeExpert::new(plan, Rng::new(3));
    let rec = fpl_core::sim::run_episode(task.as_mut(), 7, 900, |t, _| ex.act(t));
    let ep = rec.finish(task.as_ref(), "x".into(), fpl_core::data::Source::Demo, 7);
    println!("rearrange: len {} outcome {:?} success {}", ep.meta.len, ep.meta.outcome, ep.meta.success);
    for e in &ep.meta.events { println!("   {} {e}", e.step); }
}
