// export.wgsl into a rgba16float texture.
#include "bindings.wgsl"
#include "export.wgsl"
