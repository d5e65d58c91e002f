// The layer pair in rg32float (Vulkan, Metal, D3D12): layer_pair_body.wgsl.
#include "bindings.wgsl"
#include "layer_pair_body.wgsl"
