//! Scripted experts that produce the paper's offline data (numbers from the facts file).

mod pace;
mod path;
mod rearrange;
mod square;

pub use path::Path;
pub use rearrange::{DemoMix, Handling, RearrangeExpert, RearrangePlan};
pub use square::{SquareExpert, SquarePlan};

use super::{ACTION_DIM, Task};

/// The grip commands the experts send: open and closed.
const OPEN: f64 = -1.0;
const CLOSE: f64 = 1.0;

/// A controller that knows the task's ground truth.
pub trait Expert {
    /// The next action, or `None` when the expert is done.
    fn act(&mut self, task: &dyn Task) -> Option<[f32; ACTION_DIM]>;
}
