// Compile every pipeline variant of hbao-wgpu with Dawn (its WGSL compiler, Tint) in
// Node, and report what it rejects as JSON.
//
//   node check_wgsl.mjs <folder with variants.json> <report.json>
//
// variants.json is hbao_wgpu/gpu/variants.py's dump: per variant its WGSL file, its
// kind (compute or render) and the pipeline descriptor the Renderer created it with
// (WebGPU's JavaScript form; `layout`: the bind-group layouts' entries, group by
// group).  Each variant becomes a shader module and a pipeline, with those layouts,
// on two devices:
//   core:   Dawn's null backend at feature level 'core' (Tint's full WGSL validation
//           and Dawn's pipeline validation, no driver), the adapter's limits;
//   compat: feature level 'compatibility' on Dawn's OpenGL ES backend (Tint's GLSL
//           output compiled by the GL driver; EGL_PLATFORM=surfaceless finds Mesa
//           llvmpipe without a display), else on the null backend.
// Each mode's entry lists every variant that failed, with Dawn's message, the stage
// that failed (module, layout or pipeline) and its category: 'shader' (invalid) or
// 'limit' (more than the device's limits allow).  Dawn names the first error only;
// where the layout fails, `auto` is what the same pipeline meets on the layout
// derived from the bindings the shader uses (null: it is accepted).  Exit status 0 when the
// report was written, whatever it holds; 2 on a usage or set-up error.
import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { create, globals } from 'webgpu';

Object.assign(globalThis, globals);

const [folder, reportPath] = process.argv.slice(2);
if (!folder || !reportPath) {
  console.error('usage: node check_wgsl.mjs <folder with variants.json> <report.json>');
  process.exit(2);
}
const variants = JSON.parse(readFileSync(join(folder, 'variants.json'), 'utf8'));

// A message naming a device limit: the pipeline is valid WGSL but needs more than this device allows.
const LIMIT = /exceeds the maximum|limit \(|per-stage limit|maxStorage|maxSampled|maxColorAttachment|maxInterStage/i;

function limitsOf(adapter) {
  const out = {};
  for (const key in adapter.limits) {
    if (typeof adapter.limits[key] === 'number') out[key] = adapter.limits[key];
  }
  return out;
}

async function device(backend, featureLevel) {
  const gpu = create([`backend=${backend}`]);
  const adapter = await gpu.requestAdapter({ featureLevel });
  if (!adapter) return null;
  const dev = await adapter.requestDevice({ requiredLimits: limitsOf(adapter) });
  const info = adapter.info;
  const core = dev.features.has('core-features-and-limits');
  const name = [info.vendor, info.architecture, info.device, info.description].filter(Boolean).join(' ');
  return { gpu, dev, adapter: { backend, featureLevel, core, name }, limits: limitsOf(adapter) };
}

function pipeline(dev, v, module, layout) {
  const d = v.descriptor;
  if (v.kind === 'render') {
    const fragment = d.fragment && { ...d.fragment, module };
    return dev.createRenderPipelineAsync({ ...d, label: v.name, layout, vertex: { ...d.vertex, module }, fragment });
  }
  return dev.createComputePipelineAsync({ ...d, label: v.name, layout, compute: { ...d.compute, module } });
}

async function check(dev) {
  const modules = new Map();
  const failures = [];
  const stray = [];
  dev.onuncapturederror = (e) => stray.push(e.error.message);
  for (const v of variants) {
    let m = modules.get(v.file);
    if (!m) {
      const code = readFileSync(join(folder, v.file), 'utf8');
      dev.pushErrorScope('validation');
      const module = dev.createShaderModule({ code, label: v.file });
      const info = await module.getCompilationInfo();
      const err = await dev.popErrorScope();
      const errors = info.messages.filter((x) => x.type === 'error').map((x) => `${x.lineNum}:${x.linePos} ${x.message}`);
      if (err && errors.length === 0) errors.push(err.message);
      m = { module, errors };
      modules.set(v.file, m);
    }
    if (m.errors.length) {
      failures.push({ name: v.name, shader: v.shader, category: 'shader', stage: 'module', message: m.errors.join('\n') });
      continue;
    }
    const d = v.descriptor;
    let layout = 'auto';
    if (d.layout) {
      dev.pushErrorScope('validation');
      layout = dev.createPipelineLayout({ bindGroupLayouts: d.layout.map((entries) => dev.createBindGroupLayout({ entries })) });
      const err = await dev.popErrorScope();
      if (err) {
        const message = err.message;
        // what the shader alone meets: the same pipeline on the layout Dawn derives from the bindings it uses
        const auto = await pipeline(dev, v, m.module, 'auto').then(() => null, (e) => String(e.message || e));
        failures.push({ name: v.name, shader: v.shader, category: LIMIT.test(message) ? 'limit' : 'shader', stage: 'layout', message, auto });
        continue;
      }
    }
    try {
      await pipeline(dev, v, m.module, layout);
    } catch (e) {
      const message = String(e.message || e);
      failures.push({ name: v.name, shader: v.shader, category: LIMIT.test(message) ? 'limit' : 'shader', stage: 'pipeline', message });
    }
  }
  return { failures, stray };
}

const report = { variants: variants.length, modes: {} };
const plan = [
  ['core', [['null', 'core']]],
  ['compat', [['opengles', 'compatibility'], ['null', 'compatibility']]],
];
for (const [mode, tries] of plan) {
  let d = null;
  for (const [backend, level] of tries) {
    d = await device(backend, level).catch(() => null);
    if (d) break;
  }
  if (!d) {
    report.modes[mode] = { adapter: null, error: `no ${mode} adapter from ${tries.map((t) => t[0]).join(', ')}` };
    continue;
  }
  const t0 = performance.now();
  const { failures, stray } = await check(d.dev);
  report.modes[mode] = { adapter: d.adapter, seconds: (performance.now() - t0) / 1e3, failures, stray };
  d.dev.destroy();
}
writeFileSync(reportPath, JSON.stringify(report, null, 1));
process.exit(0);
