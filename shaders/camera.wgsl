// The UAV camera (SPEC §7), one module.
//
// Static layer, drawn once per camera pose (vs_scene + fs_bake): what does not change from
// frame to frame under a fixed camera — the pool floor and walls (tiles, lane lines), the dry
// deck, the deep below open water — in linear light, with Beer–Lambert attenuation per channel
// along the light (down) and the line of sight (up) and the water's veiling light, but without
// the caustics; with its depth buffer. With a pinhole lens fs_static also finishes it once
// (tone mapping, sRGB) into the image every frame starts from.
// Each frame starts from the static layer's finished image; the water (vs_water + fs_water,
// inside screen rectangles that hold the pool, or everywhere in open water) gets this frame's
// glare on the wavy surface and, on the floor, its animated caustics; then the robots and
// obstacles are drawn over it (hidden where the static layer is nearer; legs and posts as
// meshes, shells and balls ray cast per pixel: vs_impostor + fs_impostor) with the same
// lighting.
// With lens distortion the frame is drawn in linear light (from the static layer's linear
// image, drawn once per pose by fs_static, then the same draws) and fs_post resamples it
// through the radial distortion (the lens map, drawn once per pose by fs_lens_map) before
// finishing.
// Sensor noise is added on the CPU as the image is read back (seeded, per frame).
//
// Effects and the part of the scene a pipeline draws switch with pipeline-overridable
// constants, so a software rasterizer (llvmpipe runs both sides of every branch) pays only for
// what a fragment needs.

// 0: pool floor and walls (tiles, lane lines); 1: the dry deck; 2: bodies; 3: the deep below
// open water.
override PART: u32 = 0u;
override CAUSTICS: bool = true;
override WATER: bool = true;
override GLARE: bool = true;
// true: the frame is finished as drawn; false: it is drawn in linear light for fs_post.
override DIRECT: bool = true;

