//! One frame of a scene: every geom placed by its body's pose, as GPU instances grouped by mesh.

use bytemuck::{Pod, Zeroable};
use fpl_core::data::{Episode, GeomShape, SceneDesc};

use super::math;
use super::mesh::MeshKind;

/// Per-instance data: rotation columns with the scale in `w`, translation with a grid flag in `w`, colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Instance {
    pub rot_scale: [[f32; 4]; 3],
    pub translation_grid: [f32; 4],
    pub rgba: [f32; 4],
}

/// The instances of one frame, one list per mesh kind (index = [`MeshKind::index`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameInstances {
    pub by_mesh: [Vec<Instance>; 4],
}

impl FrameInstances {
    /// Total number of instances.
    pub fn len(&self) -> usize {
        self.by_mesh.iter().map(Vec::len).sum()
    }

    /// True when there is nothing to draw.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn push(&mut self, kind: MeshKind, pos: [f32; 3], quat: [f32; 4], size: [f32; 3], rgba: [f32; 4], grid: bool) {
        let cols = math::quat_to_cols(quat);
        let rot_scale = [
            [cols[0][0], cols[0][1], cols[0][2], size[0]],
            [cols[1][0], cols[1][1], cols[1][2], size[1]],
            [cols[2][0], cols[2][1], cols[2][2], size[2]],
        ];
        let translation_grid = [pos[0], pos[1], pos[2], if grid { 1.0 } else { 0.0 }];
        self.by_mesh[kind.index()].push(Instance { rot_scale, translation_grid, rgba });
    }
}

/// The identity pose (position 0, quaternion w = 1).
pub const IDENTITY_POSE: [f32; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];

/// Places every geom of `scene` with the body poses `pose(body)` (pos xyz, quat wxyz).
pub fn frame_instances(scene: &SceneDesc, pose: impl Fn(usize) -> [f32; 7]) -> FrameInstances {
    let mut out = FrameInstances::default();
    for g in &scene.geoms {
        let p = pose(g.body);
        let (body_pos, body_quat) = ([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]);
        let pos = math::add(body_pos, math::quat_rotate(body_quat, g.pos));
        let quat = math::quat_mul(body_quat, g.quat);
        let [s0, s1, s2] = g.size;
        match g.shape {
            GeomShape::Box => out.push(MeshKind::Box, pos, quat, [s0, s1, s2], g.rgba, false),
            GeomShape::Sphere => out.push(MeshKind::Sphere, pos, quat, [s0, s0, s0], g.rgba, false),
            GeomShape::Cylinder => out.push(MeshKind::Cylinder, pos, quat, [s0, s0, s1], g.rgba, false),
            GeomShape::Capsule => {
                out.push(MeshKind::Cylinder, pos, quat, [s0, s0, s1], g.rgba, false);
                for end in [s1, -s1] {
                    let c = math::add(pos, math::quat_rotate(quat, [0.0, 0.0, end]));
                    out.push(MeshKind::Sphere, c, quat, [s0, s0, s0], g.rgba, false);
                }
            }
            GeomShape::Plane => {
                // MuJoCo: size 0 means infinite; draw 5 m then.
                let half = |s: f32| if s > 0.0 { s } else { 5.0 };
                out.push(MeshKind::Plane, pos, quat, [half(s0), half(s1), 1.0], g.rgba, true);
            }
        }
    }
    out
}

/// The instances of `episode` at frame `t` (clamped to its last frame: a shorter episode holds it).
pub fn episode_frame(scene: &SceneDesc, episode: &Episode, t: usize) -> FrameInstances {
    let t = t.min(episode.meta.len);
    let n = episode.meta.n_bodies;
    frame_instances(scene, |body| {
        if body == 0 || body >= n || (t + 1) * n * 7 > episode.poses.len() {
            return IDENTITY_POSE;
        }
        let p = episode.pose(t, body);
        [p[0], p[1], p[2], p[3], p[4], p[5], p[6]]
    })
}

#[cfg(test)]
mod tests {
    use fpl_core::data::{GeomDesc, GeomShape, SceneDesc, TaskKind};

    use super::{MeshKind, frame_instances};

    fn geom(body: usize, shape: GeomShape, pos: [f32; 3]) -> GeomDesc {
        GeomDesc {
            name: "g".into(),
            body,
            shape,
            size: [0.1, 0.2, 0.3],
            pos,
            quat: [1.0, 0.0, 0.0, 0.0],
            rgba: [1.0, 0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn a_geom_is_placed_by_its_body_pose() {
        let scene = SceneDesc {
            task: TaskKind::BimodalSquare,
            bodies: vec!["world".into(), "b".into()],
            geoms: vec![geom(1, GeomShape::Box, [0.1, 0.0, 0.0]), geom(1, GeomShape::Capsule, [0.0; 3])],
        };
        // Body 1 at (1, 2, 3), turned a quarter about z: the geom's +x offset becomes +y.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let f = frame_instances(&scene, |_| [1.0, 2.0, 3.0, h, 0.0, 0.0, h]);
        let b = f.by_mesh[MeshKind::Box.index()][0];
        let t = b.translation_grid;
        assert!((t[0] - 1.0).abs() < 1e-6 && (t[1] - 2.1).abs() < 1e-6 && (t[2] - 3.0).abs() < 1e-6, "{t:?}");
        // A capsule is a cylinder and two end spheres.
        assert_eq!(f.by_mesh[MeshKind::Cylinder.index()].len(), 1);
        assert_eq!(f.by_mesh[MeshKind::Sphere.index()].len(), 2);
        assert_eq!(f.len(), 4);
    }
}
