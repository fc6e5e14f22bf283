//! The interactive window: winit events → controls, the viewer state's
//! loop each frame, the mesh through `tetralod-render` and the HUD through
//! egui, presented to the window's surface.

use super::hud;
use super::state::Mode;
use super::state::{Action, ViewerState};
use std::collections::HashSet;
use std::sync::Arc;
use std::time::Instant;
use tetralod::{Error, Mesh, Result};
use tetralod_render::mesh_renderer::{MeshRenderer, RenderOptions, DEPTH_FORMAT};
use tetralod_render::wgpu;
use tetralod_render::GpuContext;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, KeyCode, NamedKey, PhysicalKey};
use winit::window::{Window, WindowId};

pub fn run(state: ViewerState, options: RenderOptions) -> Result<()> {
    let event_loop = EventLoop::new().map_err(|e| {
        Error::invalid(format!(
            "cannot open a window ({e}); is a display (DISPLAY/WAYLAND_DISPLAY) available?"
        ))
    })?;
    let mut app = App {
        state,
        options,
        gfx: None,
        failure: None,
        keys: HashSet::new(),
        dragging: false,
        cursor: None,
        last_tick: Instant::now(),
        dirty: true,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| Error::invalid(format!("the window's event loop failed: {e}")))?;
    match app.failure {
        Some(e) => Err(Error::invalid(e)),
        None => Ok(()),
    }
}

struct App {
    state: ViewerState,
    options: RenderOptions,
    gfx: Option<Graphics>,
    failure: Option<String>,
    keys: HashSet<KeyCode>,
    dragging: bool,
    cursor: Option<(f64, f64)>,
    last_tick: Instant,
    /// Something (input, resize) asks for a new frame.
    dirty: bool,
}

/// Everything tied to the window's surface.
struct Graphics {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: GpuContext,
    renderer: MeshRenderer,
    targets: Targets,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    hud_enabled: bool,
    /// The mesh (and overlay setting) on the GPU now.
    uploaded: Option<(Arc<Mesh>, bool)>,
}

struct Targets {
    msaa: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
}