struct Frame {
    // World → clip, built from CameraModel (pixel_from_world's pinhole in wgpu's NDC).
    clip_from_world: mat4x4<f32>,
    // Columns of the camera's rotation world_from_camera (xyz).
    rot0: vec4<f32>,
    rot1: vec4<f32>,
    rot2: vec4<f32>,
    // xyz: centre of projection, m.
    camera_pos: vec4<f32>,
    // x: focal length, px; yz: principal point, px; w: unused.
    intrinsics: vec4<f32>,
    // x: k1; y: k2; zw: image size, px.
    lens: vec4<f32>,
    // xyz: unit vector toward the sun; w: sun irradiance.
    sun: vec4<f32>,
    // rgb: Beer–Lambert coefficient per channel, 1/m; w: sky (ambient) irradiance.
    attenuation: vec4<f32>,
    // rgb: veiling (in-scattered) light of the water; w: glare strength.
    water: vec4<f32>,
    // x: strength; y: 1 / cell size, 1/m; z: phase, rad; w: seed salt (an integer < 2^24).
    caustics: vec4<f32>,
    // x: length, y: width, z: depth, m; w: 1 for a pool, 0 for open water.
    pool: vec4<f32>,
    // x: refractive index of the water (1: straight rays); y: tile texture period, m; zw: caustic offset, m.
    misc: vec4<f32>,
    // Surface waves: xy wave vector, rad/m; zw: slope amplitude along it (the wave vector's
    // direction times the slope).
    wave0: vec4<f32>,
    wave1: vec4<f32>,
    wave2: vec4<f32>,
    // xyz: the three waves' phases now, rad.
    wave_phase: vec4<f32>,
    // x: depth of the static layer's floor (the pool's, or the deep's), m; y: the share of an
    // upward-facing surface's light that the sun gives, sun / (sky + sun).
    floor: vec4<f32>,
    // Screen rectangles (NDC x0, y0, x1, y1) that hold all the floor (or the deep) shows, and
    // all the pool and its walls show: the frame's water is drawn inside them.
    floor_rect: vec4<f32>,
    pool_rect: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var tiles: texture_2d<f32>;
@group(0) @binding(2) var tiles_sampler: sampler;
// Distance to the nearest caustic line, in cells ×2 (a tileable cellular pattern, seeded).
@group(0) @binding(3) var caustic_cells: texture_2d<f32>;
// fs_post only: the scene pass's linear light and its (clamping, bilinear) sampler.
@group(1) @binding(0) var scene: texture_2d<f32>;
@group(1) @binding(1) var scene_sampler: sampler;
// fs_post only: the lens map (fs_lens_map's output).
@group(1) @binding(2) var lens_map: texture_2d<f32>;
// The frame's draws: the static layer (fs_bake's output) and its depth, bound as an
// unfilterable float texture (depth in .r): GLSL has no texelFetch of a depth texture, so a
// `texture_depth_2d` would not build on GL (llvmpipe).
@group(2) @binding(0) var layer: texture_2d<f32>;
@group(2) @binding(1) var layer_depth: texture_2d<f32>;

const PART_POOL: u32 = 0u;
const PART_DRY: u32 = 1u;
const PART_BODIES: u32 = 2u;
const PART_DEEP: u32 = 3u;
const MATERIAL_SHELL: u32 = 2u;
const MATERIAL_OBSTACLE: u32 = 4u;
// Cells per side of the caustic texture.
const CAUSTIC_CELLS: f32 = 8.0;

// ---------------------------------------------------------------------------------------------
// Finish: glare, tone mapping, sRGB.

// Identity up to 0.8, then a soft (rational) shoulder toward 1, so bright caustics and glare
// do not clip hard.
fn tone(c: vec3<f32>) -> vec3<f32> {
    let knee = 0.8;
    let over = max(c - knee, vec3<f32>(0.0));
    let soft = knee + (1.0 - knee) * over / (over + (1.0 - knee));
    return select(c, soft, c > vec3<f32>(knee));
}

fn wave_slope(w: vec4<f32>, phase: f32, xy: vec2<f32>) -> vec2<f32> {
    return w.zw * cos(dot(w.xy, xy) + phase);
}

// The world direction of the camera ray through normalised (undistorted) image point xu.
fn ray(xu: vec2<f32>) -> vec3<f32> {
    return normalize(frame.rot0.xyz * xu.x + frame.rot1.xyz * xu.y + frame.rot2.xyz);
}

// The sun reflected by the wavy surface where the ray through normalised image point xu meets
// the water (a soft sheen plus sharper glitter).
fn glare(xu: vec2<f32>) -> f32 {
    let dir = ray(xu);
    let cam = frame.camera_pos;
    let down = min(dir.z, -1e-3);
    let hit = cam.xy + dir.xy * (max(cam.z, 0.0) / -down);
    let in_pool = all(hit >= vec2<f32>(0.0)) && all(hit <= frame.pool.xy);
    let over_water = select(1.0, select(0.0, 1.0, in_pool), frame.pool.w > 0.5)
        * select(0.0, 1.0, dir.z < -1e-3 && cam.z > 0.0);
    let phase = frame.wave_phase;
    let slope = wave_slope(frame.wave0, phase.x, hit) + wave_slope(frame.wave1, phase.y, hit)
        + wave_slope(frame.wave2, phase.z, hit);
    let n = normalize(vec3<f32>(-slope, 1.0));
    let c = max(dot(reflect(dir, n), frame.sun.xyz), 0.0);
    let c2 = c * c;
    let c4 = c2 * c2;
    let c16 = c4 * c4 * c4 * c4;
    let c64 = c16 * c16 * c16 * c16;
    let c256 = c64 * c64 * c64 * c64;
    return frame.water.w * over_water * (0.35 * c64 + 0.65 * c256 * c256 * c256);
}

// Linear → sRGB transfer (IEC 61966-2-1) to within 0.4 grey levels: its linear toe, then a
// blend of x^(1/2), x^(1/4), x^(1/8) fitted to the power curve (square roots are cheap on a
// software rasterizer; pow, and llvmpipe's own sRGB target encoding, are not).
fn srgb(c: vec3<f32>) -> vec3<f32> {
    let s1 = sqrt(c);
    let s2 = sqrt(s1);
    let s3 = sqrt(s2);
    let curve = 0.585122381 * s1 + 0.783140355 * s2 - 0.368262736 * s3;
    return select(curve, 12.92 * c, c <= vec3<f32>(0.0031308));
}

// Linear light → the camera's sRGB value (before sensor noise), the ray through normalised
// image point `xu` (the glare, where `over_water`).
fn finish(linear: vec3<f32>, xu: vec2<f32>, over_water: bool) -> vec4<f32> {
    var colour = linear;
    if GLARE && over_water {
        colour += vec3<f32>(glare(xu));
    }
    return vec4<f32>(srgb(clamp(tone(colour), vec3<f32>(0.0), vec3<f32>(1.0))), 1.0);
}

// ---------------------------------------------------------------------------------------------
// Scene pass.

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Per instance: world_from_local (columns), its inverse transpose (columns), colours.
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) n0: vec4<f32>,
    @location(7) n1: vec4<f32>,
    @location(8) n2: vec4<f32>,
    // rgb: linear albedo; w: material id.
    @location(9) albedo: vec4<f32>,
    // rgb: linear marker colour (robot shells).
    @location(10) marker: vec4<f32>,
};

