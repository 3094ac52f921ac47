//! Unit meshes for the geom primitives: box [-1, 1]^3, sphere of radius 1, cylinder of radius 1
//! and z in [-1, 1], plane [-1, 1]^2 at z = 0. Instances scale them to the geom's size.

use bytemuck::{Pod, Zeroable};

/// One mesh vertex: position and outward normal.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
}

/// The mesh kinds the renderer draws (capsules are a cylinder and two spheres).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MeshKind {
    Box,
    Sphere,
    Cylinder,
    Plane,
}

impl MeshKind {
    /// Every kind, in the order their meshes sit in the shared buffers.
    pub const ALL: [Self; 4] = [Self::Box, Self::Sphere, Self::Cylinder, Self::Plane];

    /// Index into [`MeshKind::ALL`].
    pub fn index(self) -> usize {
        match self {
            Self::Box => 0,
            Self::Sphere => 1,
            Self::Cylinder => 2,
            Self::Plane => 3,
        }
    }
}

/// Vertices and triangle indices of one unit mesh.
pub struct Mesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

impl Mesh {
    fn quad(&mut self, corners: [[f32; 3]; 4], normal: [f32; 3]) {
        let base = self.vertices.len() as u32;
        self.vertices.extend(corners.iter().map(|&pos| Vertex { pos, normal }));
        self.indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
}

/// The unit mesh of `kind`.
pub fn unit_mesh(kind: MeshKind) -> Mesh {
    match kind {
        MeshKind::Box => unit_box(),
        MeshKind::Sphere => unit_sphere(24, 16),
        MeshKind::Cylinder => unit_cylinder(32),
        MeshKind::Plane => {
            let mut m = Mesh { vertices: Vec::new(), indices: Vec::new() };
            m.quad([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]], [0.0, 0.0, 1.0]);
            m
        }
    }
}

fn unit_box() -> Mesh {
    let mut m = Mesh { vertices: Vec::new(), indices: Vec::new() };
    // For each axis and sign: the face at that side, wound counter-clockwise seen from outside.
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: f32, b: f32| {
                let mut p = [0.0; 3];
                p[axis] = sign;
                p[u] = a;
                p[v] = b * sign;
                p
            };
            let mut n = [0.0; 3];
            n[axis] = sign;
            m.quad([corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)], n);
        }
    }
    m
}

fn unit_sphere(segments: u32, rings: u32) -> Mesh {
    let mut m = Mesh { vertices: Vec::new(), indices: Vec::new() };
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            let p = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()];
            m.vertices.push(Vertex { pos: p, normal: p });
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let (a, b) = (r * row + s, (r + 1) * row + s);
            m.indices.extend([a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    m
}

fn unit_cylinder(segments: u32) -> Mesh {
    let mut m = Mesh { vertices: Vec::new(), indices: Vec::new() };
    for s in 0..=segments {
        let phi = std::f32::consts::TAU * s as f32 / segments as f32;
        let (c, si) = (phi.cos(), phi.sin());
        m.vertices.push(Vertex { pos: [c, si, -1.0], normal: [c, si, 0.0] });
        m.vertices.push(Vertex { pos: [c, si, 1.0], normal: [c, si, 0.0] });
    }
    for s in 0..segments {
        let a = 2 * s;
        m.indices.extend([a, a + 2, a + 1, a + 1, a + 2, a + 3]);
    }
    for (z, n) in [(1.0f32, 1.0f32), (-1.0, -1.0)] {
        let centre = m.vertices.len() as u32;
        m.vertices.push(Vertex { pos: [0.0, 0.0, z], normal: [0.0, 0.0, n] });
        for s in 0..=segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            m.vertices.push(Vertex { pos: [phi.cos(), phi.sin(), z], normal: [0.0, 0.0, n] });
        }
        for s in 0..segments {
            let (a, b) = (centre + 1 + s, centre + 2 + s);
            if n > 0.0 {
                m.indices.extend([centre, a, b]);
            } else {
                m.indices.extend([centre, b, a]);
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::{MeshKind, unit_mesh};
    use crate::render::math::{cross, dot, sub};

    #[test]
    fn triangles_face_outward() {
        for kind in [MeshKind::Box, MeshKind::Sphere, MeshKind::Cylinder] {
            let m = unit_mesh(kind);
            for t in m.indices.chunks(3) {
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| m.vertices[i as usize].pos);
                let n = cross(sub(b, a), sub(c, a));
                let centre = [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0, (a[2] + b[2] + c[2]) / 3.0];
                // Degenerate triangles at the sphere's poles have no direction.
                if dot(n, n) > 1e-10 {
                    assert!(dot(n, centre) > 0.0, "{kind:?}: inward triangle {t:?}");
                }
            }
        }
    }
}
