// The layer pair in rg32float (Vulkan, Metal, D3D12): layer_pair_body.wgsl.
@group(1) @binding(1) var pair_out: texture_storage_2d<rg32float, write>;
#include "layer_pair_body.wgsl"
