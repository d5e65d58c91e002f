// export.wgsl into a rgba8unorm texture.
@group(1) @binding(1) var out_tex: texture_storage_2d<rgba8unorm, write>;
#include "export.wgsl"
