//! The shader and its pipelines: camera.wgsl with the effects the camera turns on as override
//! constants, its bind groups (the frame uniform, the floor tiles, the caustic cells; the linear
//! scene for the lens pass), one scene pipeline per part of the scene, the lens pass, and the
//! passes that draw one frame.

use super::mesh::{Instance, MeshBuffers, Vertex};
use super::scene::Batches;
use super::textures::{Targets, DEPTH_FORMAT, OUTPUT_FORMAT};
use super::uniforms::FrameUniform;
use crate::scenario::CameraConfig;

const CAMERA_WGSL: &str = include_str!("../../../shaders/camera.wgsl");

/// The pipelines of one camera configuration and the bindings they share.
pub(super) struct Pipelines {
    /// Per part of the scene (camera.wgsl's `PART`): pool, deck, bodies.
    pub scene: [wgpu::RenderPipeline; 3],
    /// The lens pass: only with lens distortion.
    pub post: Option<wgpu::RenderPipeline>,
    /// Bind group 0: the frame uniform, the floor tiles and their sampler, the caustic cells.
    pub frame_bind_group: wgpu::BindGroup,
    /// Layout of the lens pass's bind group 1 (the linear scene and its sampler).
    pub post_layout: wgpu::BindGroupLayout,
    pub post_sampler: wgpu::Sampler,
    /// The [`FrameUniform`] buffer.
    pub frame_uniform: wgpu::Buffer,
}

/// The effects `config` turns on: each one is compiled into the shader or left out.
#[derive(Debug, Clone, Copy)]
struct Effects {
    caustics: bool,
    water: bool,
    glare: bool,
    noise: bool,
    /// Radial lens distortion: the scene goes to a linear texture and a lens pass resamples it.
    distorts: bool,
}

impl Effects {
    fn of(config: &CameraConfig) -> Self {
        Self {
            caustics: config.caustics_strength > 0.0,
            water: config.attenuation_per_m.iter().any(|&c| c > 0.0),
            glare: config.glare_strength > 0.0,
            noise: config.noise_std > 0.0,
            distorts: config.lens_k1 != 0.0 || config.lens_k2 != 0.0,
        }
    }

    /// camera.wgsl's override constants for the pipeline of scene part `part`.
    fn constants(self, part: usize) -> [(&'static str, f64); 6] {
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
        [
            ("PART", part as f64),
            ("CAUSTICS", flag(self.caustics)),
            ("WATER", flag(self.water)),
            ("GLARE", flag(self.glare)),
            ("NOISE", flag(self.noise)),
            ("DIRECT", flag(!self.distorts)),
        ]
    }
}

impl Pipelines {
    /// Builds the bindings and pipelines for `config`: the scene draws into `linear_format` when
    /// a lens pass follows, else straight into the camera image. `tiles` and `caustics` are the
    /// floor and caustic textures.
    pub fn new(
        device: &wgpu::Device,
        config: &CameraConfig,
        linear_format: wgpu::TextureFormat,
        tiles: &wgpu::TextureView,
        caustics: &wgpu::TextureView,
    ) -> Self {
        let tiles_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("tiles"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            address_mode_w: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let post_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("linear scene"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let frame_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame"),
            size: std::mem::size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[
                uniform_entry(0),
                texture_entry(1),
                sampler_entry(2),
                texture_entry(3),
            ],
        });
        let post_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("linear scene"),
            entries: &[texture_entry(0), sampler_entry(1)],
        });
        let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout: &frame_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: frame_uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(tiles),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&tiles_sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(caustics),
                },
            ],
        });

        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("camera.wgsl"),
            source: wgpu::ShaderSource::Wgsl(CAMERA_WGSL.into()),
        });
        let effects = Effects::of(config);
        let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&frame_layout)],
            immediate_size: 0,
        });
        let target = if effects.distorts {
            linear_format
        } else {
            OUTPUT_FORMAT
        };
        let scene_pipeline = |part: usize| {
            scene_pipeline(
                device,
                &module,
                &scene_layout,
                &effects.constants(part),
                target,
            )
        };
        // One pipeline per part of the scene: pool, deck, bodies.
        let scene = [scene_pipeline(0), scene_pipeline(1), scene_pipeline(2)];
        let post = effects.distorts.then(|| {
            post_pipeline(
                device,
                &module,
                &[&frame_layout, &post_layout],
                &effects.constants(0),
            )
        });
        Self {
            scene,
            post,
            frame_bind_group,
            post_layout,
            post_sampler,
            frame_uniform,
        }
    }

    /// Encodes one frame into `targets`: the scene pass (the instances of `batches`, `instances`
    /// of them, already in `meshes`' instance buffer), then the lens pass if there is one.
    pub fn encode_frame(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        meshes: &MeshBuffers,
        batches: &Batches,
        instances: usize,
    ) {
        let colour_attachment = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        {
            let target = targets
                .linear
                .as_ref()
                .map_or(&targets.output_view, |(view, _)| view);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[colour_attachment(target)],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &targets.depth_view,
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
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            pass.set_vertex_buffer(0, meshes.vertices.slice(..));
            if instances > 0 {
                pass.set_vertex_buffer(1, meshes.instances.slice(..));
            }
            pass.set_index_buffer(meshes.indices.slice(..), wgpu::IndexFormat::Uint32);
            let mut first_instance = 0u32;
            for (pipeline, by_mesh) in self.scene.iter().zip(&batches.0) {
                pass.set_pipeline(pipeline);
                for (kind, batch) in by_mesh.iter().enumerate() {
                    let n = batch.len() as u32;
                    if n > 0 {
                        let (first, count, base) = meshes.ranges[kind];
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
        if let (Some(pipeline), Some((_, bind_group))) = (&self.post, &targets.linear) {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("lens"),
                color_attachments: &[colour_attachment(&targets.output_view)],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            pass.set_bind_group(1, bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
    }
}

/// The scene pipeline of one part: meshes and their instances, depth-tested, into `target`.
fn scene_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    constants: &[(&str, f64)],
    target: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    let vertex_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
    let instance_attributes = wgpu::vertex_attr_array![
        2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
        6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4, 10 => Float32x4
    ];
    let options = wgpu::PipelineCompilationOptions {
        constants,
        ..Default::default()
    };
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("scene"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_scene"),
            compilation_options: options.clone(),
            buffers: &[
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &vertex_attributes,
                }),
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Instance>() as u64,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &instance_attributes,
                }),
            ],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some("fs_scene"),
            compilation_options: options.clone(),
            targets: &[Some(wgpu::ColorTargetState {
                format: target,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The lens pass: one full-screen triangle resampling the linear scene through the lens, then
/// finishing each pixel into the camera image (bind groups `layouts`: frame, linear scene).
fn post_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layouts: &[&wgpu::BindGroupLayout; 2],
    constants: &[(&str, f64)],
) -> wgpu::RenderPipeline {
    let options = wgpu::PipelineCompilationOptions {
        constants,
        ..Default::default()
    };
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("post"),
        bind_group_layouts: &[Some(layouts[0]), Some(layouts[1])],
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("post"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_post"),
            compilation_options: options.clone(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some("fs_post"),
            compilation_options: options.clone(),
            targets: &[Some(wgpu::ColorTargetState {
                format: OUTPUT_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: true },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn sampler_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}
