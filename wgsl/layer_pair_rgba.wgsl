// The layer pair in rgba32float, where the device cannot store rg32float (wgpu's
// OpenGL backend, WebGPU compatibility mode): layer_pair_body.wgsl.
@group(1) @binding(1) var pair_out: texture_storage_2d<rgba32float, write>;
#include "layer_pair_body.wgsl"
