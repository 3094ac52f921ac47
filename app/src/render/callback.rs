//! The 3D view inside egui: a paint callback renders the frame into the view's own target during
//! `prepare`, then `paint` copies it into egui's render pass over the view's rectangle.

use std::collections::HashMap;

use super::camera::OrbitCamera;
use super::frame::FrameInstances;
use super::gpu::{RenderTarget, SceneRenderer, ViewBuffers};

/// The renderer's state in egui-wgpu's callback resources (one per device).
pub struct SceneResources {
    renderer: SceneRenderer,
    blit: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    views: HashMap<u64, ViewSlot>,
}

struct ViewSlot {
    target: RenderTarget,
    buffers: ViewBuffers,
    blit_bind: wgpu::BindGroup,
}

fn gpu_flag() -> egui::Id {
    egui::Id::unique("fpl_scene_gpu_ready")
}

/// Makes the views emit their paint callbacks as if a renderer were installed (benchmarks on a
/// bare egui context: the callbacks are built, their GPU work never runs).
pub fn assume_renderer(ctx: &egui::Context) {
    ctx.data_mut(|d| d.insert_temp(gpu_flag(), true));
}

/// Installs the renderer into eframe's wgpu state; views draw placeholders until this ran.
pub fn install(ctx: &egui::Context, render_state: &egui_wgpu::RenderState) {
    let res = SceneResources::new(&render_state.device, render_state.target_format);
    render_state.renderer.write().callback_resources.insert(res);
    ctx.data_mut(|d| d.insert_temp(gpu_flag(), true));
}

impl SceneResources {
    fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fpl_scene_blit"),
            source: wgpu::ShaderSource::Wgsl(include_str!("blit.wgsl").into()),
        });
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fpl_scene_blit_layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        multisampled: false,
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fpl_scene_blit_pipeline_layout"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });
        let blit = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("fpl_scene_blit"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            // egui's pass has no depth buffer and one sample (eframe's and kittest's defaults).
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(if target_format.is_srgb() { "fs_linear" } else { "fs_gamma" }),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device
            .create_sampler(&wgpu::SamplerDescriptor { label: Some("fpl_scene_blit_sampler"), ..Default::default() });
        Self { renderer: SceneRenderer::new(device), blit, blit_layout, sampler, views: HashMap::new() }
    }

    fn ensure_slot(&mut self, device: &wgpu::Device, view_id: u64, size_px: [u32; 2]) {
        let stale = self.views.get(&view_id).is_none_or(|s| s.target.size_px != size_px.map(|v| v.max(1)));
        if stale {
            let target = RenderTarget::new(device, size_px);
            let blit_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("fpl_scene_blit_bind"),
                layout: &self.blit_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&target.color_view),
                    },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                ],
            });
            let buffers = match self.views.remove(&view_id) {
                Some(old) => old.buffers,
                None => self.renderer.view_buffers(device),
            };
            self.views.insert(view_id, ViewSlot { target, buffers, blit_bind });
        }
    }
}

/// One 3D view's frame, handed to egui-wgpu.
struct SceneCallback {
    view_id: u64,
    size_px: [u32; 2],
    frame: FrameInstances,
    camera: OrbitCamera,
}

impl egui_wgpu::CallbackTrait for SceneCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen_descriptor: &egui_wgpu::ScreenDescriptor,
        egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(res) = callback_resources.get_mut::<SceneResources>() else { return Vec::new() };
        res.ensure_slot(device, self.view_id, self.size_px);
        let SceneResources { renderer, views, .. } = res;
        if let Some(slot) = views.get_mut(&self.view_id) {
            let [w, h] = slot.target.size_px;
            renderer.upload(device, queue, &mut slot.buffers, &self.frame, &self.camera, w as f32 / h as f32);
            renderer.encode(egui_encoder, &slot.target, &slot.buffers);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        callback_resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(res) = callback_resources.get::<SceneResources>() else { return };
        let Some(slot) = res.views.get(&self.view_id) else { return };
        render_pass.set_pipeline(&res.blit);
        render_pass.set_bind_group(0, &slot.blit_bind, &[]);
        render_pass.draw(0..3, 0..1);
    }
}

/// Draws a 3D view of `frame` filling `size` (points); drags orbit/pan and scrolls zoom `camera`.
/// Returns the view's response (`changed()` is not set; compare the camera to see if it moved).
pub fn scene_view_ui(
    ui: &mut egui::Ui,
    view_id: u64,
    frame: FrameInstances,
    camera: &mut OrbitCamera,
    size: egui::Vec2,
) -> egui::Response {
    let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
    camera.handle_input(ui, &response);
    let gpu = ui.ctx().data(|d| d.get_temp::<bool>(gpu_flag())).unwrap_or(false);
    if gpu {
        let ppp = ui.ctx().pixels_per_point();
        let size_px = [(rect.width() * ppp).round() as u32, (rect.height() * ppp).round() as u32];
        let cb = SceneCallback { view_id, size_px, frame, camera: *camera };
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(rect, cb));
    } else {
        ui.painter().rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
        ui.painter().text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            format!("3D view needs the wgpu renderer ({} geoms)", frame.len()),
            egui::FontId::proportional(13.0),
            ui.visuals().weak_text_color(),
        );
    }
    response
}
