//! A task's scene in Rerun: each geom once (static) in its body's frame, each body's transform per step.

use crate::Result;
use crate::data::{GeomShape, SceneDesc};

use super::{Recorder, entity_name};

/// Half-extent of a plane MuJoCo declares infinite (size 0).
const INFINITE_PLANE_HALF_M: f32 = 1.0;

fn color(rgba: [f32; 4]) -> rerun::Color {
    let c = rgba.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])
}

/// (w, x, y, z) -> Rerun's (x, y, z, w).
fn quat(wxyz: [f32; 4]) -> rerun::Quaternion {
    rerun::Quaternion::from_xyzw([wxyz[1], wxyz[2], wxyz[3], wxyz[0]])
}

impl Recorder {
    /// The entity path of body `index` of `scene`.
    pub fn body_path(scene: &SceneDesc, index: usize) -> String {
        let name = scene.bodies.get(index).map_or_else(|| format!("body{index}"), |n| entity_name(n));
        format!("world/bodies/{name}")
    }

    /// Logs every geom of `scene` (static), as boxes, cylinders (capsules too) and ellipsoids.
    pub fn log_scene(&self, scene: &SceneDesc) -> Result<()> {
        for (i, g) in scene.geoms.iter().enumerate() {
            let name = if g.name.is_empty() { format!("geom{i}") } else { entity_name(&g.name) };
            let path = format!("{}/{name}", Self::body_path(scene, g.body));
            let [s0, s1, s2] = g.size;
            let (q, c) = (quat(g.quat), color(g.rgba));
            match g.shape {
                GeomShape::Box => self.log_static(
                    &path,
                    &rerun::Boxes3D::from_centers_and_half_sizes([g.pos], [[s0, s1, s2]])
                        .with_quaternions([q])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?,
                GeomShape::Plane => {
                    let half = |s: f32| if s > 0.0 { s } else { INFINITE_PLANE_HALF_M };
                    self.log_static(
                        &path,
                        &rerun::Boxes3D::from_centers_and_half_sizes([g.pos], [[half(s0), half(s1), 0.001]])
                            .with_quaternions([q])
                            .with_colors([c])
                            .with_fill_mode(rerun::FillMode::Solid),
                    )?;
                }
                GeomShape::Cylinder | GeomShape::Capsule => self.log_static(
                    &path,
                    &rerun::Cylinders3D::from_lengths_and_radii([2.0 * s1], [s0])
                        .with_centers([g.pos])
                        .with_quaternions([q])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?,
                GeomShape::Sphere => self.log_static(
                    &path,
                    &rerun::Ellipsoids3D::from_centers_and_radii([g.pos], [s0])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?,
            }
        }
        Ok(())
    }

    /// Logs the transform of every moving body that has geoms; `poses` is `n_bodies x 7`
    /// (position, quaternion wxyz), body 0 (the world) is skipped.
    pub fn log_poses(&self, scene: &SceneDesc, poses: &[f32]) -> Result<()> {
        let mut bodies: Vec<usize> = scene.geoms.iter().map(|g| g.body).filter(|&b| b > 0).collect();
        bodies.sort_unstable();
        bodies.dedup();
        for b in bodies {
            let Some(p) = poses.get(b * 7..b * 7 + 7) else { continue };
            self.log(
                &Self::body_path(scene, b),
                &rerun::Transform3D::from_translation_rotation([p[0], p[1], p[2]], quat([p[3], p[4], p[5], p[6]])),
            )?;
        }
        Ok(())
    }
}