struct VertexOut {
        @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) local: vec3<f32>,
    // Constant per instance: flat (no interpolation cost).
    @location(3) @interpolate(flat, either) albedo: vec4<f32>,
    @location(4) @interpolate(flat, either) marker: vec4<f32>,
};

// Where the ray from the camera to the submerged point p, bent at the flat surface z = 0 by
// Snell's law (sin θ_air = n sin θ_water), crosses the surface: the camera sees p there
// (CameraModel::surface_point; Newton from the straight ray's crossing).
fn seen_at(p: vec3<f32>) -> vec3<f32> {
    let c = frame.camera_pos.xyz;
    let n = frame.misc.x;
    let h = c.z;
    let d = -p.z;
    let along = p.xy - c.xy;
    let reach = length(along);
    if n <= 1.0 || h <= 0.0 || d <= 0.0 || reach < 1e-6 {
        return p;
    }
    var x = reach * h / (h + d);
    for (var i = 0; i < 6; i++) {
        let a = sqrt(x * x + h * h);
        let r = reach - x;
        let b = sqrt(r * r + d * d);
        let f = x / a - n * r / b;
        let df = h * h / (a * a * a) + n * d * d / (b * b * b);
        x = clamp(x - f / df, 0.0, reach);
    }
    return vec3<f32>(c.xy + along * (x / reach), 0.0);
}

// A world point's clip position: drawn where it is seen through the surface, depth-tested by
// its true distance.
fn clip_of(world: vec4<f32>) -> vec4<f32> {
    let true_clip = frame.clip_from_world * world;
    let seen_clip = frame.clip_from_world * vec4<f32>(seen_at(world.xyz), 1.0);
    return vec4<f32>(seen_clip.xy / seen_clip.w * true_clip.w, true_clip.z, true_clip.w);
}

@vertex
fn vs_scene(v: VertexIn) -> VertexOut {
    let world_from_local = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let normal_from_local = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let world = world_from_local * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = clip_of(world);
    out.world = world.xyz;
    out.normal = normal_from_local * v.normal;
    out.local = v.position;
    out.albedo = v.albedo;
    out.marker = v.marker;
    return out;
}

// The frame's water: vertices 0–5 cover the floor's rectangle, 6–29 the four strips between
// it and the pool's.
@vertex
fn vs_water(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let f = frame.floor_rect;
    let p = frame.pool_rect;
    // Per quad: x0, y0, x1, y1.
    var quads = array<vec4<f32>, 5>(
        f,
        vec4<f32>(p.x, p.y, f.x, p.w),
        vec4<f32>(f.z, p.y, p.z, p.w),
        vec4<f32>(f.x, p.y, f.z, f.y),
        vec4<f32>(f.x, f.w, f.z, p.w),
    );
    let q = quads[min(i / 6u, 4u)];
    // Two triangles: (0, 0), (1, 0), (1, 1); (0, 0), (1, 1), (0, 1).
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[i % 6u];
    return vec4<f32>(mix(q.xy, q.zw, c), 0.5, 1.0);
}

