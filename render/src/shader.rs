//! The WGSL shaders. The shading constants are not written here: they come
//! in the scene uniform from [`crate::mesh_renderer::Shading`], filled from
//! `tetralod::image::shading`, so the GPU and the CPU ray caster shade alike.

pub const MESH_WGSL: &str = r#"
struct Scene {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // ambient, diffuse, specular, shininess
    terms: vec4<f32>,
    base_color: vec4<f32>,
    wire_color: vec4<f32>,
    // x: 1 when the mesh carries per-vertex colours
    flags: vec4<f32>,
};
@group(0) @binding(0) var<uniform> scene: Scene;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};
struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
};

@vertex
fn vs_surface(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = scene.view_proj * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.normal = v.normal;
    out.color = select(scene.base_color.rgb, v.color.rgb, scene.flags.x > 0.5);
    return out;
}

// Headlight Blinn–Phong, two-sided: the light sits at the eye, so the half
// vector is the view vector; the normal is flipped toward the viewer.
@fragment
fn fs_surface(f: VertexOut) -> @location(0) vec4<f32> {
    let to_eye = normalize(scene.eye.xyz - f.world);
    var n = f.normal;
    let len = length(n);
    if (len > 0.0) { n = n / len; } else { n = to_eye; }
    if (dot(n, to_eye) < 0.0) { n = -n; }
    let ndl = max(dot(n, to_eye), 0.0);
    let spec = pow(ndl, scene.terms.w);
    let rgb = f.color * (scene.terms.x + scene.terms.y * ndl) + vec3<f32>(scene.terms.z * spec);
    return vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}

@vertex
fn vs_wire(v: VertexIn) -> @builtin(position) vec4<f32> {
    return scene.view_proj * vec4<f32>(v.position, 1.0);
}

@fragment
fn fs_wire() -> @location(0) vec4<f32> {
    return scene.wire_color;
}
"#;
