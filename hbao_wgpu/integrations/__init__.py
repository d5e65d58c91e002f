"""Optional integrations with other libraries; each needs its library installed
(`pip install 'hbao-wgpu[pygfx]'` for `hbao_wgpu.integrations.pygfx`)."""