fn caustic_lines(q: vec2<f32>, width: f32) -> f32 {
    let e = 0.5 * textureSampleLevel(caustic_cells, tiles_sampler, q / CAUSTIC_CELLS, 0.0).r;
    return exp(-(e * e) / (width * width));
}

// Caustic light factor at floor point xy, depth_m below the surface: mean ≈ 1. Two layers of
// a cellular line network (bright where the waves focus the sunlight), drifting apart and
// bent by a slow warp, so the network shifts and re-forms over time.
fn caustic_factor(xy: vec2<f32>, depth_m: f32) -> f32 {
    let s = frame.caustics.x;
    let t = frame.caustics.z;
    let q = (xy + frame.misc.zw) * frame.caustics.y;
    let warp = 0.22 * vec2<f32>(sin(1.1 * q.y + t), sin(0.9 * q.x - 0.8 * t));
    let q1 = q + warp + vec2<f32>(0.13, 0.05) * t;
    let q2 = mat2x2<f32>(0.8, 0.6, -0.6, 0.8) * q * 1.31 - warp.yx + vec2<f32>(-0.06, 0.12) * t;
    // Deeper floors see broader, softer lines.
    let width = 0.045 + 0.02 * depth_m;
    let lines = max(caustic_lines(q1, width), 0.8 * caustic_lines(q2, width));
    return 1.0 - 0.4 * s + s * 2.0 * lines;
}

// Lane lines on the pool floor (dark blue, 0.1 m wide, T-ends), one per 2.5 m of width.
fn lane_mask(p: vec2<f32>, px_m: f32) -> f32 {
    let length_m = frame.pool.x;
    let width_m = frame.pool.y;
    let lines = max(1.0, round(width_m / 2.5));
    let spacing = width_m / lines;
    let k = clamp(floor(p.y / spacing), 0.0, lines - 1.0);
    let dy = abs(p.y - spacing * (k + 0.5));
    let end = 0.35;
    let inside_x = step(end, p.x) * step(p.x, length_m - end);
    let line = (1.0 - smoothstep(0.05 - px_m, 0.05 + px_m, dy)) * inside_x;
    let dx_end = min(abs(p.x - end), abs(p.x - (length_m - end)));
    let tee = (1.0 - smoothstep(0.05 - px_m, 0.05 + px_m, dx_end))
        * (1.0 - smoothstep(0.25 - px_m, 0.25 + px_m, dy));
    return max(line, tee) * frame.pool.w;
}

// A fragment's light: its colour, and for the static layer the share of it that the caustics
// modulate (`caustic_weight`: 1 on surfaces facing up under water) and its line of sight's
// path through the water, m.
struct Shaded {
    colour: vec3<f32>,
    caustic_weight: f32,
    path_m: f32,
};

