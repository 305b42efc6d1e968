// The UAV camera (SPEC §7), one module, two passes.
//
// Scene pass (vs_scene, fs_scene): pool floor and walls, deck, robots and obstacles in linear
// light, with the water's animated caustics and Beer–Lambert attenuation per channel along the
// light (down) and the line of sight (up), plus the water's veiling light.
// Finish (in fs_scene when the lens is a pinhole, else in fs_post after resampling the scene
// through the radial distortion): the sun's glare on the wavy surface, tone mapping to sRGB and
// seeded sensor noise, written to the 8-bit image that is read back.
//
// Effects and the part of the scene a pipeline draws switch with pipeline-overridable
// constants, so a software rasterizer (llvmpipe runs both sides of every branch) pays only for
// what a fragment needs.

// 0: pool floor and walls (tiles, lane lines); 1: the dry deck; 2: bodies and the abyss.
override PART: u32 = 0u;
override CAUSTICS: bool = true;
override WATER: bool = true;
override GLARE: bool = true;
override NOISE: bool = true;
// true: fs_scene writes the finished image; false: it writes the scene's light for fs_post.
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
    // Surface waves: xy wave vector, rad/m; z: slope amplitude; w: phase now, rad.
    wave0: vec4<f32>,
    wave1: vec4<f32>,
    wave2: vec4<f32>,
    // x: sensor noise standard deviation, fraction of full scale.
    noise: vec4<f32>,
    // xy: this frame's noise seed.
    seed: vec4<u32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var tiles: texture_2d<f32>;
@group(0) @binding(2) var tiles_sampler: sampler;
// Distance to the nearest caustic line, in cells ×2 (a tileable cellular pattern, seeded).
@group(0) @binding(3) var caustic_cells: texture_2d<f32>;
// fs_post only: the scene pass's linear light and its (clamping, bilinear) sampler.
@group(1) @binding(0) var scene: texture_2d<f32>;
@group(1) @binding(1) var scene_sampler: sampler;

const PART_POOL: u32 = 0u;
const PART_DRY: u32 = 1u;
const PART_BODIES: u32 = 2u;
const MATERIAL_SHELL: u32 = 2u;
const MATERIAL_OBSTACLE: u32 = 4u;
const MATERIAL_ABYSS: u32 = 5u;
// Cells per side of the caustic texture.
const CAUSTIC_CELLS: f32 = 8.0;

// ---------------------------------------------------------------------------------------------
// Hashes (integer only: identical on every adapter).

// pcg4d (Jarzynski & Olano 2020).
fn pcg4d(seed: vec4<u32>) -> vec4<u32> {
    var v = seed * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v = v ^ (v >> vec4<u32>(16u));
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return v;
}

// ---------------------------------------------------------------------------------------------
// Finish: glare, tone mapping, sRGB, sensor noise.

// Identity up to 0.8, then a soft (rational) shoulder toward 1, so bright caustics and glare
// do not clip hard.
fn tone(c: vec3<f32>) -> vec3<f32> {
    let knee = 0.8;
    let over = max(c - knee, vec3<f32>(0.0));
    let soft = knee + (1.0 - knee) * over / (over + (1.0 - knee));
    return select(c, soft, c > vec3<f32>(knee));
}

// Sum of the four bytes of a hash as uniforms → approximately standard normal (Irwin–Hall,
// rescaled: mean 2, variance 4/12).
fn normal4(h: u32) -> f32 {
    return (dot(unpack4x8unorm(h), vec4<f32>(1.0)) - 2.0) * 1.7320508;
}

fn wave_slope(w: vec4<f32>, xy: vec2<f32>) -> vec2<f32> {
    return w.xy * (w.z / max(length(w.xy), 1e-6)) * cos(dot(w.xy, xy) + w.w);
}

