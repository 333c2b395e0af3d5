//! The headless wgpu renderer: an offscreen MSAA colour target resolved into a texture that is
//! read back through one helper ([`readback`]). No window, no surface.
//!
//! Adapter choice: `BEAMTWIN_WGPU_BACKEND` (or the `backend` argument) = `auto` (default: any
//! real GPU first, then a CPU adapter such as Mesa's lavapipe), `vulkan`, `gl`, `metal`,
//! `dx12`. With no adapter the error says what to install.

use glam::Mat4;
use wgpu::util::DeviceExt;

use crate::error::{input, RenderError};
use crate::image::RgbaImage;
use crate::scene::{colour, Vertex};

/// Samples per pixel of the colour target (4× MSAA works on llvmpipe/lavapipe).
pub const MSAA_SAMPLES: u32 = 4;
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

const SHADER: &str = r#"
struct Camera { view_proj: mat4x4<f32>, light: vec4<f32> };
@group(0) @binding(0) var<uniform> cam: Camera;

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) colour: vec4<f32>,
};

@vertex
fn vs(@location(0) p: vec3<f32>, @location(1) n: vec3<f32>, @location(2) c: vec4<f32>) -> VsOut {
    var o: VsOut;
    o.pos = cam.view_proj * vec4<f32>(p, 1.0);
    o.normal = n;
    o.colour = c;
    return o;
}

@fragment
fn fs(i: VsOut) -> @location(0) vec4<f32> {
    let l = normalize(cam.light.xyz);
    let d = abs(dot(normalize(i.normal), l));
    let shade = mix(1.0, 0.45 + 0.55 * d, i.colour.w);
    return vec4<f32>(i.colour.rgb * shade, 1.0);
}
"#;

/// Which wgpu backends to try.
pub fn backends_from(name: &str) -> Result<wgpu::Backends, RenderError> {
    Ok(match name {
        "" | "auto" => wgpu::Backends::all(),
        "vulkan" => wgpu::Backends::VULKAN,
        "gl" | "opengl" => wgpu::Backends::GL,
        "metal" => wgpu::Backends::METAL,
        "dx12" => wgpu::Backends::DX12,
        other => {
            return Err(input(
                "BEAMTWIN_WGPU_BACKEND",
                format!("`{other}`: use auto, vulkan, gl, metal or dx12"),
            ))
        }
    })
}

/// The adapter in use, for reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterReport {
    /// Adapter name (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)").
    pub name: String,
    /// Backend (Vulkan, Gl, …).
    pub backend: String,
    /// Device type (DiscreteGpu, Cpu, …).
    pub device_type: String,
}

/// An offscreen renderer at a fixed size.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniform: wgpu::Buffer,
    msaa: wgpu::TextureView,
    depth: wgpu::TextureView,
    resolve: wgpu::Texture,
    readback: wgpu::Buffer,
    width: u32,
    height: u32,
    adapter: AdapterReport,
}

/// Bytes per row of a texture copy: 4·width rounded up to wgpu's 256-byte alignment.
pub fn padded_bytes_per_row(width: u32) -> u32 {
    let unpadded = 4 * width;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    unpadded.div_ceil(align) * align
}

/// Strip the row padding of a texture copy: the one readback helper.
pub fn readback(padded: &[u8], width: u32, height: u32) -> Vec<u8> {
    let stride = padded_bytes_per_row(width) as usize;
    let row = 4 * width as usize;
    let mut out = Vec::with_capacity(row * height as usize);
    for y in 0..height as usize {
        out.extend_from_slice(&padded[y * stride..y * stride + row]);
    }
    out
}

