//! Off-screen rendering of a scene frame to an RGBA image (screenshot tests, Rerun images).

use super::camera::OrbitCamera;
use super::frame::FrameInstances;
use super::gpu::{RenderTarget, SceneRenderer};

const WAIT: std::time::Duration = std::time::Duration::from_secs(20);

/// A device of its own for rendering without a window: the first adapter wgpu offers
/// (on a machine without a GPU, Mesa's lavapipe).
pub fn headless_device() -> anyhow::Result<(wgpu::Device, wgpu::Queue)> {
    // Vulkan, Metal or DX12 only: the GL backend would need a display and only adds noise here.
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::PRIMARY;
    let instance = wgpu::Instance::new(desc);
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        .map_err(|e| anyhow::anyhow!("no wgpu adapter for off-screen rendering: {e}"))?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default()))
        .map_err(|e| anyhow::anyhow!("cannot open the wgpu device: {e}"))?;
    Ok((device, queue))
}

/// Renders `frame` seen by `camera` into a `width x height` image (sRGB bytes, alpha 255).
pub fn render_to_image(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    renderer: &SceneRenderer,
    frame: &FrameInstances,
    camera: &OrbitCamera,
    size_px: [u32; 2],
) -> anyhow::Result<image::RgbaImage> {
    let target = RenderTarget::new(device, size_px);
    let [w, h] = target.size_px;
    let mut buffers = renderer.view_buffers(device);
    renderer.upload(device, queue, &mut buffers, frame, camera, w as f32 / h as f32);
    let row_bytes = w * 4;
    let padded = row_bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("fpl_scene_readback"),
        size: u64::from(padded) * u64::from(h),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("fpl_offscreen") });
    renderer.encode(&mut encoder, &target, &buffers);
    encoder.copy_texture_to_buffer(
        target.color.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: None },
        },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    let submission = queue.submit(std::iter::once(encoder.finish()));
    let slice = readback.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| drop(tx.send(r)));
    device
        .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: Some(WAIT) })
        .map_err(|e| anyhow::anyhow!("the GPU did not finish the off-screen frame: {e}"))?;
    rx.recv()
        .map_err(|e| anyhow::anyhow!("read-back lost: {e}"))?
        .map_err(|e| anyhow::anyhow!("cannot map the read-back buffer: {e}"))?;
    let data = readback.slice(..).get_mapped_range().map_err(|e| anyhow::anyhow!("read-back: {e}"))?;
    let mut pixels = Vec::with_capacity((row_bytes * h) as usize);
    for row in data.chunks_exact(padded as usize) {
        pixels.extend_from_slice(&row[..row_bytes as usize]);
    }
    drop(data);
    readback.unmap();
    image::RgbaImage::from_raw(w, h, pixels).ok_or_else(|| anyhow::anyhow!("read-back has the wrong size"))
}