// The light of fragment `in`; with `with_caustics` false, as if the caustic factor were 1
// (the static layer, whose caustics fs_water adds each frame).
fn shade(in: VertexOut, with_caustics: bool) -> Shaded {
    let n = normalize(in.normal);
    let p = in.world;
    let sun_dir = frame.sun.xyz;
    let sky = frame.attenuation.w * (0.65 + 0.35 * n.z);
    let ndl = max(dot(n, sun_dir), 0.0);
    if PART == PART_DRY {
        return Shaded(in.albedo.rgb * (sky + frame.sun.w * ndl), 0.0, 0.0);
    }

    var albedo = in.albedo.rgb;
    var spec = 0.0;
    var shininess = 24.0;
    if PART == PART_POOL {
        // Tiles: the floor maps x, y; a wall maps its horizontal coordinate and depth.
        let on_wall = abs(n.z) < 0.5;
        let along = select(p.y, p.x, abs(n.y) > abs(n.x));
        let uv = select(p.xy, vec2<f32>(along, -p.z), on_wall) / frame.misc.y;
        let tile = textureSample(tiles, tiles_sampler, uv).rgb;
        let px_m = max(length(fwidth(p.xy)), 1e-4);
        let lane = select(lane_mask(p.xy, px_m), 0.0, on_wall);
        albedo = mix(tile, vec3<f32>(0.012, 0.035, 0.16), lane);
    } else if PART == PART_BODIES {
        let material = u32(round(in.albedo.w));
        if material == MATERIAL_SHELL {
            // The marker is painted (matte) on the dome's top; the rest is glossy plastic.
            let on_marker = normalize(in.local).z > in.marker.w;
            albedo = select(in.albedo.rgb, in.marker.rgb, on_marker);
            spec = select(0.6, 0.0, on_marker);
            shininess = 60.0;
        } else if material == MATERIAL_OBSTACLE {
            // Matte rubber: a faint highlight, so the ball stays dark for the tracker.
            spec = 0.12;
            shininess = 40.0;
        } else {
            spec = 0.1;
        }
    }

    let depth_m = max(-p.z, 0.0);
    let facing_up = clamp(n.z, 0.0, 1.0) * step(1e-4, depth_m);
    var caustic = 1.0;
    if CAUSTICS && with_caustics {
        caustic = mix(1.0, caustic_factor(p.xy, depth_m), facing_up);
    }
    let sun = frame.sun.w * ndl * caustic;
    let to_camera = frame.camera_pos.xyz - p;
    var colour = albedo * (sky + sun);
    if PART == PART_BODIES {
        let half_dir = normalize(sun_dir + normalize(to_camera));
        colour += vec3<f32>(spec * pow(max(dot(n, half_dir), 0.0), shininess) * sun);
    }
    // The in-water part of the line of sight.
    let above_m = max(frame.camera_pos.z - p.z, 1e-3);
    let path_m = length(to_camera) * depth_m / above_m;
    if WATER {
        let c = frame.attenuation.rgb;
        // Beer–Lambert on the way down (sun- and skylight reaching this depth) and on the way
        // up to the camera; the water's own veiling light fills in what the line of sight loses.
        let transmitted = exp(-c * path_m);
        colour = colour * exp(-c * depth_m) * transmitted + frame.water.rgb * (1.0 - transmitted);
    }
    return Shaded(colour, facing_up, path_m);
}

// The static layer: linear light without caustics; alpha says what the pixel shows: the path
// of its line of sight through the water, m (> 0), where it is a surface facing up under water
// (the floor, the deep: the caustics light it); 0 under or at the water otherwise (the walls);
// −1 on the dry deck (no glare).
@fragment
fn fs_bake(in: VertexOut) -> @location(0) vec4<f32> {
    let s = shade(in, false);
    var code = select(0.0, max(s.path_m, 1e-3), s.caustic_weight > 0.5);
    if PART == PART_DRY {
        code = -1.0;
    }
    return vec4<f32>(s.colour, code);
}

// Where the camera ray `dir` meets the static layer's floor, frame.floor.x below the flat
// surface, bent there by Snell's law: plan position, m.
fn floor_point(dir: vec3<f32>) -> vec2<f32> {
    let cam = frame.camera_pos;
    let down = min(dir.z, -1e-6);
    let hit = cam.xy + dir.xy * (max(cam.z, 0.0) / -down);
    // Horizontal run per metre of depth in the water: tan θ_w = sin θ_a / √(n² − sin² θ_a).
    let n = max(frame.misc.x, 1.0);
    let sin2 = dot(dir.xy, dir.xy);
    return hit + dir.xy * (frame.floor.x / sqrt(max(n * n - sin2, 1e-6)));
}

// The static layer as it is, drawn once per pose into the image every frame starts from:
// finished without glare (pinhole lens), or its linear light (lens distortion). Black where it
// shows nothing.
@fragment
fn fs_static(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let s = textureLoad(layer, vec2<i32>(frag.xy), 0);
    let shown = s.w > -1.5;
    if DIRECT {
        let xu = (frag.xy - frame.intrinsics.yz) / frame.intrinsics.x;
        return select(vec4<f32>(0.0, 0.0, 0.0, 1.0), finish(s.rgb, xu, false), shown);
    }
    return vec4<f32>(select(vec3<f32>(0.0), s.rgb, shown), 1.0);
}