impl Renderer {
    /// Open an adapter (`backend`: see the module docs; `None` reads `BEAMTWIN_WGPU_BACKEND`)
    /// and build the offscreen targets for `width` × `height`.
    pub fn new(width: u32, height: u32, backend: Option<&str>) -> Result<Self, RenderError> {
        if width == 0 || height == 0 || width > 8192 || height > 8192 {
            return Err(input(
                "size",
                format!("{width}x{height}: each side must be 1..=8192"),
            ));
        }
        let name = match backend {
            Some(b) => b.to_string(),
            None => std::env::var("BEAMTWIN_WGPU_BACKEND").unwrap_or_default(),
        };
        let backends = backends_from(&name)?;
        // `auto`: the native APIs first (Vulkan, Metal, DX12; lavapipe counts), GL only if none.
        let tries = if backends == wgpu::Backends::all() {
            vec![wgpu::Backends::PRIMARY, wgpu::Backends::GL]
        } else {
            vec![backends]
        };
        let mut last_err = String::new();
        let mut found = None;
        for b in tries {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = b;
            let instance = wgpu::Instance::new(desc);
            match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: None,
                apply_limit_buckets: false,
            })) {
                Ok(a) => {
                    found = Some(a);
                    break;
                }
                Err(e) => last_err = e.to_string(),
            }
        }
        let adapter = found.ok_or_else(|| RenderError::NoAdapter {
            backend: if name.is_empty() {
                "auto".into()
            } else {
                name.clone()
            },
            message: last_err,
        })?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("beamtwin"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("beam"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: 80,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("beam"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("beam"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attrs,
                })],
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: MSAA_SAMPLES,
                mask: !0,
                alpha_to_coverage_enabled: false,
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let tex = |label, samples, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let attachment = |label, format| {
            tex(
                label,
                MSAA_SAMPLES,
                format,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        };
        let (msaa, depth) = (attachment("msaa", FORMAT), attachment("depth", DEPTH));
        let resolve = tex(
            "resolve",
            1,
            FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_bytes_per_row(width) * height) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Renderer {
            device,
            queue,
            pipeline,
            bind_group,
            uniform,
            msaa,
            depth,
            resolve,
            readback,
            width,
            height,
            adapter: AdapterReport {
                name: info.name,
                backend: format!("{:?}", info.backend),
                device_type: format!("{:?}", info.device_type),
            },
        })
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterReport {
        &self.adapter
    }

    /// Target size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Draw a mesh with a view-projection and read the frame back.
    pub fn draw(
        &mut self,
        vertices: &[Vertex],
        indices: &[u32],
        view_proj: &Mat4,
    ) -> Result<RgbaImage, RenderError> {
        let mut u = [0f32; 20];
        u[..16].copy_from_slice(&view_proj.to_cols_array());
        u[16..19].copy_from_slice(&[0.3, -0.6, 0.75]);
        self.queue
            .write_buffer(&self.uniform, 0, bytemuck::cast_slice(&u));
        let flat: Vec<f32> = vertices.iter().flatten().copied().collect();
        let vb = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vertices"),
                contents: bytemuck::cast_slice(if flat.is_empty() { &[0f32; 10] } else { &flat }),
                usage: wgpu::BufferUsages::VERTEX,
            });
        let ib = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("indices"),
                contents: bytemuck::cast_slice(if indices.is_empty() {
                    &[0u32; 3]
                } else {
                    indices
                }),
                usage: wgpu::BufferUsages::INDEX,
            });
        let bg = colour::BACKGROUND;
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        {
            let resolve_view = self.resolve.create_view(&Default::default());
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("beam"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.msaa,
                    depth_slice: None,
                    resolve_target: Some(&resolve_view),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: bg[0] as f64,
                            g: bg[1] as f64,
                            b: bg[2] as f64,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Discard,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if !indices.is_empty() {
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.set_vertex_buffer(0, vb.slice(..));
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..indices.len() as u32, 0, 0..1);
            }
        }
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_bytes_per_row(self.width)),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([enc.finish()]);
        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Device(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Device(e.to_string()))?
            .map_err(|e| RenderError::Device(e.to_string()))?;
        let data = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Device(e.to_string()))?;
            readback(&view, self.width, self.height)
        };
        self.readback.unmap();
        Ok(RgbaImage {
            width: self.width,
            height: self.height,
            data,
        })
    }
}
