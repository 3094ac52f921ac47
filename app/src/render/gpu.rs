//! The wgpu side of the scene renderer: the pipeline, the unit meshes, per-view buffers and
//! render targets, and the render pass that draws one frame into a target.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt as _;

use super::camera::OrbitCamera;
use super::frame::{FrameInstances, Instance};
use super::mesh::{MeshKind, Vertex, unit_mesh};

/// The colour format of every scene target (gamma-encoded values, so read-back bytes are sRGB).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Background colour of the 3D views (gamma-encoded values, stored as they are).
pub const SKY: wgpu::Color = wgpu::Color { r: 0.62, g: 0.68, b: 0.74, a: 1.0 };

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light_dir: [f32; 4],
}

/// The device-wide part of the renderer: pipeline and meshes (create once per device).
pub struct SceneRenderer {
    pipeline: wgpu::RenderPipeline,
    uniform_layout: wgpu::BindGroupLayout,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// Per mesh kind: (first index, index count, base vertex).
    ranges: [(u32, u32, i32); 4],
}

/// A colour + depth texture pair a scene is drawn into.
pub struct RenderTarget {
    pub color: wgpu::Texture,
    pub color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    pub size_px: [u32; 2],
}

impl RenderTarget {
    /// A target of `size_px` (each side at least 1).
    pub fn new(device: &wgpu::Device, size_px: [u32; 2]) -> Self {
        let size = wgpu::Extent3d { width: size_px[0].max(1), height: size_px[1].max(1), depth_or_array_layers: 1 };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "fpl_scene_color",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = texture("fpl_scene_depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let color_view = color.create_view(&wgpu::TextureViewDescriptor::default());
        let depth_view = depth.create_view(&wgpu::TextureViewDescriptor::default());
        Self { color, color_view, depth_view, size_px: [size.width, size.height] }
    }
}

/// Per-view GPU buffers: the camera uniforms and the instances (grown as needed).
pub struct ViewBuffers {
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    instances: wgpu::Buffer,
    capacity: usize,
    counts: [u32; 4],
}

impl SceneRenderer {
    /// Builds the pipeline and uploads the unit meshes.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fpl_scene"),
            source: wgpu::ShaderSource::Wgsl(include_str!("scene.wgsl").into()),
        });
        let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fpl_scene_uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fpl_scene_layout"),
            bind_group_layouts: &[Some(&uniform_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("fpl_scene_pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<Instance>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &wgpu::vertex_attr_array![
                            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4
                        ],
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: COLOR_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let mut all_vertices = Vec::new();
        let mut all_indices = Vec::new();
        let mut ranges = [(0, 0, 0); 4];
        for kind in MeshKind::ALL {
            let mesh = unit_mesh(kind);
            // Indices point into the shared vertex buffer directly: WebGL2 has no base vertex.
            let base = all_vertices.len() as u32;
            ranges[kind.index()] = (all_indices.len() as u32, mesh.indices.len() as u32, 0);
            all_vertices.extend(mesh.vertices);
            all_indices.extend(mesh.indices.iter().map(|i| i + base));
        }
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("fpl_scene_vertices"),
            contents: bytemuck::cast_slice(&all_vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("fpl_scene_indices"),
            contents: bytemuck::cast_slice(&all_indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        Self { pipeline, uniform_layout, vertices, indices, ranges }
    }

    /// Fresh per-view buffers.
    pub fn view_buffers(&self, device: &wgpu::Device) -> ViewBuffers {
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("fpl_scene_view_uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("fpl_scene_view_bind_group"),
            layout: &self.uniform_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        ViewBuffers { uniforms, bind_group, instances: instance_buffer(device, 64), capacity: 64, counts: [0; 4] }
    }

    /// Uploads the camera and instances of one frame into `buffers`.
    pub fn upload(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        buffers: &mut ViewBuffers,
        frame: &FrameInstances,
        camera: &OrbitCamera,
        aspect: f32,
    ) {
        let eye = camera.eye();
        let u = Uniforms {
            view_proj: camera.view_proj(aspect),
            eye: [eye[0], eye[1], eye[2], 1.0],
            light_dir: [0.4, 0.25, 0.88, 0.0],
        };
        queue.write_buffer(&buffers.uniforms, 0, bytemuck::bytes_of(&u));
        let all: Vec<Instance> = frame.by_mesh.iter().flatten().copied().collect();
        if all.len() > buffers.capacity {
            buffers.capacity = all.len().next_power_of_two();
            buffers.instances = instance_buffer(device, buffers.capacity);
        }
        if !all.is_empty() {
            queue.write_buffer(&buffers.instances, 0, bytemuck::cast_slice(&all));
        }
        buffers.counts = frame.by_mesh.each_ref().map(|v| v.len() as u32);
    }

    /// Records the render pass that clears `target` and draws the uploaded frame.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, target: &RenderTarget, buffers: &ViewBuffers) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("fpl_scene_pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color_view,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(SKY), store: wgpu::StoreOp::Store },
                depth_slice: None,
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &buffers.bind_group, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        let mut first_instance = 0u64;
        for kind in MeshKind::ALL {
            let count = buffers.counts[kind.index()];
            if count > 0 {
                let (first, n, base) = self.ranges[kind.index()];
                // Each mesh's instances from the buffer's offset, instance 0 on: WebGL2 has no
                // first instance either.
                let offset = first_instance * size_of::<Instance>() as u64;
                pass.set_vertex_buffer(1, buffers.instances.slice(offset..));
                pass.draw_indexed(first..first + n, base, 0..count);
            }
            first_instance += u64::from(count);
        }
    }
}

fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("fpl_scene_instances"),
        size: (capacity * size_of::<Instance>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}
