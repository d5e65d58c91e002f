// export.wgsl into a r32float texture.
#include "bindings.wgsl"
#include "export.wgsl"
