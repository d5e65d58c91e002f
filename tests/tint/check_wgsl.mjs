// Compile every pipeline variant of hbao-wgpu with Dawn (its WGSL compiler, Tint) in
// Node, and report what it rejects as JSON.
//
//   node check_wgsl.mjs <folder with variants.json> <report.json>
//
// variants.json is hbao_wgpu/gpu/variants.py's dump: per variant its WGSL file, its
// override constants, its kind (compute: entry point; render: vertex and fragment
// entry points, vertex buffers, colour and depth formats).  Each variant becomes a
// shader module and a pipeline (layout 'auto') on two devices:
//   core:   Dawn's null backend at feature level 'core' (Tint's full WGSL validation
//           and Dawn's pipeline validation, no driver), the adapter's limits;
//   compat: feature level 'compatibility' on Dawn's OpenGL ES backend (Tint's GLSL
//           output compiled by the GL driver; EGL_PLATFORM=surfaceless finds Mesa
//           llvmpipe without a display), else on the null backend.
// Each mode's entry lists every variant that failed, with Dawn's message and its
// category: 'shader' (the module or the pipeline is invalid) or 'limit' (the
// pipeline needs more than the device's limits allow).  Exit status 0 when the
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

function stage(module, entryPoint, constants) {
  return { module, entryPoint, constants };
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
    try {
      if (v.kind === 'render') {
        await dev.createRenderPipelineAsync({
          label: v.name,
          layout: 'auto',
          vertex: { ...stage(m.module, v.entry, v.constants), buffers: v.vertex_buffers },
          fragment: { ...stage(m.module, v.fragment, v.constants), targets: v.targets.map((format) => ({ format })) },
          primitive: { topology: 'triangle-list', cullMode: 'none' },
          depthStencil: { format: v.depth_format, depthWriteEnabled: true, depthCompare: 'greater' },
        });
      } else {
        await dev.createComputePipelineAsync({ label: v.name, layout: 'auto', compute: stage(m.module, v.entry, v.constants) });
      }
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
