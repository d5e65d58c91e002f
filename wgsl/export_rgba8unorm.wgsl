// export.wgsl into a rgba8unorm texture.
#include "bindings.wgsl"
#include "export.wgsl"
