// The G-buffer's depth encoding, both ways, in one place: the G-buffer pass
// encodes with encode_depth and the depth-linearisation pass decodes with
// decode_view_z.  Python names the codes in hbao_wgpu/params.py (DEPTH_CODE).
// Round trip guarded by tests/gpu/test_gbuffer.py::test_reconstruction_round_trip_wgsl.

// 0: d = (z_clip / w_clip) * 0.5 + 0.5 with the OpenGL projection (the HBAO
//    report's encoding); 1: d = -z_view (linear view depth).
override DEPTH_ENCODING: u32 = 0u;

// The projection's kind (hbao_wgpu/params.py, projection_constants): false for a
// perspective one (clip w = -z), true for an orthographic one (clip w = 1, view
// rays parallel to -z).  Left at its default, the perspective code is all there is.
override ORTHO: bool = false;

// The stored depth of a view-space point; clip = proj_gl * (pos_view, 1).
fn encode_depth(pos_view: vec3<f32>, clip: vec4<f32>) -> f32 {
    if DEPTH_ENCODING == 1u {
        return -pos_view.z;
    }
    return (clip.z / clip.w) * 0.5 + 0.5;
}

// View-space z (negative in front of the camera) from the stored depth; p22, p23
// are the OpenGL projection's entries (row 3, columns 3 and 4).
fn decode_view_z(d: f32, p22: f32, p23: f32) -> f32 {
    if DEPTH_ENCODING == 1u {
        return -d;
    }
    if ORTHO {
        // z_ndc = 2d - 1 = p22 z + p23
        return ((2.0 * d - 1.0) - p23) / p22;
    }
    // z_ndc = 2d - 1 = (p22 z + p23) / (-z)  =>  z = -p23 / (z_ndc + p22)
    return -p23 / ((2.0 * d - 1.0) + p22);
}
