//! Unit meshes (quad, box, dome, sphere, cylinder), the per-instance data that places them, and
//! their buffers on the GPU.

use bytemuck::{Pod, Zeroable};

use super::scene::Batches;
use nalgebra::{Matrix3, Matrix4};
use std::f64::consts::TAU;

/// One mesh vertex: local position and normal.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

/// One placed mesh: world_from_local, its inverse transpose, albedo + material, marker colour.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct Instance {
    pub world_from_local: [[f32; 4]; 4],
    pub normal_from_local: [[f32; 4]; 3],
    pub albedo: [f32; 4],
    pub marker: [f32; 4],
}

/// camera.wgsl's `PART`s: the static layer's pool floor and walls, dry deck and deep (drawn
/// once per camera pose), and the bodies (drawn every frame).
pub(crate) const PART_POOL: usize = 0;
pub(crate) const PART_DRY: usize = 1;
pub(crate) const PART_BODIES: usize = 2;
pub(crate) const PART_DEEP: usize = 3;
/// The number of parts.
pub(crate) const PARTS: usize = 4;
/// The parts of the static layer, in drawing order.
pub(crate) const STATIC_PARTS: [usize; 3] = [PART_POOL, PART_DRY, PART_DEEP];

/// The materials camera.wgsl knows (`albedo.w`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Material {
    /// Pool floor and walls.
    Tiles = 0,
    /// The dry deck around the pool.
    Deck = 1,
    /// A robot's shell with its painted marker.
    Shell = 2,
    /// Legs and water-jet pods.
    Dark = 3,
    /// An obstacle's paint.
    Obstacle = 4,
    /// The backdrop of bottomless open water.
    Abyss = 5,
}

impl Material {
    /// The part of the scene (camera.wgsl's `PART`) that draws this material: the static
    /// layer's pool, deck and deep, or the bodies.
    pub fn part(self) -> usize {
        match self {
            Material::Tiles => PART_POOL,
            Material::Deck => PART_DRY,
            Material::Shell | Material::Dark | Material::Obstacle => PART_BODIES,
            Material::Abyss => PART_DEEP,
        }
    }
}

impl Instance {
    /// An instance of a mesh placed by `world_from_local` (any invertible affine map).
    pub fn new(
        world_from_local: &Matrix4<f64>,
        albedo_linear: [f64; 3],
        material: Material,
        marker_linear: [f64; 3],
        marker_cos: f64,
    ) -> Self {
        let m = world_from_local.cast::<f32>();
        let linear: Matrix3<f64> = world_from_local.fixed_view::<3, 3>(0, 0).into_owned();
        // Normals transform by the inverse transpose (non-uniform scales: legs, walls).
        let n = linear
            .try_inverse()
            .map(|inv| inv.transpose())
            .unwrap_or_else(Matrix3::identity)
            .cast::<f32>();
        let col4 = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)], m[(3, j)]];
        let col3 = |j: usize| [n[(0, j)], n[(1, j)], n[(2, j)], 0.0];
        Self {
            world_from_local: [col4(0), col4(1), col4(2), col4(3)],
            normal_from_local: [col3(0), col3(1), col3(2)],
            albedo: [
                albedo_linear[0] as f32,
                albedo_linear[1] as f32,
                albedo_linear[2] as f32,
                material as u32 as f32,
            ],
            marker: [
                marker_linear[0] as f32,
                marker_linear[1] as f32,
                marker_linear[2] as f32,
                marker_cos as f32,
            ],
        }
    }
}

/// The unit meshes, in the order of their ranges in the shared buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum MeshKind {
    /// [0, 1]² at z = 0, normal +z.
    Quad = 0,
    /// [−½, ½]³, flat faces.
    Box = 1,
    /// Unit hemisphere z ≥ 0 (the shell, dome up): ray cast in camera.wgsl's `fs_impostor`
    /// over a screen rectangle (the mesh is that rectangle's corners).
    Dome = 2,
    /// Unit sphere: ray cast like the dome.
    Sphere = 3,
    /// Unit radius, z in [0, 1], with caps.
    Cylinder = 4,
    /// [0, 1]² at z = 0 as a fine grid (the pool floor: each vertex is bent through the water
    /// surface on its own, so straight lines stay straight).
    Panel = 5,
    /// [−½, ½]³ with finely gridded faces (the pool walls, across the surface).
    Slab = 6,
}

/// The number of unit meshes.
pub(crate) const MESH_KINDS: usize = 7;

/// Cells per side of the panel (the floor) and of each slab face (the walls): fine enough that
/// straight lines on them stay straight through the refracting surface. Small or dry things
/// (legs, the deck) use the plain quad and box: llvmpipe pays for every triangle.
const PANEL_CELLS: u32 = 16;
const SLAB_CELLS: u32 = 6;
/// Sides of the cylinders (the robots' pods, obstacle posts): the polygon's area is 99.4 % of
/// the circle's.
const CYLINDER_SEGMENTS: u32 = 32;