impl Targets {
    fn new(ctx: &GpuContext, config: &wgpu::SurfaceConfiguration, samples: u32) -> Targets {
        let make = |format, label| {
            ctx.device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width: config.width,
                        height: config.height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: samples,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        Targets {
            msaa: (samples > 1).then(|| make(config.format, "msaa colour")),
            depth: make(DEPTH_FORMAT, "depth"),
        }
    }
}

impl Graphics {
    fn new(event_loop: &ActiveEventLoop) -> std::result::Result<Graphics, String> {
        let attributes = Window::default_attributes()
            .with_title("tetralod")
            .with_inner_size(winit::dpi::LogicalSize::new(1280.0, 720.0));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| format!("cannot create a window: {e}"))?,
        );
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
                Box::new(event_loop.owned_display_handle()),
            ));
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| format!("cannot draw into the window: {e}"))?;
        let ctx = GpuContext::with_instance(instance, Some(&surface)).map_err(|e| e.to_string())?;
        let size = window.inner_size();
        let caps = surface.get_capabilities(&ctx.adapter);
        // A linear (non-sRGB) format shows the shaded values as the PNGs
        // and the CPU ray caster do.
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or("the window's surface offers no format")?;
        let mut config = surface
            .get_default_config(&ctx.adapter, size.width.max(1), size.height.max(1))
            .ok_or("the adapter cannot present to this window")?;
        config.format = format;
        config.present_mode = wgpu::PresentMode::AutoVsync;
        surface.configure(&ctx.device, &config);
        let samples = ctx.sample_count(format);
        let renderer = MeshRenderer::new(&ctx, format, samples);
        let targets = Targets::new(&ctx, &config, samples);
        let egui_ctx = egui::Context::default();
        let hud_enabled = match hud::load_fonts(&egui_ctx) {
            Ok(()) => true,
            Err(e) => {
                eprintln!("tetralod view: {e}; the HUD is off");
                false
            }
        };
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(ctx.device.limits().max_texture_dimension_2d as usize),
        );
        let egui_renderer = egui_wgpu::Renderer::new(&ctx.device, format, Default::default());
        eprintln!(
            "tetralod view: drawing with {} ({samples}× MSAA)",
            ctx.description
        );
        Ok(Graphics {
            window,
            surface,
            config,
            ctx,
            renderer,
            targets,
            egui_ctx,
            egui_state,
            egui_renderer,
            hud_enabled,
            uploaded: None,
        })
    }

    fn resize(&mut self, width: u32, height: u32) {
        if width == 0 || height == 0 {
            return;
        }
        self.config.width = width;
        self.config.height = height;
        self.surface.configure(&self.ctx.device, &self.config);
        self.targets = Targets::new(&self.ctx, &self.config, self.renderer.sample_count);
    }

    /// Draws one frame; returns the actions the HUD asked for.
    fn draw(&mut self, state: &ViewerState, options: &RenderOptions) -> Vec<Action> {
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.ctx.device, &self.config);
                return Vec::new();
            }
            _ => return Vec::new(),
        };
        let options = RenderOptions {
            wireframe: state.wireframe,
            ..*options
        };
        let fresh = match &self.uploaded {
            Some((m, w)) => !Arc::ptr_eq(m, &state.mesh) || *w != options.wireframe,
            None => true,
        };
        if fresh {
            self.renderer.upload(&self.ctx, &state.mesh, &options);
            self.uploaded = Some((state.mesh.clone(), options.wireframe));
        }
        // The mesh is drawn with the camera it was made for only when the
        // view is not moving; otherwise with the current camera, so motion
        // stays smooth while refinement catches up.
        if let Some(camera) = state.camera() {
            self.renderer.set_camera(&self.ctx, &camera, &options);
        }
        let view = frame.texture.create_view(&Default::default());
        let mut encoder = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        match &self.targets.msaa {
            Some(msaa) => self.renderer.encode_pass(
                &mut encoder,
                msaa,
                Some(&view),
                &self.targets.depth,
                &options,
            ),
            None => {
                self.renderer
                    .encode_pass(&mut encoder, &view, None, &self.targets.depth, &options)
            }
        }
        let mut actions = Vec::new();
        if self.hud_enabled {
            actions = self.draw_hud(&mut encoder, &view, state);
        }
        self.ctx.queue.submit([encoder.finish()]);
        self.window.pre_present_notify();
        self.ctx.queue.present(frame);
        actions
    }

    fn draw_hud(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        state: &ViewerState,
    ) -> Vec<Action> {
        let raw = self.egui_state.take_egui_input(&self.window);
        let mut actions = Vec::new();
        let output = self
            .egui_ctx
            .run_pass(raw, |ctx| actions = hud::draw(ctx, state));
        self.egui_state
            .handle_platform_output(&self.window, output.platform_output);
        let primitives = self
            .egui_ctx
            .tessellate(output.shapes, output.pixels_per_point);
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [self.config.width, self.config.height],
            pixels_per_point: output.pixels_per_point,
        };
        let mut textures = output.textures_delta;
        for (id, deltas) in textures.set.drain() {
            for delta in &deltas {
                self.egui_renderer
                    .update_texture(&self.ctx.device, &self.ctx.queue, id, delta);
            }
        }
        let extra = self.egui_renderer.update_buffers(
            &self.ctx.device,
            &self.ctx.queue,
            encoder,
            &primitives,
            &screen,
        );
        self.ctx.queue.submit(extra);
        {
            let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("hud"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                ..Default::default()
            });
            self.egui_renderer
                .render(&mut pass.forget_lifetime(), &primitives, &screen);
        }
        for id in textures.free.drain() {
            self.egui_renderer.free_texture(&id);
        }
        actions
    }
}

