"""Optional integrations with other libraries; each needs its library installed
(`pip install '.[pygfx]'` in the clone for `hbao_wgpu.integrations.pygfx`)."""
