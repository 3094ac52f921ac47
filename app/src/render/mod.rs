//! Our 3D scene renderer on wgpu: the MJCF geoms of a task drawn from recorded body poses, with a
//! hemisphere + sun light, a grid on the ground plane and an orbit camera. The same pipeline draws
//! into egui (paint callback) and off-screen into an image.

mod callback;
pub mod camera;
pub mod frame;
mod gpu;
pub mod math;
pub mod mesh;
#[cfg(feature = "native")]
mod offscreen;

pub use callback::{SceneResources, assume_renderer, install, scene_view_ui};
pub use camera::OrbitCamera;
pub use frame::{FrameInstances, episode_frame, frame_instances};
pub use gpu::{COLOR_FORMAT, RenderTarget, SceneRenderer, ViewBuffers};
#[cfg(feature = "native")]
pub use offscreen::{headless_device, render_to_image};
