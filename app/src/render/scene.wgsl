// The scene shader: instanced unit meshes, hemisphere + directional light, a grid on planes.
// Output is gamma-encoded (sRGB) into an Rgba8Unorm target, so read-back bytes are the image.

struct Uniforms {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    light_dir: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) c0: vec4<f32>,
    @location(3) c1: vec4<f32>,
    @location(4) c2: vec4<f32>,
    @location(5) t: vec4<f32>,
    @location(6) rgba: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) rgba: vec4<f32>,
    @location(3) grid: f32,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let scale = vec3<f32>(v.c0.w, v.c1.w, v.c2.w);
    let rot = mat3x3<f32>(v.c0.xyz, v.c1.xyz, v.c2.xyz);
    let world = rot * (v.pos * scale) + v.t.xyz;
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(world, 1.0);
    out.world = world;
    out.normal = rot * (v.normal / max(scale, vec3<f32>(1e-6)));
    out.rgba = v.rgba;
    out.grid = v.t.w;
    return out;
}

fn grid_line(p: vec2<f32>, spacing: f32) -> f32 {
    let g = p / spacing;
    let w = max(fwidth(g), vec2<f32>(1e-4));
    let d = abs(fract(g - 0.5) - 0.5) / w;
    return 1.0 - min(min(d.x, d.y), 1.0);
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    var n = normalize(in.normal);
    let view = normalize(u.eye.xyz - in.world);
    if (dot(n, view) < 0.0) {
        n = -n;
    }
    // MJCF colours are sRGB values: light them in linear space.
    var base = pow(in.rgba.rgb, vec3<f32>(2.2));
    if (in.grid > 0.5) {
        let fine = grid_line(in.world.xy, 0.1);
        let coarse = grid_line(in.world.xy, 0.5);
        base = mix(base, base * 1.8 + vec3<f32>(0.02), max(fine * 0.5, coarse));
    }
    let l = normalize(u.light_dir.xyz);
    let diffuse = max(dot(n, l), 0.0);
    let hemi = 0.5 + 0.5 * n.z;
    let h = normalize(l + view);
    let spec = pow(max(dot(n, h), 0.0), 32.0) * 0.25;
    let lit = base * (0.2 + 0.35 * hemi + 0.75 * diffuse) + vec3<f32>(spec);
    return vec4<f32>(pow(clamp(lit, vec3<f32>(0.0), vec3<f32>(1.0)), vec3<f32>(1.0 / 2.2)), 1.0);
}
