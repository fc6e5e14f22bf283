//! Adapter and device: the one place that talks to the system's GPU drivers.

use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter at all (no GPU and no software Vulkan/GL such as Mesa's
    /// lavapipe/llvmpipe). Callers fall back to the CPU ray caster.
    #[error(
        "no GPU adapter found ({0}); install Mesa's lavapipe (mesa-vulkan-drivers) or use --cpu"
    )]
    NoAdapter(String),
    #[error("the GPU adapter refused to open a device: {0}")]
    Device(String),
    #[error("GPU error: {0}")]
    Gpu(String),
    #[error("the window surface failed: {0}")]
    Surface(String),
}

/// An opened device and its queue (cheap to clone: everything is shared).
#[derive(Clone)]
pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Adapter name and backend, for reports ("llvmpipe (Vulkan)").
    pub description: Arc<str>,
}

impl GpuContext {
    /// A device without any window: for offscreen rendering. Honours
    /// `WGPU_BACKEND` (e.g. `gl`) and `WGPU_ADAPTER_NAME`.
    pub fn headless() -> Result<GpuContext, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        Self::with_instance(instance, None)
    }

    /// A device that can present to `surface` (created from `instance`).
    pub fn with_instance(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<GpuContext, RenderError> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: surface,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let description: Arc<str> = format!("{} ({:?})", info.name, info.backend).into();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("tetralod"),
            required_features: wgpu::Features::empty(),
            // Whatever the adapter offers: big meshes need big buffers.
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(GpuContext {
            instance,
            adapter,
            device,
            queue,
            description,
        })
    }

    /// The MSAA sample count to use for `format`: 4 where supported, else 1.
    pub fn sample_count(&self, format: wgpu::TextureFormat) -> u32 {
        let flags = self.adapter.get_texture_format_features(format).flags;
        let depth = self
            .adapter
            .get_texture_format_features(crate::mesh_renderer::DEPTH_FORMAT)
            .flags;
        if flags.sample_count_supported(4) && depth.sample_count_supported(4) {
            4
        } else {
            1
        }
    }

    /// Block until the GPU has finished everything submitted so far.
    pub fn wait(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| RenderError::Gpu(e.to_string()))
    }
}
