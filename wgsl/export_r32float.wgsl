// export.wgsl into a r32float texture.
@group(1) @binding(1) var out_tex: texture_storage_2d<r32float, write>;
#include "export.wgsl"
