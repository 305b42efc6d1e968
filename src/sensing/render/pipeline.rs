//! The shader and its pipelines: camera.wgsl with the effects the camera turns on as override
//! constants, its bind groups (the frame uniform, the floor tiles, the caustic cells; the static
//! layer for the frame pass; the linear scene for the lens pass), the static layer's pipelines
//! (one per part), the frame's background and bodies, the lens pass, and the passes that draw
//! the static layer and one frame.

use super::mesh::{
    Instance, MeshBuffers, Vertex, PART_BODIES, PART_POOL, RASTERIZED, RAY_CAST, STATIC_PARTS,
};
use super::scene::Batches;
use super::textures::{Targets, DEPTH_FORMAT, LAYER_FORMAT, LENS_MAP_FORMAT, OUTPUT_FORMAT};
use super::uniforms::FrameUniform;
use crate::scenario::CameraConfig;

const CAMERA_WGSL: &str = include_str!("../../../shaders/camera.wgsl");

/// The pipelines of one camera configuration and the bindings they share.
pub(super) struct Pipelines {
    /// The static layer's pipelines, one per part of [`STATIC_PARTS`] (camera.wgsl's `PART`).
    pub bake: [wgpu::RenderPipeline; 3],
    /// The static layer as it is (`fs_static`), drawn once per pose into the image every
    /// frame starts from: finished (a pinhole lens) or its linear light (lens distortion).
    pub static_image: wgpu::RenderPipeline,
    /// The frame's water: around the floor (no caustics) and over the floor or the deep
    /// (caustics), inside the frame uniform's rectangles.
    pub walls: wgpu::RenderPipeline,
    pub floor: wgpu::RenderPipeline,
    /// The robots' legs and pods, obstacle posts.
    pub bodies: wgpu::RenderPipeline,
    /// The robots' shells and obstacle balls, ray cast.
    pub spheres: wgpu::RenderPipeline,
    /// The lens pass: only with lens distortion.
    pub post: Option<wgpu::RenderPipeline>,
    /// The lens map (drawn once per pose): only with lens distortion, on an adapter that can
    /// render its format.
    pub lens_map: Option<wgpu::RenderPipeline>,
    /// Bind group 0: the frame uniform, the floor tiles and their sampler, the caustic cells.
    pub frame_bind_group: wgpu::BindGroup,
    /// Layout of the lens pass's bind group 1 (the linear scene and its sampler).
    pub post_layout: wgpu::BindGroupLayout,
    pub post_sampler: wgpu::Sampler,
    /// Layout of bind group 2 (the static layer and its depth), read by the frame's draws.
    pub layer_layout: wgpu::BindGroupLayout,
    /// The [`FrameUniform`] buffer.
    pub frame_uniform: wgpu::Buffer,
}

/// The effects `config` turns on: each one is compiled into the shader or left out.
#[derive(Debug, Clone, Copy)]
struct Effects {
    caustics: bool,
    water: bool,
    glare: bool,
    /// Radial lens distortion: the scene goes to a linear texture and a lens pass resamples it.
    distorts: bool,
}

impl Effects {
    fn of(config: &CameraConfig) -> Self {
        Self {
            caustics: config.caustics_strength > 0.0,
            water: config.attenuation_per_m.iter().any(|&c| c > 0.0),
            glare: config.glare_strength > 0.0,
            distorts: config.lens_k1 != 0.0 || config.lens_k2 != 0.0,
        }
    }

    /// camera.wgsl's override constants for the pipeline of scene part `part`.
    fn constants(self, part: usize) -> [(&'static str, f64); 5] {
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
        [
            ("PART", part as f64),
            ("CAUSTICS", flag(self.caustics)),
            ("WATER", flag(self.water)),
            ("GLARE", flag(self.glare)),
            ("DIRECT", flag(!self.distorts)),
        ]
    }
}

/// How a scene pipeline draws: its entry points, colour format and depth use.
struct ScenePass<'a> {
    /// The vertex entry point: instanced meshes (`vs_scene`, `vs_impostor`), or none.
    vertex: &'a str,
    fragment: &'a str,
    target: wgpu::TextureFormat,
    /// The depth test, and whether it writes.
    depth: (wgpu::CompareFunction, bool),
}

/// Depth-tested as usual: nearer wins.
const NEARER: (wgpu::CompareFunction, bool) = (wgpu::CompareFunction::Less, true);
/// Everywhere, leaving the depth as it is.
const ANYWHERE: (wgpu::CompareFunction, bool) = (wgpu::CompareFunction::Always, false);