impl App {
    fn key(
        &mut self,
        code: Option<KeyCode>,
        key: &Key,
        pressed: bool,
        event_loop: &ActiveEventLoop,
    ) {
        if let Some(code) = code {
            if pressed {
                self.keys.insert(code);
            } else {
                self.keys.remove(&code);
            }
        }
        if !pressed {
            return;
        }
        let p = self.state.params;
        let span = self.state.info.map_or(1.0, |i| {
            (i.value_range.1 - i.value_range.0).max(f32::MIN_POSITIVE)
        });
        let action = match key {
            Key::Named(NamedKey::Escape) => {
                event_loop.exit();
                None
            }
            Key::Named(NamedKey::Tab) => self.state.controller.map(|c| {
                Action::Mode(if c.mode == Mode::Orbit {
                    Mode::Fly
                } else {
                    Mode::Orbit
                })
            }),
            Key::Character(s) => match s.as_str() {
                "[" => Some(Action::Tau(p.tau / 1.5)),
                "]" => Some(Action::Tau((p.tau * 1.5).max(0.25))),
                "+" | "=" => Some(Action::Iso(p.iso + span * 0.01)),
                "-" => Some(Action::Iso(p.iso - span * 0.01)),
                "f" | "F" => Some(Action::Wireframe(!self.state.wireframe)),
                _ => None,
            },
            _ => None,
        };
        if let Some(a) = action {
            self.state.apply(a);
        }
    }

    /// Held WASD/QE keys as (forward, right, up).
    fn fly_axes(&self) -> [f64; 3] {
        let axis = |plus, minus| {
            self.keys.contains(&plus) as i32 as f64 - self.keys.contains(&minus) as i32 as f64
        };
        [
            axis(KeyCode::KeyW, KeyCode::KeyS),
            axis(KeyCode::KeyD, KeyCode::KeyA),
            axis(KeyCode::KeyE, KeyCode::KeyQ),
        ]
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match Graphics::new(event_loop) {
            Ok(g) => {
                let size = g.window.inner_size();
                self.state.size = (size.width.max(1), size.height.max(1));
                self.gfx = Some(g);
            }
            Err(e) => {
                self.failure = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let axes = self.fly_axes();
        let Some(gfx) = self.gfx.as_mut() else {
            return;
        };
        let consumed =
            gfx.hud_enabled && gfx.egui_state.on_window_event(&gfx.window, &event).consumed;
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                gfx.resize(size.width, size.height);
                self.state.size = (size.width.max(1), size.height.max(1));
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = state == ElementState::Pressed && !consumed;
            }
            WindowEvent::CursorMoved { position, .. } => {
                let now = (position.x, position.y);
                if let (true, Some(last)) = (self.dragging, self.cursor) {
                    self.state
                        .apply(Action::Drag([now.0 - last.0, now.1 - last.1]));
                }
                self.cursor = Some(now);
            }
            WindowEvent::MouseWheel { delta, .. } if !consumed => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y as f64,
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                self.state.apply(Action::Zoom(steps));
            }
            WindowEvent::KeyboardInput { event, .. } if !consumed => {
                let code = match event.physical_key {
                    PhysicalKey::Code(c) => Some(c),
                    PhysicalKey::Unidentified(_) => None,
                };
                let pressed = event.state == ElementState::Pressed;
                self.key(code, &event.logical_key, pressed, event_loop);
            }
            WindowEvent::RedrawRequested => {
                let now = Instant::now();
                let dt = (now - self.last_tick).as_secs_f64().min(0.1);
                self.last_tick = now;
                if axes != [0.0; 3] {
                    if let Some(c) = self.state.controller.as_mut() {
                        c.fly_keys(axes, dt);
                    }
                }
                let actions = gfx.draw(&self.state, &self.options);
                self.state.frame_drawn();
                for a in actions {
                    self.state.apply(a);
                }
            }
            _ => {}
        }
    }

    /// Frames are drawn only when something changed: input, a new mesh
    /// from the worker, or held fly keys. On a software rasteriser an idle
    /// redraw loop would take the CPU the refinement needs.
    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        let fresh = self.state.step();
        let flying = self.fly_axes() != [0.0; 3];
        if let Some(g) = &self.gfx {
            if fresh || self.dirty || flying {
                g.window.request_redraw();
                self.dirty = false;
            }
        }
        // Wake up now and then to collect the worker's meshes.
        event_loop.set_control_flow(ControlFlow::WaitUntil(
            Instant::now() + std::time::Duration::from_millis(20),
        ));
    }
}