// The sun reflected by the wavy surface where the ray through normalised image point xu meets
// the water (a soft sheen plus sharper glitter).
fn glare(xu: vec2<f32>) -> f32 {
    let dir = normalize(frame.rot0.xyz * xu.x + frame.rot1.xyz * xu.y + frame.rot2.xyz);
    let cam = frame.camera_pos;
    let down = min(dir.z, -1e-3);
    let hit = cam.xy + dir.xy * (max(cam.z, 0.0) / -down);
    let in_pool = all(hit >= vec2<f32>(0.0)) && all(hit <= frame.pool.xy);
    let over_water = select(1.0, select(0.0, 1.0, in_pool), frame.pool.w > 0.5)
        * select(0.0, 1.0, dir.z < -1e-3 && cam.z > 0.0);
    let slope = wave_slope(frame.wave0, hit) + wave_slope(frame.wave1, hit)
        + wave_slope(frame.wave2, hit);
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

// Linear light → the camera's 8-bit value at framebuffer pixel `pixel` (ray through `xu`).
fn finish(linear: vec3<f32>, pixel: vec2<f32>, xu: vec2<f32>, over_water: bool) -> vec4<f32> {
    var colour = linear;
    if GLARE && over_water {
        colour += vec3<f32>(glare(xu));
    }
    var out = srgb(clamp(tone(colour), vec3<f32>(0.0), vec3<f32>(1.0)));
    if NOISE {
        let p = vec2<u32>(pixel);
        let h = pcg4d(vec4<u32>(p.x, p.y, frame.seed.x, frame.seed.y));
        out += frame.noise.x * vec3<f32>(normal4(h.x), normal4(h.y), normal4(h.z));
    }
    return vec4<f32>(clamp(out, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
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

@vertex
fn vs_scene(v: VertexIn) -> VertexOut {
    let world_from_local = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let normal_from_local = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let world = world_from_local * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    // Drawn where it is seen through the surface; depth-tested by its true distance.
    let true_clip = frame.clip_from_world * world;
    let seen_clip = frame.clip_from_world * vec4<f32>(seen_at(world.xyz), 1.0);
    out.clip = vec4<f32>(seen_clip.xy / seen_clip.w * true_clip.w, true_clip.z, true_clip.w);
    out.world = world.xyz;
    out.normal = normal_from_local * v.normal;
    out.local = v.position;
    out.albedo = v.albedo;
    out.marker = v.marker;
    return out;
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

fn shade(in: VertexOut) -> vec3<f32> {
    let n = normalize(in.normal);
    let p = in.world;
    let sun_dir = frame.sun.xyz;
    let sky = frame.attenuation.w * (0.65 + 0.35 * n.z);
    let ndl = max(dot(n, sun_dir), 0.0);
    if PART == PART_DRY {
        return in.albedo.rgb * (sky + frame.sun.w * ndl);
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
    } else {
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
        } else if material != MATERIAL_ABYSS {
            spec = 0.1;
        }
    }

    let depth_m = max(-p.z, 0.0);
    var caustic = 1.0;
    if CAUSTICS {
        let facing_up = clamp(n.z, 0.0, 1.0) * step(1e-4, depth_m);
        caustic = mix(1.0, caustic_factor(p.xy, depth_m), facing_up);
    }
    let sun = frame.sun.w * ndl * caustic;
    let to_camera = frame.camera_pos.xyz - p;
    var colour = albedo * (sky + sun);
    if PART == PART_BODIES {
        let half_dir = normalize(sun_dir + normalize(to_camera));
        colour += vec3<f32>(spec * pow(max(dot(n, half_dir), 0.0), shininess) * sun);
    }
    if WATER {
        let c = frame.attenuation.rgb;
        // Beer–Lambert on the way down (sun- and skylight reaching this depth) and on the way
        // up to the camera over the in-water part of the line of sight; the water's own
        // veiling light fills in what the line of sight loses.
        let above_m = max(frame.camera_pos.z - p.z, 1e-3);
        let path_m = length(to_camera) * depth_m / above_m;
        let transmitted = exp(-c * path_m);
        colour = colour * exp(-c * depth_m) * transmitted + frame.water.rgb * (1.0 - transmitted);
    }
    return colour;
}

@fragment
fn fs_scene(in: VertexOut) -> @location(0) vec4<f32> {
    let colour = shade(in);
    if DIRECT {
        let xu = (in.clip.xy - frame.intrinsics.yz) / frame.intrinsics.x;
        return finish(colour, in.clip.xy, xu, PART != PART_DRY);
    }
    return vec4<f32>(colour, 1.0);
}

// ---------------------------------------------------------------------------------------------
// Post pass (only with lens distortion): resample the scene through the lens, then finish.

@vertex
fn vs_post(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // One triangle covering the viewport: (−1, −1), (3, −1), (−1, 3).
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(xy * 2.0 - 1.0, 0.0, 1.0);
}

@fragment
fn fs_post(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let f = frame.intrinsics.x;
    let principal = frame.intrinsics.yz;
    // This output pixel's undistorted normalised coordinates: invert
    // x_d = x_u (1 + k1 r² + k2 r⁴) by fixed-point iteration.
    let xd = (frag.xy - principal) / f;
    var xu = xd;
    for (var k = 0; k < 10; k++) {
        let r2 = dot(xu, xu);
        xu = xd / (1.0 + frame.lens.x * r2 + frame.lens.y * r2 * r2);
    }
    let src = principal + f * xu;
    let inside = all(src >= vec2<f32>(0.0)) && all(src <= frame.lens.zw);
    let sampled = textureSampleLevel(scene, scene_sampler, src / frame.lens.zw, 0.0).rgb;
    return finish(select(vec3<f32>(0.0), sampled, inside), frag.xy, xu, true);
}
