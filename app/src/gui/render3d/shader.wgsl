// The 3-D view's shaders. World frame: the nominal grid's, mm. Every drawn point is
// base + magnification · displacement, so a 0.01 mm vibration about a 500 mm mean keeps
// its f32 precision and the magnification changes without a new upload.
// Colours stay sRGB-encoded throughout, as egui expects of the textures it shows.

struct Uniforms {
    view_proj: mat4x4<f32>,
    // Eye position (mm), w unused.
    eye: vec4<f32>,
    // Ring of a selected marker (sRGB-encoded RGBA).
    ring: vec4<f32>,
    // Outline of every marker (sRGB-encoded RGBA), so dark colours show on a dark background.
    outline: vec4<f32>,
    // Viewport size (physical pixels).
    viewport_px: vec2<f32>,
    magnification: f32,
    // Focal length of the view (points), for world-sized markers.
    focal_pt: f32,
    // Physical pixels per point.
    pixels_per_point: f32,
};

@group(0) @binding(0) var<uniform> u: Uniforms;

fn world(base: vec3<f32>, disp: vec3<f32>) -> vec4<f32> {
    return vec4<f32>(base + u.magnification * disp, 1.0);
}

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

@vertex
fn vs_line(
    @location(0) base: vec3<f32>,
    @location(1) disp: vec3<f32>,
    @location(2) colour: vec4<f32>,
) -> LineOut {
    var out: LineOut;
    out.clip = u.view_proj * world(base, disp);
    out.colour = colour;
    return out;
}

@fragment
fn fs_line(in: LineOut) -> @location(0) vec4<f32> {
    return in.colour;
}

// The trajectory layer keeps each pixel's depth in a second colour target, 24 bits
// packed into RGB: GLSL cannot read a depth texture with textureLoad, and OpenGL ES
// need not render to float textures.
struct LayerOut {
    @location(0) colour: vec4<f32>,
    @location(1) depth: vec4<f32>,
};

const DEPTH_STEPS: f32 = 16777215.0;

fn pack_depth(depth: f32) -> vec4<f32> {
    let v = u32(clamp(depth, 0.0, 1.0) * DEPTH_STEPS + 0.5);
    return vec4<f32>(vec3<f32>(vec3<u32>(v >> 16u, (v >> 8u) & 255u, v & 255u)) / 255.0, 1.0);
}

fn unpack_depth(packed: vec4<f32>) -> f32 {
    let b = vec3<u32>(round(packed.rgb * 255.0));
    return f32((b.x << 16u) | (b.y << 8u) | b.z) / DEPTH_STEPS;
}

@fragment
fn fs_line_layer(in: LineOut) -> LayerOut {
    var out: LayerOut;
    out.colour = in.colour;
    out.depth = pack_depth(in.clip.z);
    return out;
}

struct MarkerOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    // Position in the sprite: the unit disc is the marker.
    @location(1) corner: vec2<f32>,
    // Radius of the marker itself as a fraction of the sprite (the rest is the ring).
    @location(2) inner: f32,
    // Width of the outline as a fraction of the sprite.
    @location(3) outline: f32,
};

@vertex
fn vs_marker(
    @builtin(vertex_index) vertex: u32,
    @location(0) base: vec3<f32>,
    @location(1) disp: vec3<f32>,
    @location(2) colour: vec4<f32>,
    // x: marker radius (mm), y: 1 when selected.
    @location(3) size: vec2<f32>,
) -> MarkerOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let corner = corners[vertex % 6u];
    let centre = world(base, disp);
    var clip = u.view_proj * centre;
    let radius_pt = clamp(size.x * u.focal_pt / max(clip.w, 1e-3), 3.0, 14.0);
    let radius_px = radius_pt * u.pixels_per_point;
    // The sprite's depth is that of the front of a ball of the drawn radius, so the
    // grid lines through the marker's centre stay behind it.
    let radius_mm = radius_pt * clip.w / u.focal_pt;
    let front = u.view_proj * vec4<f32>(centre.xyz + normalize(u.eye.xyz - centre.xyz) * radius_mm, 1.0);
    let depth = front.z / front.w;
    let ring_px = select(0.0, max(3.0 * u.pixels_per_point, 0.4 * radius_px), size.y > 0.5);
    let sprite_px = radius_px + ring_px;
    clip = vec4<f32>(clip.xy + corner * sprite_px * 2.0 / u.viewport_px * clip.w, depth * clip.w, clip.w);
    var out: MarkerOut;
    out.clip = clip;
    out.colour = vec4<f32>(colour.rgb, 1.0);
    out.corner = corner;
    out.inner = radius_px / sprite_px;
    out.outline = 1.25 * u.pixels_per_point / sprite_px;
    return out;
}

@fragment
fn fs_marker(in: MarkerOut) -> @location(0) vec4<f32> {
    let r = length(in.corner);
    let edge = max(fwidth(r), 1e-4);
    let coverage = clamp((1.0 - r) / edge, 0.0, 1.0);
    if coverage <= 0.0 {
        discard;
    }
    let outline = clamp((r - (in.inner - in.outline)) / edge, 0.0, 1.0);
    let ring = clamp((r - in.inner) / edge, 0.0, 1.0);
    let rgb = mix(mix(in.colour.rgb, u.outline.rgb, outline), u.ring.rgb, ring);
    return vec4<f32>(rgb * coverage, coverage);
}

// The cached trajectory layer, copied into the frame with its depth so that the
// markers drawn afterwards are still hidden by nearer trajectories.
@group(1) @binding(0) var layer_colour: texture_2d<f32>;
@group(1) @binding(1) var layer_depth: texture_2d<f32>;

@vertex
fn vs_composite(@builtin(vertex_index) vertex: u32) -> @builtin(position) vec4<f32> {
    // One triangle that covers the viewport.
    let uv = vec2<f32>(f32((vertex << 1u) & 2u), f32(vertex & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

struct CompositeOut {
    @location(0) colour: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_composite(@builtin(position) position: vec4<f32>) -> CompositeOut {
    let texel = vec2<i32>(position.xy);
    var out: CompositeOut;
    out.colour = textureLoad(layer_colour, texel, 0);
    out.depth = unpack_depth(textureLoad(layer_depth, texel, 0));
    return out;
}

