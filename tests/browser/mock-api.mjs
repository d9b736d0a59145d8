// A stand-in for `kincal serve` with the API shapes of issue 4, for working on the page before the
// real server exists (node mock-api.mjs PORT). Results are fabricated; the e2e test uses the real
// server unless KINCAL_MOCK=1.
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { spawn } from 'node:child_process';
import os from 'node:os';

// With KINCAL_CLI=path/to/kincal, jobs run `kincal calibrate --json` for real results.
const CLI = process.env.KINCAL_CLI;
const csvDir = fs.mkdtempSync(path.join(os.tmpdir(), 'kincal-mock-'));

function cliArgs(job) {
  const q = job.request;
  const args = ['calibrate', '--data', path.join(csvDir, `${q.dataset_id}.csv`), '--json', '--stage', q.stage || 'identify'];
  if (typeof q.robot === 'string') args.push('--robot', q.robot);
  else {
    const f = path.join(csvDir, `robot-${job.id}.json`);
    fs.writeFileSync(f, JSON.stringify(q.robot));
    args.push('--robot-file', f);
  }
  if (q.params) args.push('--params', q.params.join(','));
  if (q.model) args.push('--model', q.model);
  if (q.calibrate_tool) args.push('--calibrate-tool');
  for (const k of ['solver', 'bounds', 'tool_bound', 'starts', 'seed', 'threshold']) {
    if (q[k] !== undefined && (q.stage === 'assess' || !['starts', 'seed', 'threshold'].includes(k))) args.push(`--${k.replace('_', '-')}`, String(q[k]));
  }
  return args;
}

function runCli(job) {
  const child = spawn(CLI, cliArgs(job), { stdio: ['ignore', 'pipe', 'pipe'] });
  job.child = child;
  Object.assign(job, { status: 'running', started_at: new Date().toISOString(), progress: 0 });
  let out = '';
  let err = '';
  child.stdout.on('data', (b) => { out += b; });
  child.stderr.on('data', (b) => {
    err += b;
    const m = /(\d+)\/(\d+)/.exec(b.toString());
    if (m) job.progress = Number(m[1]) / Number(m[2]);
  });
  const tick = setInterval(() => { if (job.status === 'running' && job.progress < 0.9) job.progress += 0.02; }, 100);
  child.on('close', (code) => {
    clearInterval(tick);
    if (job.status === 'cancelled') return;
    const done = { finished_at: new Date().toISOString() };
    if (code === 0) Object.assign(job, done, { status: 'succeeded', progress: 1, result: JSON.parse(out) });
    else Object.assign(job, done, { status: 'failed', error: err.trim().split('\n').pop() });
  });
}

const here = path.dirname(fileURLToPath(import.meta.url));
const STATIC = path.resolve(here, '../../static');
const HP20D = { name: 'HP20D', joints: [[0, 150, 90, 0], [0, 760, 0, 90], [0, 140, 90, 0], [795, 0, -90, 0], [0, 0, 90, -90], [105, 0, 0, 0]].map(([d, a, alpha, theta]) => ({ d, a, alpha, theta })), tool: { x: 2.549, y: 0.342, z: 70.079, rx: 0, ry: 0, rz: 0 } };
const MH6 = { name: 'MH6', joints: [[0, 150, 90, 0], [0, 614, 0, 90], [0, 155, 90, 0], [640, 0, -90, 0], [0, 0, 90, -90], [95, 0, 0, 0]].map(([d, a, alpha, theta]) => ({ d, a, alpha, theta })), tool: { x: 0.951, y: -149.92, z: 138.04, rx: 0, ry: 0, rz: 0 } };
const robots = { HP20D, MH6 };
const datasets = [];
const jobs = [];

// POST /api/models as the real server answered it for the presets (recorded into
// models-fixture.json); the mock has no model builder of its own.
const MODELS = JSON.parse(fs.readFileSync(path.join(path.dirname(fileURLToPath(import.meta.url)), 'models-fixture.json'), 'utf8'));

function models(robot) {
  return MODELS[`${robot}/1`].models.filter((m) => m.model !== 'dh');
}

function rng(seed) { let s = seed >>> 0 || 1; return () => ((s = (s * 1664525 + 1013904223) >>> 0) / 2 ** 32); }

function nominalOf(robot, name) {
  const t = /^tool_(\w+)$/.exec(name);
  if (t) return robot.tool[t[1]];
  const m = /^(d|a|alpha|theta)(\d+)$/.exec(name);
  return robot.joints[Number(m[2]) - 1][m[1]];
}