impl Pipelines {
    /// Builds the bindings and pipelines for `config`: the frame draws into `linear_format` when
    /// a lens pass follows, else straight into the camera image. `tiles` and `caustics` are the
    /// floor and caustic textures.
    pub fn new(
        device: &wgpu::Device,
        config: &CameraConfig,
        linear_format: wgpu::TextureFormat,
        lens_map_drawn: bool,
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
                texture_entry(1, true),
                sampler_entry(2),
                texture_entry(3, true),
            ],
        });
        let post_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("linear scene"),
            entries: &[
                texture_entry(0, true),
                sampler_entry(1),
                texture_entry(2, false),
            ],
        });
        let layer_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("static layer"),
            // The depth as an unfilterable float texture (depth in `.r`): GL has no texel
            // fetch of a depth texture.
            entries: &[texture_entry(0, false), texture_entry(1, false)],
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
        let layout = |label, groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: groups,
                immediate_size: 0,
            })
        };
        let bake_layout = layout("static layer", &[Some(&frame_layout)]);
        let frame_pass_layout = layout("frame", &[Some(&frame_layout), None, Some(&layer_layout)]);
        let target = if effects.distorts {
            linear_format
        } else {
            OUTPUT_FORMAT
        };
        let pipeline = |layout, part, pass: ScenePass<'_>, effects: Effects| {
            scene_pipeline(device, &module, layout, &effects.constants(part), &pass)
        };
        let pass = |vertex, fragment, target, depth| ScenePass {
            vertex,
            fragment,
            target,
            depth,
        };
        let bake = STATIC_PARTS.map(|part| {
            pipeline(
                &bake_layout,
                part,
                pass("vs_scene", "fs_bake", LAYER_FORMAT, NEARER),
                effects,
            )
        });
        let static_image = pipeline(
            &frame_pass_layout,
            PART_POOL,
            pass("vs_fullscreen", "fs_static", target, ANYWHERE),
            effects,
        );
        let water = pass("vs_water", "fs_water", target, ANYWHERE);
        let dry_walls = Effects {
            caustics: false,
            ..effects
        };
        let walls = pipeline(&frame_pass_layout, PART_POOL, water, dry_walls);
        let water = pass("vs_water", "fs_water", target, ANYWHERE);
        let floor = pipeline(&frame_pass_layout, PART_POOL, water, effects);
        let bodies = pipeline(
            &frame_pass_layout,
            PART_BODIES,
            pass("vs_scene", "fs_scene", target, NEARER),
            effects,
        );
        let spheres = pipeline(
            &frame_pass_layout,
            PART_BODIES,
            pass("vs_impostor", "fs_impostor", target, NEARER),
            effects,
        );
        let constants = effects.constants(PART_POOL);
        let post = effects.distorts.then(|| {
            fullscreen_pipeline(
                device,
                &module,
                &[&frame_layout, &post_layout],
                ("fs_post", OUTPUT_FORMAT),
                &constants,
            )
        });
        // Where the adapter cannot render the map's format (GL), the CPU computes it.
        let lens_map = (effects.distorts && lens_map_drawn).then(|| {
            fullscreen_pipeline(
                device,
                &module,
                &[&frame_layout],
                ("fs_lens_map", LENS_MAP_FORMAT),
                &constants,
            )
        });
        Self {
            bake,
            static_image,
            walls,
            floor,
            bodies,
            spheres,
            post,
            lens_map,
            frame_bind_group,
            post_layout,
            post_sampler,
            layer_layout,
            frame_uniform,
        }
    }

    /// Encodes the static layer into `targets`: the instances of the static parts of `batches`,
    /// already in `meshes`' instance buffer (in `batches`' order); then the image every frame
    /// starts from and, with lens distortion, the lens map.
    pub fn encode_bake(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        meshes: &MeshBuffers,
        batches: &Batches,
    ) {
        {
            // Alpha −2: nothing static seen there (drawn black, as the sky beyond the scene).
            let nothing = wgpu::Color {
                r: 0.0,
                g: 0.0,
                b: 0.0,
                a: -2.0,
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("static layer"),
                color_attachments: &[colour_attachment(&targets.layer_view, Some(nothing))],
                depth_stencil_attachment: depth_attachment(
                    &targets.layer_depth_view,
                    true,
                    wgpu::StoreOp::Store,
                ),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            meshes.bind(&mut pass);
            for (pipeline, part) in self.bake.iter().zip(STATIC_PARTS) {
                pass.set_pipeline(pipeline);
                meshes.draw_part(&mut pass, batches, part, &RASTERIZED);
            }
        }
        {
            let finished = targets.finished_view();
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("static layer finished"),
                color_attachments: &[colour_attachment(finished, Some(wgpu::Color::BLACK))],
                depth_stencil_attachment: depth_attachment(
                    &targets.depth_view,
                    true,
                    wgpu::StoreOp::Discard,
                ),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            pass.set_bind_group(2, &targets.layer_bind_group, &[]);
            pass.set_pipeline(&self.static_image);
            pass.draw(0..3, 0..1);
        }
        if let (Some(pipeline), Some(lens)) = (&self.lens_map, &targets.linear) {
            self.encode_fullscreen(encoder, "lens map", &lens.map_view, pipeline, None);
        }
    }

    /// Encodes one frame into `targets`: from the static layer's image (finished, or its
    /// linear light), the water with this frame's glare and caustics, the bodies of `batches`
    /// (instances already in `meshes`' buffer), then the lens pass if there is one.
    pub fn encode_frame(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        meshes: &MeshBuffers,
        batches: &Batches,
    ) {
        targets.encode_start(encoder);
        {
            let target = targets
                .linear
                .as_ref()
                .map_or(&targets.output_view, |l| &l.view);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("frame"),
                color_attachments: &[colour_attachment(target, None)],
                depth_stencil_attachment: depth_attachment(
                    &targets.depth_view,
                    true,
                    wgpu::StoreOp::Discard,
                ),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            pass.set_bind_group(2, &targets.layer_bind_group, &[]);
            // The floor's rectangle (6 vertices), then the strips around it (24).
            pass.set_pipeline(&self.floor);
            pass.draw(0..6, 0..1);
            pass.set_pipeline(&self.walls);
            pass.draw(6..30, 0..1);
            meshes.bind(&mut pass);
            pass.set_pipeline(&self.bodies);
            meshes.draw_part(&mut pass, batches, PART_BODIES, &RASTERIZED);
            pass.set_pipeline(&self.spheres);
            meshes.draw_part(&mut pass, batches, PART_BODIES, &RAY_CAST);
        }
        if let (Some(pipeline), Some(lens)) = (&self.post, &targets.linear) {
            let lens = Some(&lens.bind_group);
            self.encode_fullscreen(encoder, "lens", &targets.output_view, pipeline, lens);
        }
    }

    /// Encodes one full-screen triangle of `pipeline` into `target` (cleared first), with the
    /// frame's bind group and, as group 1, `group1`.
    fn encode_fullscreen(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        target: &wgpu::TextureView,
        pipeline: &wgpu::RenderPipeline,
        group1: Option<&wgpu::BindGroup>,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(label),
            color_attachments: &[colour_attachment(target, Some(wgpu::Color::BLACK))],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.frame_bind_group, &[]);
        if let Some(group) = group1 {
            pass.set_bind_group(1, group, &[]);
        }
        pass.draw(0..3, 0..1);
    }
}