// The water this frame, inside its rectangles: the static layer's light, with the caustics on
// the floor (CAUSTICS: the floor's rectangle) and the sun's glare on the surface. What the
// rectangles hold besides the water (the deck) is finished as it is.
@fragment
fn fs_water(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let s = textureLoad(layer, vec2<i32>(frag.xy), 0);
    var colour = s.rgb;
    let xu = (frag.xy - frame.intrinsics.yz) / frame.intrinsics.x;
    if CAUSTICS {
        // The layer's light is k0 + k1 with the caustic factor at 1; k1, the sun's share of the
        // floor's light (attenuated), is what the caustics modulate.
        var veil = vec3<f32>(0.0);
        if WATER {
            veil = frame.water.rgb * (1.0 - exp(-frame.attenuation.rgb * s.w));
        }
        let k1 = (colour - veil) * frame.floor.y;
        let xy = floor_point(ray(xu));
        let lit = colour + k1 * (caustic_factor(xy, frame.floor.x) - 1.0);
        colour = select(colour, lit, s.w > 0.0);
    }
    if DIRECT {
        let shown = s.w > -1.5;
        return select(vec4<f32>(0.0, 0.0, 0.0, 1.0), finish(colour, xu, s.w >= 0.0), shown);
    }
    return vec4<f32>(colour, 1.0);
}

// Hidden where the static layer is nearer.
fn behind_static(pixel: vec2<f32>, depth: f32) -> bool {
    return depth >= textureLoad(layer_depth, vec2<i32>(pixel), 0).r;
}

// Robots' legs and pods, obstacle posts.
@fragment
fn fs_scene(in: VertexOut) -> @location(0) vec4<f32> {
    if behind_static(in.clip.xy, in.clip.z) {
        discard;
    }
    let colour = shade(in, true).colour;
    if DIRECT {
        let xu = (in.clip.xy - frame.intrinsics.yz) / frame.intrinsics.x;
        return finish(colour, xu, true);
    }
    return vec4<f32>(colour, 1.0);
}

// ---------------------------------------------------------------------------------------------
// Spheres and domes (the obstacles' balls, the robots' shells), ray cast per pixel: the exact
// sphere seen through the refracting surface, from a screen rectangle that holds it.

struct ImpostorOut {
    @builtin(position) clip: vec4<f32>,
    // xyz: centre, m; w: radius, m.
    @location(0) @interpolate(flat, either) sphere: vec4<f32>,
    @location(1) @interpolate(flat, either) albedo: vec4<f32>,
    @location(2) @interpolate(flat, either) marker: vec4<f32>,
};

// The instance's sphere (world_from_local: a rotation and a uniform scale, then the centre) is
// seen inside the image of the box around it in plan, from its bottom (or the surface) to its
// top (or the surface): a submerged point is seen where its ray crosses the surface, between
// its own image and that of the point straight above it on the surface. `v.position.xy` picks
// the corner of that box's screen rectangle.
@vertex
fn vs_impostor(v: VertexIn) -> ImpostorOut {
    let c = v.m3.xyz;
    let r = length(v.m0.xyz);
    var lo = vec2<f32>(1e9);
    var hi = vec2<f32>(-1e9);
    var behind = false;
    for (var i = 0u; i < 8u; i++) {
        let corner = vec3<f32>(
            c.x + select(-r, r, (i & 1u) != 0u),
            c.y + select(-r, r, (i & 2u) != 0u),
            select(min(c.z - r, 0.0), max(c.z + r, 0.0), (i & 4u) != 0u),
        );
        let clip = frame.clip_from_world * vec4<f32>(corner, 1.0);
        behind = behind || clip.w < 1e-4;
        let ndc = clip.xy / max(clip.w, 1e-4);
        lo = min(lo, ndc);
        hi = max(hi, ndc);
    }
    var out: ImpostorOut;
    // Nothing to draw for a body at or behind the camera.
    let xy = select(mix(lo, hi, v.position.xy), vec2<f32>(-2.0), behind);
    out.clip = vec4<f32>(xy, 0.5, 1.0);
    out.sphere = vec4<f32>(c, r);
    out.albedo = v.albedo;
    out.marker = v.marker;
    return out;
}