function result(job) {
  const req = job.request;
  const robot = typeof req.robot === 'object' ? req.robot : robots[req.robot];
  const r = rng(job.id * 7 + 3);
  const unit = (n) => (/^(alpha|theta)|^tool_r/.test(n) ? 'deg' : 'mm');
  if (req.stage === 'assess') {
    const bad = new Set(['theta1', 'd6', 'theta6', 'tool_z']);
    return { stage: 'assess', method: '3d', robot: robot.name, starts: req.starts ?? 50, threshold: req.threshold ?? 0.1,
      parameters: req.params.map((name) => { const v = bad.has(name) ? 1 + r() * 1.3 : r() * 0.006; const nom = nominalOf(robot, name); return { name, unit: unit(name), nominal: nom, mean: nom + (r() - 0.5), variance: v, min: nom - Math.sqrt(v) * 2, max: nom + Math.sqrt(v) * 2, flagged: bad.has(name) }; }),
      solutions: Array.from({ length: req.starts ?? 50 }, () => ({ cost: 0.031 + r() * 1e-6, iterations: 8 + Math.floor(r() * 10) })),
      identifiability: { rank: req.params.length - 3, condition_number: 3.2e16, unidentifiable: ['theta1'], dependent_groups: [['d6', 'tool_z'], ['theta6', 'tool_x', 'tool_y']], recommended: req.params.filter((p) => !bad.has(p)) }, elapsed_ms: 312 };
  }
  const n = 60;
  const before = Array.from({ length: n }, () => 0.5 + r() * 3);
  return { method: '3d', robot: robot.name, solver: req.solver || 'tr',
    parameters: req.params.map((name) => { const nom = nominalOf(robot, name); const d = (r() - 0.5) * 2; const est = name.startsWith('theta') ? d : nom + d; return { name, unit: unit(name), nominal: nom, estimate: est, delta: d, std_error: r() * 0.004, at_bound: name === 'tool_x' }; }),
    rms_before_mm: 2.1234, rms_after_mm: 0.0213, max_before_mm: 3.71, max_after_mm: 0.061, iterations: 9, evaluations: 11, termination: 'step below tolerance', converged: true,
    cost_history: [4.1e3, 2.2e2, 11.3, 0.52, 0.048, 0.0312, 0.031201, 0.0312, 0.0312, 0.0312], correlation: [], elapsed_ms: 0.42,
    point_residuals_before_mm: before, point_residuals_after_mm: before.map(() => r() * 0.05) };
}

function send(res, code, body, headers = {}) {
  res.writeHead(code, { 'Content-Type': 'application/json', ...headers });
  res.end(JSON.stringify(body));
}

function readBody(req) {
  return new Promise((ok) => { const parts = []; req.on('data', (c) => parts.push(c)); req.on('end', () => ok(Buffer.concat(parts))); });
}

function parseCsv(text) {
  const lines = text.replace(/^\uFEFF/, '').split(/\r?\n/).filter((l) => l.trim());
  const head = lines[0].split(',').map((s) => s.trim());
  const kind = head.includes('x') ? '3d' : head.includes('r') ? '1d' : null;
  if (!kind) return { error: 'line 1: header must be q1..qn,x,y,z or q1..qn,r' };
  for (let i = 1; i < lines.length; i++) {
    const cells = lines[i].split(',');
    if (cells.length !== head.length) return { error: `line ${i + 1}: expected ${head.length} columns, found ${cells.length}` };
    const bad = cells.findIndex((c) => !Number.isFinite(Number(c)) || c.trim() === '');
    if (bad >= 0) return { error: `line ${i + 1}, column ${bad + 1}: '${cells[bad]}' is not a number` };
  }
  return { kind, points: lines.length - 1, joints: head.filter((h) => /^q\d+$/.test(h)).length };
}