/// A depth attachment, cleared to the far plane or loaded as it is.
fn depth_attachment(
    view: &wgpu::TextureView,
    clear: bool,
    store: wgpu::StoreOp,
) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    Some(wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations {
            load: if clear {
                wgpu::LoadOp::Clear(1.0)
            } else {
                wgpu::LoadOp::Load
            },
            store,
        }),
        stencil_ops: None,
    })
}

/// A colour attachment cleared to `clear` (else loaded as it is) and stored.
fn colour_attachment(
    view: &wgpu::TextureView,
    clear: Option<wgpu::Color>,
) -> Option<wgpu::RenderPassColorAttachment<'_>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
            store: wgpu::StoreOp::Store,
        },
    })
}

/// A scene pipeline of one part, drawing as `pass` says.
fn scene_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    constants: &[(&str, f64)],
    pass: &ScenePass<'_>,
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
    let buffers = [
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
    ];
    let buffers: &[_] = if matches!(pass.vertex, "vs_scene" | "vs_impostor") {
        &buffers
    } else {
        &[]
    };
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(pass.fragment),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(pass.vertex),
            compilation_options: options.clone(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(pass.depth.1),
            depth_compare: Some(pass.depth.0),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(pass.fragment),
            compilation_options: options.clone(),
            targets: &[Some(wgpu::ColorTargetState {
                format: pass.target,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// One full-screen triangle drawn by `fragment` into `format` (bind groups `layouts`): the
/// lens pass (resampling the linear scene through the lens, then finishing each pixel into the
/// camera image) and the lens map.
fn fullscreen_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layouts: &[&wgpu::BindGroupLayout],
    (fragment, format): (&str, wgpu::TextureFormat),
    constants: &[(&str, f64)],
) -> wgpu::RenderPipeline {
    let options = wgpu::PipelineCompilationOptions {
        constants,
        ..Default::default()
    };
    let groups: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().map(|l| Some(*l)).collect();
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(fragment),
        bind_group_layouts: &groups,
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(fragment),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_fullscreen"),
            compilation_options: options.clone(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fragment),
            compilation_options: options.clone(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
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

fn texture_entry(binding: u32, filterable: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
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
