// export.wgsl into a rgba16float texture.
@group(1) @binding(1) var out_tex: texture_storage_2d<rgba16float, write>;
#include "export.wgsl"