const server = http.createServer(async (req, res) => {
  const url = new URL(req.url, 'http://x');
  const p = url.pathname;
  if (p === '/healthz') return send(res, 200, { status: 'ok' });
  if (p === '/api/me' && req.method === 'GET') return send(res, 200, { accounts: false, name: null, role: 'admin' });
  if (p === '/api/robots' && req.method === 'GET') return send(res, 200, Object.values(robots).map((r) => ({ name: r.name, joints: r.joints.length, source: ['HP20D', 'MH6'].includes(r.name) ? 'preset' : 'saved' })));
  if (p === '/api/models' && req.method === 'POST') {
    const q = JSON.parse(await readBody(req));
    const found = typeof q.robot === 'string' && MODELS[`${q.robot.toUpperCase()}/${q.targets || 1}`];
    return found ? send(res, 200, found) : send(res, 501, { error: 'the mock knows the models of the presets only (run against kincal serve)' });
  }
  if (p === '/api/robots' && req.method === 'POST') { const r = JSON.parse(await readBody(req)); robots[r.name] = r; return send(res, 201, r); }
  let m = /^\/api\/robots\/(.+)$/.exec(p);
  if (m) {
    const r = robots[decodeURIComponent(m[1])];
    const preset = r && ['HP20D', 'MH6'].includes(r.name);
    return r ? send(res, 200, { name: r.name, source: preset ? 'preset' : 'saved', joints: r.joints.length, owner: null, spec: r, models: preset ? models(r.name) : [] }) : send(res, 404, { error: 'unknown robot' });
  }
  if (p === '/api/datasets' && req.method === 'GET') return send(res, 200, datasets);
  if (p === '/api/datasets' && req.method === 'POST') {
    const raw = (await readBody(req)).toString();
    const fm = /name="file"[^\r\n]*\r\n(?:[^\r\n]+\r\n)*\r\n([\s\S]*?)\r\n--/.exec(raw);
    const parsed = parseCsv(fm ? fm[1] : raw);
    if (parsed.error) return send(res, 422, { error: parsed.error });
    const nm = /name="name"\r\n\r\n([^\r\n]*)/.exec(raw);
    const d = { id: datasets.length + 1, name: nm ? nm[1] : 'data', ...parsed, created_at: new Date().toISOString() };
    fs.writeFileSync(path.join(csvDir, `${d.id}.csv`), fm ? fm[1] : raw);
    datasets.unshift(d);
    return send(res, 201, d);
  }
  if (p === '/api/jobs' && req.method === 'GET') return send(res, 200, jobs.map(({ result: _r, child: _c, ...j }) => j));
  if (p === '/api/jobs' && req.method === 'POST') {
    const body = JSON.parse(await readBody(req));
    const job = { id: jobs.length + 1, status: 'queued', progress: 0, created_at: new Date().toISOString(), started_at: null, finished_at: null, error: null, request: body, result: null };
    jobs.unshift(job);
    if (CLI) {
      runCli(job);
      return send(res, 202, { id: job.id, status: 'queued' }, { Location: `/api/jobs/${job.id}` });
    }
    const t0 = Date.now();
    const dur = body.stage === 'assess' ? 2500 : 800;
    const iv = setInterval(() => {
      if (job.status === 'cancelled') return clearInterval(iv);
      const f = (Date.now() - t0) / dur;
      if (f >= 1) { clearInterval(iv); Object.assign(job, { status: 'succeeded', progress: 1, finished_at: new Date().toISOString(), result: result(job) }); }
      else Object.assign(job, { status: 'running', progress: f, started_at: job.started_at || new Date().toISOString() });
    }, 100);
    return send(res, 202, { id: job.id, status: 'queued' }, { Location: `/api/jobs/${job.id}` });
  }
  m = /^\/api\/jobs\/(\d+)(\/cancel)?$/.exec(p);
  if (m) {
    const job = jobs.find((j) => j.id === Number(m[1]));
    if (!job) return send(res, 404, { error: 'unknown job' });
    if (m[2] && !['succeeded', 'failed'].includes(job.status)) {
      job.status = 'cancelled';
      job.finished_at = new Date().toISOString();
      if (job.child) job.child.kill('SIGTERM');
    }
    const { child: _c, ...view } = job;
    return send(res, 200, view);
  }
  const file = path.join(STATIC, p === '/' ? 'index.html' : p);
  if (!file.startsWith(STATIC) || !fs.existsSync(file)) return send(res, 404, { error: 'not found' });
  const type = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css' }[path.extname(file)] || 'application/octet-stream';
  res.writeHead(200, { 'Content-Type': type });
  fs.createReadStream(file).pipe(res);
});

export function startMock(port = 0) {
  return new Promise((ok) => server.listen(port, '127.0.0.1', () => ok(server)));
}

if (process.argv[1] === fileURLToPath(import.meta.url)) {
  const s = await startMock(Number(process.argv[2] || 8099));
  console.log(`mock kincal API on http://127.0.0.1:${s.address().port}`);
}
