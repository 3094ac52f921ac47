//! `fpl sim info`: dimensions, horizon and axes of a task.

use fpl_core::data::TaskKind;
use fpl_core::sim::{CONTROL_HZ, PHYSICS_DT_S, task_info};

/// The text `fpl sim info --task T` prints.
pub fn run(kind: TaskKind) -> anyhow::Result<String> {
    let info = task_info(kind)?;
    let mut out = format!("task          {}\n", info.kind);
    out += &format!("control       {CONTROL_HZ} Hz, physics dt {PHYSICS_DT_S} s\n");
    out += &format!("horizon       {} steps\n", info.horizon);
    out += &format!("observation   {} values:\n", info.obs_dim);
    let mut at = 0;
    for (name, n) in info.obs_layout {
        out += &format!("  [{at:>2}..{:>2}]  {name}\n", at + n);
        at += n;
    }
    out += &format!("action        {} values: {}\n", info.action_dim, info.action_layout);
    out += &format!("bodies        {}\n", info.n_bodies);
    out += &format!("oracle axes   {}\n", info.axes.join(", "));
    Ok(out)
}
