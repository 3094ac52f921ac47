//! The Annotate view's parts that are not drawing: the session (rows, timers, queue) and the timeline.

pub mod session;
pub mod timeline;

pub use session::{AxisRow, CurrentPair, Draft, QueueMode, Session};
pub use timeline::Timeline;
