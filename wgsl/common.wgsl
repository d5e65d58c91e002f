// Shared by the compute passes: the constants block and position
// reconstruction from the G-buffer depth (the seed's formulas).
// Python fills Params in hbao_wgpu/params.py (PARAMS_DTYPE); field names and
// order are checked against this struct by a test.

struct Params {
    width: f32,            // image width, pixels
    height: f32,           // image height, pixels
    inv_p00: f32,          // tan(fov/2) * aspect = 1 / P[0][0]
    inv_p11: f32,          // tan(fov/2)          = 1 / P[1][1]
    p22: f32,              // OpenGL projection entry (row 3, col 3): -(f+n)/(f-n)
    p23: f32,              // OpenGL projection entry (row 3, col 4): -2fn/(f-n)
    radius: f32,           // AO radius R, view units
    inv_r2: f32,           // 1 / R^2
    max_radius_px: f32,    // clamp of the projected radius, pixels
    proj_scale: f32,       // pixels per view unit at view depth 1: P[1][1] * height / 2
    bias: f32,             // tangent bias, radians
    sin_bias: f32,         // sin(bias)
    strength: f32,         // AO contrast multiplier
    sharpness: f32,        // bilateral depth sharpness / R, 1 / view units
    pad0: f32,
    pad1: f32,
};

// 0: seed encoding d = (z_clip / w_clip) * 0.5 + 0.5 (OpenGL matrix); 1: d = -z_view.
override DEPTH_ENCODING: u32 = 0u;

// View-space z (negative in front of the camera) from the stored depth.
fn view_z(p: Params, d: f32) -> f32 {
    if DEPTH_ENCODING == 1u {
        return -d;
    }
    // z_ndc = 2d - 1 = (p22 z + p23) / (-z)  =>  z = -p23 / (z_ndc + p22)
    return -p.p23 / ((2.0 * d - 1.0) + p.p22);
}

// View-space position of the point at NDC (s, t) with view z.
fn view_pos(p: Params, s: f32, t: f32, z: f32) -> vec3<f32> {
    return vec3<f32>(s * p.inv_p00 * -z, t * p.inv_p11 * -z, z);
}

// NDC of a point given in pixel coordinates (x right, y down, texel centres at +0.5).
fn pixel_to_ndc(p: Params, q: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(q.x / p.width * 2.0 - 1.0, 1.0 - q.y / p.height * 2.0);
}

// A G-buffer texel is background when its normal is zero (the clear value).
fn is_background(g: vec4<f32>) -> bool {
    return dot(g.xyz, g.xyz) < 0.25;
}
