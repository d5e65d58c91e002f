// The layer pair in rgba32float, where the device cannot store rg32float (wgpu's
// OpenGL backend, WebGPU compatibility mode): layer_pair_body.wgsl.
#include "bindings.wgsl"
#include "layer_pair_body.wgsl"
