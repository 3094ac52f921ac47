//! What the renderer needs to draw a task without MuJoCo: every geom, its body, shape and colour.

use serde::{Deserialize, Serialize};

/// Geom primitive types (MuJoCo's, restricted to what our scenes use).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GeomShape {
    Plane,
    Sphere,
    Capsule,
    Cylinder,
    Box,
}

/// One geom in its body's frame. `size` follows MuJoCo: box half-extents, cylinder (radius, half-length), ...
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeomDesc {
    pub name: String,
    /// Index into the per-frame body poses (0 = world, static).
    pub body: usize,
    pub shape: GeomShape,
    pub size: [f32; 3],
    pub pos: [f32; 3],
    /// Orientation in the body frame, (w, x, y, z).
    pub quat: [f32; 4],
    pub rgba: [f32; 4],
}

/// The drawable scene of a task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneDesc {
    pub task: super::TaskKind,
    /// Body names, index = pose index in episodes.
    pub bodies: Vec<String>,
    pub geoms: Vec<GeomDesc>,
}
