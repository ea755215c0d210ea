// The finished frame, drawn by egui's render pass into the view's rectangle (egui
// sets the viewport to it): an opaque copy, cheaper in a software rasteriser than an
// egui image, which blends.
@group(0) @binding(0) var frame_colour: texture_2d<f32>;

struct BlitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_blit(@builtin(vertex_index) vertex: u32) -> BlitOut {
    let uv = vec2<f32>(f32((vertex << 1u) & 2u), f32(vertex & 2u));
    var out: BlitOut;
    out.clip = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

@fragment
fn fs_blit(in: BlitOut) -> @location(0) vec4<f32> {
    let size = vec2<f32>(textureDimensions(frame_colour));
    let texel = vec2<i32>(min(in.uv * size, size - 1.0));
    return textureLoad(frame_colour, texel, 0);
}