/// The meshes drawn as triangles, and those ray cast (spheres and domes).
pub(crate) const RASTERIZED: [MeshKind; 5] = [
    MeshKind::Quad,
    MeshKind::Box,
    MeshKind::Cylinder,
    MeshKind::Panel,
    MeshKind::Slab,
];
pub(crate) const RAY_CAST: [MeshKind; 2] = [MeshKind::Dome, MeshKind::Sphere];

/// All meshes in one vertex and one index buffer.
pub(crate) struct MeshSet {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
    /// Per `MeshKind`: (first index, index count, base vertex).
    pub ranges: [(u32, u32, i32); MESH_KINDS],
}

struct Builder {
    vertices: Vec<Vertex>,
    indices: Vec<u32>,
}

impl Builder {
    fn new() -> Self {
        Self {
            vertices: Vec::new(),
            indices: Vec::new(),
        }
    }
    fn vertex(&mut self, p: [f64; 3], n: [f64; 3]) -> u32 {
        let i = self.vertices.len() as u32;
        self.vertices.push(Vertex {
            position: [p[0] as f32, p[1] as f32, p[2] as f32],
            normal: [n[0] as f32, n[1] as f32, n[2] as f32],
        });
        i
    }
    /// A `cells` × `cells` grid of quads over (u, v) ∈ [0, 1]², placed by `at`: flat faces are
    /// tessellated so that each vertex can be bent through the water surface on its own.
    fn grid(&mut self, cells: u32, at: impl Fn(f64, f64) -> ([f64; 3], [f64; 3])) {
        let first = self.vertices.len() as u32;
        for j in 0..=cells {
            for i in 0..=cells {
                let (p, n) = at(
                    f64::from(i) / f64::from(cells),
                    f64::from(j) / f64::from(cells),
                );
                self.vertex(p, n);
            }
        }
        let row = cells + 1;
        for j in 0..cells {
            for i in 0..cells {
                let a = first + j * row + i;
                self.quad(a, a + 1, a + row + 1, a + row);
            }
        }
    }
    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.indices.extend_from_slice(&[a, b, c, a, c, d]);
    }
}

impl MeshSet {
    /// Builds every unit mesh; each indexes from its own first vertex (the draw's base vertex).
    pub fn build() -> Self {
        let mut set = Self {
            vertices: Vec::new(),
            indices: Vec::new(),
            ranges: [(0, 0, 0); MESH_KINDS],
        };
        set.push(MeshKind::Quad, quad(1));
        set.push(MeshKind::Box, unit_box(1));
        // Ray cast: the exact shape whatever the size, two triangles each.
        set.push(MeshKind::Dome, quad(1));
        set.push(MeshKind::Sphere, quad(1));
        set.push(MeshKind::Cylinder, cylinder(CYLINDER_SEGMENTS));
        set.push(MeshKind::Panel, quad(PANEL_CELLS));
        set.push(MeshKind::Slab, unit_box(SLAB_CELLS));
        set
    }

    fn push(&mut self, kind: MeshKind, mesh: Builder) {
        self.ranges[kind as usize] = (
            self.indices.len() as u32,
            mesh.indices.len() as u32,
            self.vertices.len() as i32,
        );
        self.vertices.extend(mesh.vertices);
        self.indices.extend(mesh.indices);
    }
}

fn quad(cells: u32) -> Builder {
    let mut b = Builder::new();
    b.grid(cells, |u, v| ([u, v, 0.0], [0.0, 0.0, 1.0]));
    b
}

/// Six faces, each with its own normal.
fn unit_box(cells: u32) -> Builder {
    let mut b = Builder::new();
    for axis in 0..3 {
        for sign in [-1.0f64, 1.0] {
            let mut n = [0.0; 3];
            n[axis] = sign;
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            b.grid(cells, |a, c| {
                let mut p = [0.0; 3];
                p[axis] = 0.5 * sign;
                p[u] = a - 0.5;
                p[v] = c - 0.5;
                (p, n)
            });
        }
    }
    b
}

/// Unit radius, z in [0, 1]: side plus two caps.
fn cylinder(segments: u32) -> Builder {
    let mut b = Builder::new();
    for j in 0..=segments {
        let phi = TAU * f64::from(j) / f64::from(segments);
        let (x, y) = (phi.cos(), phi.sin());
        b.vertex([x, y, 0.0], [x, y, 0.0]);
        b.vertex([x, y, 1.0], [x, y, 0.0]);
    }
    for j in 0..segments {
        let a = 2 * j;
        b.quad(a, a + 2, a + 3, a + 1);
    }
    for (z, nz) in [(0.0, -1.0), (1.0, 1.0)] {
        let centre = b.vertex([0.0, 0.0, z], [0.0, 0.0, nz]);
        let rim = b.vertices.len() as u32;
        for j in 0..=segments {
            let phi = TAU * f64::from(j) / f64::from(segments);
            b.vertex([phi.cos(), phi.sin(), z], [0.0, 0.0, nz]);
        }
        for j in 0..segments {
            b.indices.extend_from_slice(&[centre, rim + j, rim + j + 1]);
        }
    }
    b
}