// Distance along the ray (o, unit d) to where it enters the sphere (c, r); < 0 for a miss.
fn enter_sphere(o: vec3<f32>, d: vec3<f32>, c: vec3<f32>, r: f32) -> f32 {
    let oc = o - c;
    let b = dot(oc, d);
    let disc = b * b - (dot(oc, oc) - r * r);
    return select(-1.0, -b - sqrt(max(disc, 0.0)), disc >= 0.0);
}

struct BodyOut {
    @location(0) colour: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_impostor(in: ImpostorOut) -> BodyOut {
    let c = in.sphere.xyz;
    let r = in.sphere.w;
    let dome = u32(round(in.albedo.w)) == MATERIAL_SHELL;
    let xu = (in.clip.xy - frame.intrinsics.yz) / frame.intrinsics.x;
    let dir = ray(xu);
    let cam = frame.camera_pos.xyz;
    // In the air down to the surface, then bent by Snell's law (sin θ_air = n sin θ_water).
    let to_surface = select(1e9, cam.z / max(-dir.z, 1e-6), cam.z > 0.0 && dir.z < 0.0);
    let t_air = enter_sphere(cam, dir, c, r);
    let hit_air = cam + dir * t_air;
    let in_air = t_air >= 0.0 && t_air <= to_surface && (!dome || hit_air.z >= c.z);
    let surface = cam + dir * min(to_surface, 1e8);
    let bent = refract(dir, vec3<f32>(0.0, 0.0, 1.0), 1.0 / max(frame.misc.x, 1.0));
    let t_water = enter_sphere(surface, bent, c, r);
    let hit_water = surface + bent * t_water;
    let in_water = t_water >= 0.0 && to_surface < 1e8 && (!dome || hit_water.z >= c.z);
    if !(in_air || in_water) {
        discard;
    }
    let p = select(hit_water, hit_air, in_air);
    let clip = frame.clip_from_world * vec4<f32>(p, 1.0);
    let depth = clip.z / clip.w;
    if behind_static(in.clip.xy, depth) {
        discard;
    }
    var surf: VertexOut;
    surf.clip = in.clip;
    surf.world = p;
    surf.normal = (p - c) / r;
    surf.local = surf.normal;
    surf.albedo = in.albedo;
    surf.marker = in.marker;
    let colour = shade(surf, true).colour;
    var out: BodyOut;
    out.depth = depth;
    out.colour = vec4<f32>(colour, 1.0);
    if DIRECT {
        out.colour = finish(colour, xu, true);
    }
    return out;
}

// One triangle covering the viewport: (−1, −1), (3, −1), (−1, 3).
@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(xy * 2.0 - 1.0, 0.0, 1.0);
}

// ---------------------------------------------------------------------------------------------
// Post pass (only with lens distortion): resample the scene through the lens, then finish.

// Each output pixel's undistorted normalised coordinates (the lens map, drawn once per camera
// pose): invert x_d = x_u (1 + k1 r² + k2 r⁴) by fixed-point iteration.
@fragment
fn fs_lens_map(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let xd = (frag.xy - frame.intrinsics.yz) / frame.intrinsics.x;
    var xu = xd;
    for (var k = 0; k < 10; k++) {
        let r2 = dot(xu, xu);
        xu = xd / (1.0 + frame.lens.x * r2 + frame.lens.y * r2 * r2);
    }
    return vec4<f32>(xu, 0.0, 1.0);
}

@fragment
fn fs_post(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let f = frame.intrinsics.x;
    let principal = frame.intrinsics.yz;
    let xu = textureLoad(lens_map, vec2<i32>(frag.xy), 0).xy;
    let src = principal + f * xu;
    let inside = all(src >= vec2<f32>(0.0)) && all(src <= frame.lens.zw);
    let sampled = textureSampleLevel(scene, scene_sampler, src / frame.lens.zw, 0.0).rgb;
    return finish(select(vec3<f32>(0.0), sampled, inside), xu, true);
}