/// The meshes on the GPU: every unit mesh in one vertex and one index buffer, and the instance
/// buffer a frame's instances are written to.
pub(crate) struct MeshBuffers {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    /// Per `MeshKind`: (first index, index count, base vertex).
    pub ranges: [(u32, u32, i32); MESH_KINDS],
    pub instances: wgpu::Buffer,
    instance_capacity: usize,
}

impl MeshBuffers {
    /// Builds the unit meshes ([`MeshSet::build`]) and uploads them, with room for 64 instances.
    pub fn upload(device: &wgpu::Device, queue: &wgpu::Queue) -> Self {
        let meshes = MeshSet::build();
        let buffer_with = |label, bytes: &[u8], usage| {
            let b = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&b, 0, bytes);
            b
        };
        let vertices = buffer_with(
            "mesh vertices",
            bytemuck::cast_slice(&meshes.vertices),
            wgpu::BufferUsages::VERTEX,
        );
        let indices = buffer_with(
            "mesh indices",
            bytemuck::cast_slice(&meshes.indices),
            wgpu::BufferUsages::INDEX,
        );
        let instance_capacity = 64;
        let instances = instance_buffer(device, instance_capacity);
        Self {
            vertices,
            indices,
            ranges: meshes.ranges,
            instances,
            instance_capacity,
        }
    }

    /// Writes `all` to the instance buffer, first growing it (to a power of two) when they do
    /// not fit.
    pub fn write_instances(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        all: &[Instance],
    ) {
        if all.len() > self.instance_capacity {
            self.instance_capacity = all.len().next_power_of_two();
            self.instances = instance_buffer(device, self.instance_capacity);
        }
        if !all.is_empty() {
            queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(all));
        }
    }

    /// Sets the mesh, instance and index buffers of `pass`.
    pub fn bind(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_vertex_buffer(1, self.instances.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
    }

    /// Draws the instances of the meshes `kinds` of part `part` of `batches`, which are in the
    /// instance buffer in `batches`' order (parts, then meshes).
    pub fn draw_part(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        batches: &Batches,
        part: usize,
        kinds: &[MeshKind],
    ) {
        let mut first_instance: u32 = batches.0[..part]
            .iter()
            .flatten()
            .map(|b| b.len() as u32)
            .sum();
        for (kind, batch) in batches.0[part].iter().enumerate() {
            let n = batch.len() as u32;
            if n > 0 && kinds.iter().any(|k| *k as usize == kind) {
                let (first, count, base) = self.ranges[kind];
                pass.draw_indexed(
                    first..first + count,
                    base,
                    first_instance..first_instance + n,
                );
            }
            first_instance += n;
        }
    }
}

fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("instances"),
        size: (capacity * std::mem::size_of::<Instance>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_the_buffers_and_indices_stay_in_their_mesh() {
        let set = MeshSet::build();
        let mut next_index = 0;
        let mut next_vertex = 0;
        for (k, &(first, count, base)) in set.ranges.iter().enumerate() {
            assert_eq!(first, next_index, "mesh {k} starts where the last ended");
            assert_eq!(base, next_vertex, "mesh {k} base vertex");
            assert!(count > 0 && count % 3 == 0);
            let end_vertex = set
                .ranges
                .get(k + 1)
                .map_or(set.vertices.len() as i32, |r| r.2);
            for &i in &set.indices[first as usize..(first + count) as usize] {
                assert!((base + i as i32) < end_vertex, "mesh {k} index {i}");
            }
            next_index = first + count;
            next_vertex = end_vertex;
        }
        assert_eq!(next_index as usize, set.indices.len());
    }

    #[test]
    fn normal_matrix_keeps_normals_perpendicular_under_non_uniform_scale() {
        let m = Matrix4::new_nonuniform_scaling(&nalgebra::Vector3::new(3.0, 1.0, 0.5));
        let inst = Instance::new(&m, [1.0; 3], Material::Dark, [0.0; 3], 1.0);
        // A plane x + z = 1 in local space: tangent (1, 0, −1), normal (1, 0, 1).
        let nm = inst.normal_from_local;
        let n = [
            nm[0][0] + nm[2][0],
            nm[0][1] + nm[2][1],
            nm[0][2] + nm[2][2],
        ];
        let t = [3.0f32, 0.0, -0.5];
        assert!((n[0] * t[0] + n[1] * t[1] + n[2] * t[2]).abs() < 1e-6);
    }
}
