// End-to-end test of the GUI in a real headless Chromium (playwright-core driving /usr/bin/chromium).
// Starts `kincal serve` itself (KINCAL_BIN, default target/debug/kincal) on a free port with a temp
// database and --static-dir static, makes a simulated HP20D CSV (`kincal simulate`, or the JS
// fallback in simulate.mjs), then drives the page: upload, DH(-) + tool, Stage 2 compared with
// GET /api/jobs/{id}, Stage 1 with 14 parameters and "Freeze flagged". Screenshots go to
// tests/browser/screenshots/. KINCAL_MOCK=1 runs against mock-api.mjs instead of the server
// (with KINCAL_CLI=path/to/kincal the mock runs `kincal calibrate --json` for real results).

import { chromium } from 'playwright-core';
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { simulateCsv } from './simulate.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../..');
const shots = path.join(here, 'screenshots');
const BIN = path.resolve(root, process.env.KINCAL_BIN || 'target/debug/kincal');
// `simulate` may live in another build than `serve` while the branches are apart.
const SIM_BIN = path.resolve(root, process.env.KINCAL_SIM_BIN || process.env.KINCAL_BIN || 'target/debug/kincal');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const MOCK = process.env.KINCAL_MOCK === '1';
const JOB_TIMEOUT = Number(process.env.KINCAL_JOB_TIMEOUT_MS || 180_000);
const STAGE1_PARAMS = ['a1', 'a2', 'a3', 'd4', 'd6', 'theta1', 'theta2', 'theta3', 'theta4', 'theta5', 'theta6', 'tool_x', 'tool_y', 'tool_z'];
const TABLE_3_2 = ['a1', 'a2', 'theta2', 'a3', 'theta3', 'd4', 'theta4', 'theta5', 'tool_x', 'tool_y', 'tool_z'];

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'kincal-e2e-'));

// KINCAL_E2E_PG=postgres://USER@HOST:PORT (a server on which USER may CREATE DATABASE) runs every
// server of this test on a PostgreSQL database of its own instead of a SQLite file.
const PG = process.env.KINCAL_E2E_PG ? process.env.KINCAL_E2E_PG.replace(/\/+$/, '') : '';

/** The `--db` of a server of this test: a file in `tmp`, or a new PostgreSQL database. */
function dbFor(file) {
  if (!PG) return path.join(tmp, file);
  const name = `e2e_${file.replace(/\W/g, '_')}_${process.pid}_${Date.now()}`;
  const r = spawnSync('psql', [`${PG}/postgres`, '-qc', `CREATE DATABASE ${name}`], { encoding: 'utf8', timeout: 30_000 });
  if (r.status !== 0) throw new Error(`CREATE DATABASE ${name}: ${r.stderr}`);
  return `${PG}/${name}`;
}
const results = [];
let server = null;
let serverLog = '';
let base = '';
let context = null;
/** CSP violations reported by the pages (`control`: from the deliberate-violation page). */
const cspViolations = [];
const controlPages = new Set();
const EXPECTED_CSP = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

function log(...a) { console.log('[e2e]', ...a); }

function freePort() {
  return new Promise((ok, fail) => {
    const s = net.createServer();
    s.unref();
    s.on('error', fail);
    s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => ok(port)); });
  });
}

function help(sub, bin = BIN) {
  const r = spawnSync(bin, [sub, '--help'], { encoding: 'utf8', timeout: 20_000 });
  return r.status === 0 ? `${r.stdout}${r.stderr}` : null;
}

/** A simulated HP20D 3D CSV: the lead's simulator when the binary has it, else ours. */
let validationCsv = null;

function makeCsv() {
  if ((!MOCK || process.env.KINCAL_SIM_BIN) && fs.existsSync(SIM_BIN) && help('simulate', SIM_BIN)) {
    const out = path.join(tmp, 'sim');
    const r = spawnSync(SIM_BIN, ['simulate', '--robot', 'HP20D', '--kind', '3d', '--points', '60', '--noise', '0.02', '--seed', '1', '--out', out], { encoding: 'utf8', timeout: 60_000 });
    if (r.status === 0) {
      const csvs = fs.readdirSync(out).filter((f) => f.endsWith('.csv')).sort();
      const pick = csvs.find((f) => /calib/i.test(f)) || csvs.find((f) => !/valid/i.test(f)) || csvs[0];
      const val = csvs.find((f) => /valid/i.test(f));
      if (val) validationCsv = path.join(out, val);
      if (pick) {
        log(`simulated with ${path.relative(root, SIM_BIN) || SIM_BIN} simulate: ${csvs.join(', ')} -> ${pick}`);
        return path.join(out, pick);
      }
    }
    log(`kincal simulate failed (${r.status}): ${r.stderr.trim().split('\n').pop()}; using the JS simulator`);
  } else {
    log('kincal simulate not available; using the JS simulator');
  }
  const file = path.join(tmp, 'hp20d-sim.csv');
  fs.writeFileSync(file, simulateCsv({ points: 60, noise: 0.02, seed: 1 }));
  validationCsv = path.join(tmp, 'hp20d-validation.csv');
  fs.writeFileSync(validationCsv, simulateCsv({ points: 30, noise: 0.02, seed: 2 }));
  return file;
}

async function startServer() {
  const port = await freePort();
  if (MOCK) {
    if (process.env.KINCAL_CLI) log(`mock API running jobs with ${process.env.KINCAL_CLI} calibrate --json`);
    const { startMock } = await import('./mock-api.mjs');
    const s = await startMock(port);
    server = { kill: () => s.close() };
    return `http://127.0.0.1:${port}`;
  }
  if (!fs.existsSync(BIN)) throw new Error(`no kincal binary at ${BIN} (set KINCAL_BIN)`);
  // `KINCAL_BIN serve ...`, or a stand-alone server binary whose own flags are serve's.
  let h = help('serve');
  let sub = ['serve'];
  if (h === null) {
    const r = spawnSync(BIN, ['--help'], { encoding: 'utf8', timeout: 20_000 });
    if (r.status === 0 && /--db\b/.test(r.stdout)) { h = r.stdout; sub = []; }
    else throw new Error(`${BIN} has no serve subcommand (and is not a server binary)`);
  }
  const args = [...sub, '--addr', `127.0.0.1:${port}`, '--db', dbFor('e2e.db')];
  if (/--static-dir/.test(h)) args.push('--static-dir', path.join(root, 'static'));
  else if (/--static\b/.test(h)) args.push('--static', path.join(root, 'static'));
  log(`starting ${BIN} ${args.join(' ')}`);
  server = spawn(BIN, args, { cwd: root, stdio: ['ignore', 'pipe', 'pipe'], env: { ...process.env, RUST_LOG: process.env.RUST_LOG || 'info' } });
  const keep = (b) => { serverLog = (serverLog + b.toString()).slice(-20_000); };
  server.stdout.on('data', keep);
  server.stderr.on('data', keep);
  const url = `http://127.0.0.1:${port}`;
  const t0 = Date.now();
  while (Date.now() - t0 < 30_000) {
    if (server.exitCode !== null) throw new Error(`server exited with ${server.exitCode}:\n${serverLog}`);
    try {
      const r = await fetch(`${url}/api/robots`);
      if (r.ok) return url;
    } catch { /* not up yet */ }
    await new Promise((r) => setTimeout(r, 200));
  }
  throw new Error(`server did not answer within 30 s:\n${serverLog}`);
}

async function apiJson(p) {
  const r = await fetch(`${base}${p}`);
  if (!r.ok) throw new Error(`GET ${p}: ${r.status} ${await r.text()}`);
  return r.json();
}

function assert(cond, msg) { if (!cond) throw new Error(msg); }

/** The displayed text equals the API's value to the precision shown. */
function matchesDisplayed(shown, value) {
  const s = shown.trim();
  if (s === '—') return value === null || value === undefined || !Number.isFinite(value);
  if (typeof value !== 'number') return false;
  const m = /^(-?\d+)(?:\.(\d+))?(?:e([+-]?\d+))?$/i.exec(s.replace(/\s.*$/, ''));
  if (!m) return false;
  const decimals = m[2] ? m[2].length : 0;
  const exp = m[3] ? Number(m[3]) : 0;
  const tol = 0.5 * 10 ** (exp - decimals) * (1 + 1e-9) + 1e-15;
  return Math.abs(Number(s.replace(/\s.*$/, '')) - value) <= tol;
}

async function test(name, fn) {
  const t0 = Date.now();
  try {
    await fn();
    results.push({ name, ok: true });
    log(`PASS ${name} (${((Date.now() - t0) / 1000).toFixed(1)} s)`);
  } catch (e) {
    results.push({ name, ok: false });
    log(`FAIL ${name}: ${e.stack || e}`);
  }
}

/** Presses a model button and waits for the server's model (POST /api/models) to fill the grid. */
async function pickModel(page, button) {
  await page.click(button);
  await page.waitForSelector('#param-grid[aria-busy="false"]', { timeout: 15_000 });
}

async function checkedParams(page) {
  return page.$$eval('#param-grid input[data-param]', (xs) => xs.filter((x) => x.checked).map((x) => x.dataset.param).sort());
}

async function waitForJobResult(page, stage, previousId) {
  await page.waitForFunction(([st, prev]) => {
    if (!document.getElementById('run-error').hidden) return true;
    const r = document.getElementById('results');
    return r && r.dataset.jobId && r.dataset.jobId !== prev && (r.dataset.stage === st || r.querySelector('#job-error, #job-cancelled'));
  }, [stage, previousId], { timeout: JOB_TIMEOUT, polling: 200 });
  assert(await page.isHidden('#run-error'), `run refused: ${await page.textContent('#run-error')}`);
  const id = await page.$eval('#results', (r) => r.dataset.jobId);
  const err = await page.$('#job-error');
  if (err) throw new Error(`job ${id} failed: ${await err.textContent()}`);
  return id;
}

const AXE = path.join(here, 'node_modules/axe-core/axe.min.js');

/** axe-core's serious and critical violations on the page, as 'rule: target' lines. */
async function axeViolations(page) {
  // Served from the page's own origin through a route: the CSP refuses an inline script.
  const url = new URL('/__e2e__/axe.min.js', page.url()).href;
  await page.route(url, (r) => r.fulfill({ path: AXE, contentType: 'text/javascript' }));
  await page.addScriptTag({ url });
  const v = await page.evaluate(async () => {
    const r = await window.axe.run(document, { resultTypes: ['violations'] });
    return r.violations.filter((x) => x.impact === 'serious' || x.impact === 'critical')
      .map((x) => ({ id: x.id, impact: x.impact, help: x.help, nodes: x.nodes.map((n) => n.target.join(' ')).slice(0, 5), count: x.nodes.length }));
  });
  return v.map((x) => `${x.id} (${x.impact}, ${x.count} nodes: ${x.help}): ${x.nodes.join(' | ')}`);
}

async function shoot(page, name, fullPage = true) {
  const file = path.join(shots, name);
  await page.screenshot({ path: file, fullPage });
  log(`screenshot ${path.relative(root, file)}`);
}

async function main() {
  fs.mkdirSync(shots, { recursive: true });
  base = await startServer();
  log(`server at ${base}`);
  const csv = makeCsv();
  context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1280, height: 800 },
    acceptDownloads: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  // Browser protections: every securitypolicyviolation event of every page, from the start.
  await context.exposeBinding('__kincalCspViolation', ({ page: from }, v) => cspViolations.push({ ...v, control: controlPages.has(from) }));
  await context.addInitScript(() => {
    document.addEventListener('securitypolicyviolation', (e) => {
      window.__kincalCspViolation({ directive: e.violatedDirective, blocked: e.blockedURI, source: e.sourceFile, line: e.lineNumber, sample: e.sample, url: document.URL });
    }, true);
  });
  const page = context.pages()[0] || (await context.newPage());
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  // A refused upload logs "Failed to load resource ... 422": expected, the page shows it.
  page.on('console', (m) => { if (m.type() === 'error' && !/status of 4\d\d/.test(m.text())) pageErrors.push(m.text()); });
  await page.goto(base, { waitUntil: 'load' });
  await page.waitForSelector('body[data-ready="true"]', { timeout: 20_000 });

  let stage2Id = '';
  let stage1Id = '';

  await test('page loads, lists HP20D and shows its 30-parameter grid and the non-geometric group', async () => {
    const robots = await page.$$eval('#robot-select option', (os) => os.map((o) => o.value));
    assert(robots.includes('HP20D'), `robots listed: ${robots}`);
    await page.selectOption('#robot-select', 'HP20D');
    await page.waitForSelector('#robot-card[data-loaded="HP20D"]');
    const n = await page.$$eval('#param-grid tr:not(.nongeo-row) input[data-param]', (xs) => xs.length);
    assert(n === 30, `grid has ${n} geometric checkboxes, expected 30`);
    // The non-geometric group: c1..c6 on one row, h{i}_s{k}, h{i}_c{k} (k = 1, 2) per joint.
    const groups = await page.$$eval('#param-grid tr.nongeo-row', (trs) => trs.map((tr) => [...tr.querySelectorAll('input[data-param]')].map((i) => i.dataset.param)));
    assert(groups.length === 7, `the non-geometric group has ${groups.length} rows, expected 7`);
    assert(JSON.stringify(groups[0]) === JSON.stringify(['c1', 'c2', 'c3', 'c4', 'c5', 'c6']), `compliance row: ${groups[0]}`);
    assert(JSON.stringify(groups[2]) === JSON.stringify(['h2_s1', 'h2_c1', 'h2_s2', 'h2_c2']), `joint 2's harmonics: ${groups[2]}`);
    // A new calibration starts on Auto, the recipe for real data.
    await page.waitForSelector('#model-auto[aria-pressed="true"]');
    assert(!(await page.$eval('#auto-note', (e) => e.hidden)), 'the Auto note is hidden on a new calibration');
  });

  await test('a malformed CSV dropped on the page is refused with its line number shown', async () => {
    const bad = 'q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,7,8,9\n1,2,3,4,5,6,7,8\n';
    const dt = await page.evaluateHandle((text) => {
      const d = new DataTransfer();
      d.items.add(new File([text], 'bad.csv', { type: 'text/csv' }));
      return d;
    }, bad);
    await page.dispatchEvent('#drop-zone', 'dragover', { dataTransfer: dt });
    await page.dispatchEvent('#drop-zone', 'drop', { dataTransfer: dt });
    await page.waitForSelector('#dataset-error:not([hidden])', { timeout: 15_000 });
    const msg = await page.textContent('#dataset-error');
    assert(/line\s*3/i.test(msg), `error does not name line 3: ${msg}`);
  });

  await test('Stage 2 with DH(-) and the tool: the result table shows what the API returns', async () => {
    await page.setInputFiles('#csv-file', csv);
    await page.waitForSelector('#dataset-info [data-field="points"]', { timeout: 15_000 });
    const points = await page.textContent('#dataset-info [data-field="points"]');
    const kind = await page.textContent('#dataset-info [data-field="kind"]');
    assert(Number(points) >= 22 && kind.trim() === '3D', `dataset shows kind ${kind}, points ${points}`);
    if (validationCsv) {
      await page.click('#validation-details summary');
      await page.setInputFiles('#validation-file', validationCsv);
      await page.waitForSelector('#validation-info [data-field="points"]', { timeout: 15_000 });
    }
    await shoot(page, 'start-1280x800.png', false);
    if (!(await page.isChecked('#calibrate-tool'))) await page.check('#calibrate-tool');
    await pickModel(page, '#model-dh-');
    const chosen = await checkedParams(page);
    assert(JSON.stringify(chosen) === JSON.stringify([...TABLE_3_2].sort()), `DH(-) with tool gave ${chosen}`);
    const frozenTitle = await page.getAttribute('[data-cell="theta1"]', 'title');
    assert(/frozen/i.test(frozenTitle || '') && frozenTitle.length > 20, `theta1 hover says: ${frozenTitle}`);
    await page.click('#run-stage2');
    stage2Id = await waitForJobResult(page, 'identify', '');
    const job = await apiJson(`/api/jobs/${stage2Id}`);
    assert(job.status === 'succeeded', `job ${stage2Id} is ${job.status}`);
    assert(job.result && Array.isArray(job.result.parameters), `the API's result has no parameters: ${JSON.stringify(job.result).slice(0, 300)}`);
    await page.waitForSelector('#result-table tbody tr[data-param]');
    if (validationCsv) {
      const vid = await page.textContent('#validation-info [data-field="id"]');
      const sent = job.request && job.request.validation_dataset_id;
      log(`validation dataset ${vid}: the job's request ${sent === undefined ? 'has no validation_dataset_id' : `carries validation_dataset_id ${sent}`}`);
    }
    const params = job.result && job.result.parameters;
    assert(Array.isArray(params), `the API's result has no parameters: ${JSON.stringify(job.result).slice(0, 300)}`);
    assert(JSON.stringify(params.map((p) => p.name).sort()) === JSON.stringify(chosen), `API estimated ${params.map((p) => p.name)}`);
    const rows = await page.$$eval('#result-table tbody tr[data-param]', (trs) => trs.map((tr) => ({
      name: tr.dataset.param,
      cells: Object.fromEntries([...tr.querySelectorAll('td[data-col]')].map((td) => [td.dataset.col, td.textContent.trim()])),
    })));
    assert(rows.length === params.length, `table has ${rows.length} rows, API ${params.length}`);
    let compared = 0;
    for (const p of params) {
      const row = rows.find((r) => r.name === p.name);
      assert(row, `no row for ${p.name}`);
      for (const col of ['nominal', 'estimate', 'delta', 'std_error']) {
        assert(matchesDisplayed(row.cells[col], p[col]), `${p.name}.${col}: shown ${row.cells[col]}, API ${p[col]}`);
        compared++;
      }
      assert((row.cells.at_bound.includes('at bound')) === (p.at_bound === true), `${p.name}.at_bound: shown '${row.cells.at_bound}', API ${p.at_bound}`);
    }
    const stats = await page.$$eval('#residual-stats tr[data-stat]', (trs) => trs.map((tr) => [tr.dataset.stat, tr.querySelector('[data-col="before"]').textContent, tr.querySelector('[data-col="after"]').textContent]));
    for (const [stat, before, after] of stats) {
      assert(matchesDisplayed(before, job.result[`${stat}_before_mm`]), `${stat} before: shown ${before}, API ${job.result[`${stat}_before_mm`]}`);
      assert(matchesDisplayed(after, job.result[`${stat}_after_mm`]), `${stat} after: shown ${after}, API ${job.result[`${stat}_after_mm`]}`);
      compared += 2;
    }
    log(`stage 2 job ${stage2Id}: ${compared} displayed values match the API (rms ${job.result.rms_before_mm} -> ${job.result.rms_after_mm} mm, ${job.result.iterations} iterations)`);
    await page.waitForSelector('#plot-cost svg');
    if (!MOCK) {
      // One small plot per joint of the remaining error against the angle, as the report has.
      await page.waitForSelector('#joint-plots figure.joint-plot svg', { timeout: 15_000 });
      const jr = await apiJson(`/api/jobs/${stage2Id}/joint-residuals`);
      const plots = await page.$$eval('#joint-plots figure.joint-plot', (fs) => fs.map((f) => ({ id: f.id, points: Number(f.dataset.points), dots: f.querySelectorAll('circle').length, title: f.querySelector('figcaption').textContent })));
      assert(plots.length === jr.joints, `${plots.length} joint plots for ${jr.joints} joints`);
      for (const [k, p] of plots.entries()) {
        assert(p.id === `plot-joint-${k + 1}` && p.points === jr.residuals_mm.length && p.dots === p.points, `joint plot ${k + 1}: ${JSON.stringify(p)} for ${jr.residuals_mm.length} points`);
        assert(p.title.includes(`R² ${jr.r2[k].toFixed(2)}`), `joint plot ${k + 1} title ${p.title}, R² ${jr.r2[k]}`);
      }
      log(`joint plots: ${plots.length} plots of ${jr.residuals_mm.length} ${jr.points_from} points`);
    }
    await shoot(page, 'stage2-1280x800.png', false);
    await shoot(page, 'stage2-1280-full.png');
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#download-csv')]);
    const text = fs.readFileSync(await dl.path(), 'utf8');
    assert(text.startsWith('name,unit,nominal,estimate,delta,std_error,at_bound'), `CSV download starts: ${text.slice(0, 60)}`);
    const reportHref = await page.getAttribute('#report-link', 'href');
    const report = await page.request.get(new URL(reportHref, page.url()).href);
    assert(report.ok() && (await report.text()).includes('Calibration report'), `report link ${reportHref} does not serve the report`);
    const [urdf] = await Promise.all([page.waitForEvent('download'), page.click('#export-urdf')]);
    const urdfText = fs.readFileSync(await urdf.path(), 'utf8');
    assert(urdfText.includes('<robot name="HP20D_calibrated">'), `URDF export starts: ${urdfText.slice(0, 80)}`);
  });

  await test('a joints file with three positions files (three reflectors) gives one tool line per target, calibrated together', async () => {
    // The simulated CSV split into a joints file and one positions file per reflector (the
    // same points for each: plumbing, not physics).
    const lines = fs.readFileSync(csv, 'utf8').trim().split(/\r?\n/).slice(1).map((l) => l.split(','));
    const jfile = path.join(tmp, 'joints.txt');
    fs.writeFileSync(jfile, lines.map((c) => c.slice(0, 6).join(' ')).join('\n') + '\n');
    const pfiles = [1, 2, 3].map((k) => {
      const f = path.join(tmp, `smr${k}.txt`);
      fs.writeFileSync(f, lines.map((c) => c.slice(6, 9).join(' ')).join('\n') + '\n');
      return f;
    });
    const before = await page.$eval('#dataset-select', (s) => s.value);
    await page.selectOption('#robot-select', 'HP20D');
    await page.waitForSelector('#robot-card[data-loaded="HP20D"]');
    if (!(await page.isVisible('#joints-file'))) await page.click('#format-details summary');
    await page.setInputFiles('#joints-file', jfile);
    await page.setInputFiles('#positions-file', pfiles);
    await page.click('#upload-pair');
    await page.waitForSelector('#dataset-info [data-field="targets"]', { timeout: 15_000 });
    const targets = await page.textContent('#dataset-info [data-field="targets"]');
    assert(/^3:/.test(targets.trim()), `dataset shows targets '${targets}'`);
    const toolRows = await page.$$eval('#param-grid tr.tool-row', (trs) => trs.map((tr) => [...tr.querySelectorAll('input[data-param]')].map((i) => i.dataset.param)));
    assert(toolRows.length === 3, `the grid has ${toolRows.length} tool lines, expected one per target`);
    assert(JSON.stringify(toolRows[2]) === JSON.stringify(['tool3_x', 'tool3_y', 'tool3_z']), `third tool line: ${toolRows[2]}`);
    if (!(await page.isChecked('#calibrate-tool'))) await page.check('#calibrate-tool');
    await pickModel(page, '#model-dh-');
    const chosen = await checkedParams(page);
    for (const p of ['tool_x', 'tool2_x', 'tool2_z', 'tool3_y']) assert(chosen.includes(p), `DH(-) with the tool lacks ${p}: ${chosen}`);
    await page.click('#run-stage2');
    const id = await waitForJobResult(page, 'identify', stage2Id);
    const job = await apiJson(`/api/jobs/${id}`);
    assert(job.status === 'succeeded', `job ${id} is ${job.status}: ${job.error || ''}`);
    const names = job.result.parameters.map((p) => p.name).sort();
    assert(JSON.stringify(names) === JSON.stringify(chosen), `API estimated ${names}, the grid checked ${chosen}`);
    await page.waitForSelector('#result-table tbody tr[data-param="tool3_z"]');
    log(`three-target job ${id}: ${names.length} parameters, rms ${job.result.rms_before_mm} -> ${job.result.rms_after_mm} mm`);
    await shoot(page, 'targets-1280x800.png', false);
    // Back to the one-target dataset: one tool line again.
    await page.selectOption('#dataset-select', before);
    const back = await page.$$eval('#param-grid tr.tool-row', (trs) => trs.length);
    assert(back === 1, `after choosing the one-target dataset the grid has ${back} tool lines`);
    await page.click('#format-details summary');
  });

  await test('a ticked compliance c2 is sent in params and estimated; the non-geometric group starts frozen', async () => {
    if (!(await page.isChecked('#calibrate-tool'))) await page.check('#calibrate-tool');
    await pickModel(page, '#model-dh-');
    const frozen = await page.$$eval('#param-grid tr.nongeo-row input[data-param]', (xs) => xs.filter((x) => x.checked).map((x) => x.dataset.param));
    assert(frozen.length === 0, `DH(-) ticks non-geometric terms: ${frozen}`);
    const why = await page.getAttribute('[data-cell="c2"]', 'title');
    // The reason comes from the server's model builder (the mock has none).
    assert(/frozen/i.test(why || '') && (MOCK || /non-geometric/i.test(why || '')), `c2 hover says: ${why}`);
    await page.check('[data-param="c2"]');
    const chosen = await checkedParams(page);
    assert(chosen.includes('c2'), `c2 is not checked: ${chosen}`);
    const shownId = await page.$eval('#results', (r) => r.dataset.jobId || '');
    const sent = page.waitForRequest((r) => r.method() === 'POST' && new URL(r.url()).pathname === '/api/jobs');
    await page.click('#run-stage2');
    const body = JSON.parse((await sent).postData() || '{}');
    assert(Array.isArray(body.params) && body.params.includes('c2'), `the request's params: ${JSON.stringify(body.params)}`);
    assert(JSON.stringify([...body.params].sort()) === JSON.stringify(chosen), `params ${body.params}, grid ${chosen}`);
    const id = await waitForJobResult(page, 'identify', shownId);
    const job = await apiJson(`/api/jobs/${id}`);
    assert(job.request.params.includes('c2'), `stored request ${JSON.stringify(job.request)}`);
    assert(job.status === 'succeeded', `job ${id} is ${job.status}: ${job.error || ''}`);
    const names = job.result.parameters.map((p) => p.name);
    assert(names.includes('c2'), `API estimated ${names}`);
    await page.waitForSelector('#result-table tbody tr[data-param="c2"]');
    log(`job ${id} with c2: ${names.length} parameters, rms ${job.result.rms_before_mm} -> ${job.result.rms_after_mm} mm`);
  });

  await test('Auto: Stage 2 chooses the parameters by cross-validation and lists every candidate', async () => {
    await pickModel(page, '#model-auto');
    assert((await checkedParams(page)).length === 0, 'Auto leaves the choice to the server');
    assert(await page.isVisible('#auto-note'), 'the Auto note is shown');
    assert(await page.isDisabled('#run-stage1'), 'Stage 1 is disabled under Auto');
    const before = await page.textContent('#results').catch(() => '');
    const shownId = await page.$eval('#results', (r) => r.dataset.jobId || '');
    await page.click('#run-stage2');
    const id = await waitForJobResult(page, 'identify', shownId);
    assert(id && id !== shownId, `no new job (${id}); page said: ${before.slice(0, 80)}`);
    const job = await apiJson(`/api/jobs/${id}`);
    assert(job.status === 'succeeded', `auto job ${id} is ${job.status}: ${job.error}`);
    assert(job.request.model === 'auto' && job.request.params === undefined, `request sent ${JSON.stringify(job.request)}`);
    assert(job.result.targets.length === 1, `the one-target dataset is chosen again: ${JSON.stringify(job.result.targets)}`);
    const a = job.result.auto;
    assert(a && Array.isArray(a.candidates) && a.candidates.length >= 4, `no auto section: ${JSON.stringify(job.result).slice(0, 200)}`);
    await page.waitForSelector('#auto-table tbody tr[data-candidate]');
    const shown = await page.$$eval('#auto-table tbody tr[data-candidate]', (trs) => trs.map((tr) => ({ name: tr.dataset.candidate, chosen: tr.classList.contains('chosen'), cv: tr.querySelector('[data-col="cv"]').textContent.trim() })));
    assert(shown.length === a.candidates.length, `table shows ${shown.length} candidates, API ${a.candidates.length}`);
    assert(shown.filter((r) => r.chosen).map((r) => r.name).join() === a.chosen, `chosen row ${JSON.stringify(shown.filter((r) => r.chosen))}, API ${a.chosen}`);
    for (const c of a.candidates) {
      const row = shown.find((r) => r.name === c.name);
      assert(row && (c.cv_rms_mm === null ? row.cv === '—' : matchesDisplayed(row.cv, c.cv_rms_mm)), `${c.name}: shown ${row && row.cv}, API ${c.cv_rms_mm}`);
    }
    const rows = await page.$$eval('#result-table tbody tr[data-param]', (trs) => trs.map((tr) => tr.dataset.param));
    assert(JSON.stringify(rows) === JSON.stringify(job.result.parameters.map((p) => p.name)), `result rows ${rows}, API ${job.result.parameters.map((p) => p.name)}`);
    assert((await page.textContent('#auto-reason')).includes('cross-validated'), 'the reason is shown');
    log(`auto job ${id}: chose ${a.chosen} (${a.parameters.length} parameters) of ${a.candidates.length} candidates, cv ${a.cv_rms_mm} mm`);
    await shoot(page, 'auto-1280-full.png');
    await pickModel(page, '#model-dh-');
    assert(!(await page.isDisabled('#run-stage1')), 'Stage 1 is enabled again after leaving Auto');
  });

  await test('Stage 1 with 14 parameters, then "Freeze flagged" unchecks exactly the flagged ones', async () => {
    await page.fill('#starts', process.env.KINCAL_E2E_STARTS || '8');
    await page.$$eval('#param-grid input[data-param]', (xs, want) => {
      for (const x of xs) { x.checked = want.includes(x.dataset.param); x.dispatchEvent(new Event('change', { bubbles: true })); }
    }, STAGE1_PARAMS);
    assert(JSON.stringify(await checkedParams(page)) === JSON.stringify([...STAGE1_PARAMS].sort()), 'grid is not the 14 parameters');
    await page.click('#run-stage1');
    stage1Id = await waitForJobResult(page, 'assess', stage2Id);
    const job = await apiJson(`/api/jobs/${stage1Id}`);
    assert(job.result && Array.isArray(job.result.parameters), `the API's result has no parameters: ${JSON.stringify(job.result).slice(0, 300)}`);
    await page.waitForSelector('#assess-table tbody tr[data-param]');
    const flagged = job.result.parameters.filter((p) => p.flagged).map((p) => p.name).sort();
    const shownFlagged = await page.$$eval('#assess-table tbody tr.flagged', (trs) => trs.map((t) => t.dataset.param).sort());
    assert(JSON.stringify(shownFlagged) === JSON.stringify(flagged), `highlighted ${shownFlagged}, API flagged ${flagged}`);
    for (const p of job.result.parameters) {
      const v = await page.textContent(`#assess-table tr[data-param="${p.name}"] td[data-col="variance"]`);
      assert(matchesDisplayed(v, p.variance), `${p.name} variance: shown ${v}, API ${p.variance}`);
    }
    await page.click('#freeze-flagged');
    const after = await checkedParams(page);
    const expected = STAGE1_PARAMS.filter((p) => !flagged.includes(p)).sort();
    assert(JSON.stringify(after) === JSON.stringify(expected), `after freeze: ${after}, expected ${expected}`);
    for (const f of flagged) {
      const title = await page.getAttribute(`[data-cell="${f}"]`, 'title');
      assert(/flagged/i.test(title || ''), `${f} hover: ${title}`);
    }
    log(`stage 1 job ${stage1Id}: flagged ${flagged.join(', ') || '(none)'}; grid now ${after.length} parameters`);
    await page.waitForSelector('#plot-variance svg');
    await shoot(page, 'stage1-1280x800.png', false);
    await shoot(page, 'stage1-1280-full.png');
  });

  await test('a reload, and a phone-sized tab, find the earlier jobs', async () => {
    await page.goto(`${base}/#job=${stage2Id}`, { waitUntil: 'load' });
    await page.reload({ waitUntil: 'load' });
    await page.waitForSelector('body[data-ready="true"]');
    await page.waitForFunction((id) => document.getElementById('results').dataset.jobId === id && document.getElementById('result-table'), stage2Id, { timeout: 15_000 });
    const ids = await page.$$eval('#jobs tbody tr[data-job-id]', (trs) => trs.map((t) => t.dataset.jobId));
    assert(ids.includes(String(stage1Id)) && ids.includes(String(stage2Id)), `jobs list: ${ids}`);
    const phone = await context.newPage();
    await phone.setViewportSize({ width: 390, height: 844 });
    // A shared link: /?job=ID opens that job.
    await phone.goto(`${base}/?job=${stage1Id}`, { waitUntil: 'load' });
    await phone.waitForSelector('body[data-ready="true"]');
    await phone.waitForFunction((id) => document.getElementById('results').dataset.jobId === id, String(stage1Id), { timeout: 15_000 });
    await phone.click(`#jobs tbody tr[data-job-id="${stage1Id}"]`);
    await phone.waitForSelector('#assess-table');
    const overflow = await phone.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    assert(overflow <= 1, `page is ${overflow}px wider than a 390px screen`);
    await shoot(phone, 'stage1-390x844.png', false);
    await shoot(phone, 'stage1-390-full.png');
    await phone.click(`#jobs tbody tr[data-job-id="${stage2Id}"]`);
    await phone.waitForSelector('#result-table');
    await shoot(phone, 'stage2-390-full.png');
    await phone.close();
  });

  await test('a long Stage 1 shows progress and can be cancelled', async () => {
    // The reload left the page on Auto, which Stage 1 does not take: it assesses a chosen set.
    await pickModel(page, '#model-dh-');
    await page.fill('#starts', process.env.KINCAL_E2E_LONG_STARTS || '1000');
    await page.click('#run-stage1');
    await page.waitForFunction(() => /running/.test(document.getElementById('job-status').textContent) || !document.getElementById('run-error').hidden, null, { timeout: JOB_TIMEOUT });
    assert(await page.isHidden('#run-error'), `run refused: ${await page.textContent('#run-error')}`);
    const id = await page.$eval('#job-label', (e) => (/job (\S+)/.exec(e.textContent) || [])[1]);
    const t0 = Date.now();
    await page.waitForFunction(() => Number(document.getElementById('progress').getAttribute('aria-valuenow')) > 0, null, { timeout: 60_000 });
    const pct = await page.getAttribute('#progress', 'aria-valuenow');
    const t1 = Date.now();
    await page.click('#cancel-job');
    // Issue 4 asks the server to stop within a second; the page's part is the request and showing
    // the outcome, so the wait is generous and the latency is logged.
    await page.waitForFunction(() => document.getElementById('job-status').textContent === 'cancelled', null, { timeout: 90_000 });
    const lag = (Date.now() - t1) / 1000;
    log(`job ${id}: progress bar at ${pct} % after ${((t1 - t0) / 1000).toFixed(1)} s running; cancelled ${lag.toFixed(1)} s after the click${lag > 2 ? ' (SLOW: issue 4 asks for under 1 s)' : ''}`);
    const job = await apiJson(`/api/jobs/${id}`);
    assert(job.status === 'cancelled', `job ${id} is ${job.status} after cancel`);
    await page.waitForSelector('#job-cancelled');
    await page.fill('#starts', '50');
  });

  await test('an edited DH table is saved as a custom robot', async () => {
    await page.selectOption('#robot-select', 'HP20D');
    await page.waitForSelector('#robot-card[data-loaded="HP20D"]');
    if (!(await page.isVisible('#dh-table'))) await page.click('#dh-details summary');
    await page.fill('#dh-table input[data-joint="1"][data-col="a"]', '761.5');
    await page.fill('#tool-table input[data-tool="z"]', '71');
    await page.waitForSelector('#robot-card.edited');
    const name = `HP20D-e2e-${Date.now() % 100000}`;
    await page.fill('#robot-name', name);
    await page.click('#save-robot');
    await page.waitForFunction((n) => document.getElementById('robot-card').dataset.loaded === n, name, { timeout: 15_000 });
    const saved = await apiJson(`/api/robots/${encodeURIComponent(name)}`);
    const spec = saved.spec;
    assert(spec.joints[1].a === 761.5 && spec.tool.z === 71, `saved robot: ${JSON.stringify(spec).slice(0, 200)}`);
    const options = await page.$$eval('#robot-select option', (os) => os.map((o) => o.value));
    assert(options.includes(name), `robot list lacks ${name}: ${options}`);
    await shoot(page, 'robot-1280x800.png', false);
    await page.selectOption('#robot-select', 'HP20D');
  });

  await test('an edited robot gets the server\'s model: the grid shows POST /api/models\' selection and frozen reasons', async () => {
    if (MOCK) return log('  (skipped: the mock has no model builder)');
    await page.selectOption('#robot-select', 'HP20D');
    await page.waitForSelector('#robot-card[data-loaded="HP20D"]');
    if (await page.isChecked('#calibrate-tool')) await page.uncheck('#calibrate-tool');
    await pickModel(page, '#model-dh-');
    if (!(await page.isVisible('#dh-table'))) await page.click('#dh-details summary');
    // a2 = 0: DH(-) leaves a zero length alone, with its own reason (calib/params.rs).
    const asked = page.waitForResponse((r) => r.url().endsWith('/api/models') && r.request().method() === 'POST' && typeof r.request().postDataJSON().robot === 'object');
    await page.fill('#dh-table input[data-joint="1"][data-col="a"]', '0');
    await page.dispatchEvent('#dh-table input[data-joint="1"][data-col="a"]', 'change');
    const resp = await asked;
    const sent = resp.request().postDataJSON();
    assert(sent.robot.joints[1].a === 0 && sent.targets >= 1, `sent ${JSON.stringify(sent).slice(0, 200)}`);
    const view = await resp.json();
    await page.waitForSelector('#param-grid[aria-busy="false"]', { timeout: 15_000 });
    const want = view.models.find((m) => m.model === 'dh-' && m.calibrate_tool === false);
    assert(JSON.stringify(await checkedParams(page)) === JSON.stringify([...want.params].sort()), `grid ${await checkedParams(page)} is not the server's ${want.params}`);
    const reason = want.frozen.find((f) => f.param === 'a2');
    assert(reason && /zero-valued/.test(reason.reason), `the server gives a2 no zero-length reason: ${JSON.stringify(want.frozen)}`);
    const title = await page.getAttribute('[data-cell="a2"]', 'title');
    assert(title === `a2 frozen: ${reason.reason}`, `a2 hover says: ${title}`);
    assert(!(await page.isChecked('[data-param="a2"]')), 'a2 stays frozen');
    await page.selectOption('#robot-select', 'MH6');
    await page.waitForSelector('#robot-card[data-loaded="MH6"]');
    await page.selectOption('#robot-select', 'HP20D');
    await page.waitForSelector('#robot-card[data-loaded="HP20D"]');
  });

  // Starts a second server on `db` with extra flags; resolves to its URL and process.
  async function extraServer(db, extra = []) {
    const port = await freePort();
    const args = ['serve', '--addr', `127.0.0.1:${port}`, '--db', db, '--static-dir', path.join(root, 'static'), ...extra];
    const proc = spawn(BIN, args, { cwd: root, stdio: ['ignore', 'ignore', 'ignore'] });
    const url = `http://127.0.0.1:${port}`;
    const t0 = Date.now();
    for (;;) {
      try { if ((await fetch(`${url}/healthz`)).ok) break; } catch { /* not up yet */ }
      if (Date.now() - t0 > 30_000) { proc.kill('SIGTERM'); throw new Error('the extra server did not start'); }
      await new Promise((r) => setTimeout(r, 200));
    }
    return { url, proc };
  }

  // A page of `url` with no token in its tab: loaded, and showing the sign-in message its 401s bring.
  async function signedOutPage(url) {
    const p = await context.newPage();
    await p.goto(url, { waitUntil: 'load' });
    await p.evaluate(() => sessionStorage.removeItem('kincal.token'));
    await p.reload({ waitUntil: 'load' });
    await p.waitForSelector('body[data-ready="true"]', { timeout: 20_000 });
    await p.waitForSelector('#signin-msg:not([hidden])', { timeout: 15_000 });
    return p;
  }

  async function signIn(p, token, who) {
    await p.fill('#token-input', token);
    await p.click('#signin-form button[type="submit"]');
    await p.waitForFunction((w) => document.getElementById('who').textContent.includes(w), who, { timeout: 15_000 });
  }

  await test('with a server token: the page asks for it, and signed in as the bootstrap admin the upload goes through', async () => {
    const token = 'e2e-token-0123456789abcdef';
    const { url, proc } = await extraServer(dbFor('token.db'), ['--token', token]);
    try {
      const p = await signedOutPage(url);
      const msg = await p.textContent('#signin-msg');
      assert(/sign in/i.test(msg), `the sign-in message says: ${msg}`);
      assert(await p.isVisible('#token-input'), 'the token box is shown after a 401');
      assert(await p.isDisabled('#run-stage2'), 'nothing can be run before signing in');
      await signIn(p, token, '(token) (admin)');
      assert((await p.evaluate(() => sessionStorage.getItem('kincal.token'))) === token, 'the token is kept in sessionStorage');
      await p.waitForSelector('#robot-card[data-loaded="HP20D"]', { timeout: 15_000 });
      await p.setInputFiles('#csv-file', csv);
      await p.waitForSelector('#dataset-info [data-field="points"]', { timeout: 15_000 });
      const list = await (await fetch(`${url}/api/datasets`, { headers: { Authorization: `Bearer ${token}` } })).json();
      assert(Array.isArray(list) && list.length === 1 && list[0].owner === '(token)', `the token server holds ${JSON.stringify(list).slice(0, 160)}`);
      await p.close();
    } finally {
      proc.kill('SIGTERM');
    }
  });

  await test('with accounts: a viewer sees its role and cannot upload, run or save; an operator uploads and runs; a 401 brings sign-in back', async () => {
    const db = dbFor('accounts.db');
    const add = (name, role) => {
      const r = spawnSync(BIN, ['users', 'add', name, '--role', role, '--db', db], { encoding: 'utf8', timeout: 30_000 });
      if (r.status !== 0) throw new Error(`users add ${name}: ${r.stderr}`);
      return r.stdout.trim().split('\n').pop();
    };
    const viewer = add('vera', 'viewer');
    const operator = add('olga', 'operator');
    const { url, proc } = await extraServer(db);
    try {
      const p = await signedOutPage(url);
      await signIn(p, viewer, 'vera (viewer)');
      await p.waitForSelector('#robot-card[data-loaded="HP20D"]', { timeout: 15_000 });
      for (const id of ['csv-file', 'joints-file', 'run-stage1', 'run-stage2', 'save-robot']) {
        assert(await p.isDisabled(`#${id}`), `#${id} is disabled for a viewer`);
      }
      const title = await p.getAttribute('#run-stage2', 'title');
      assert(/operator/.test(title), `the disabled run button says why: ${title}`);
      assert((await p.getAttribute('body', 'data-role')) === 'viewer', 'the page knows the role');
      await p.click('#sign-out');
      await p.waitForSelector('#token-input', { state: 'visible' });
      await signIn(p, operator, 'olga (operator)');
      assert(!(await p.isDisabled('#csv-file')) && !(await p.isDisabled('#run-stage2')), 'an operator may upload and run');
      assert(await p.isDisabled('#save-robot'), 'saving robots is for admins');
      await p.setInputFiles('#csv-file', csv);
      await p.waitForSelector('#dataset-info [data-field="points"]', { timeout: 15_000 });
      const list = await (await fetch(`${url}/api/datasets`, { headers: { Authorization: `Bearer ${operator}` } })).json();
      assert(list.length === 1 && list[0].owner === 'olga', `the upload is olga's: ${JSON.stringify(list).slice(0, 160)}`);
      // A run, its export and its report: links carry no token, so the page fetches them with it.
      await p.click('#run-stage2');
      const jobId = await waitForJobResult(p, 'identify', '');
      const owner = await p.textContent(`#jobs tr[data-job-id="${jobId}"] [data-col="owner"]`);
      assert(owner.trim() === 'olga', `the job list shows the owner: ${owner}`);
      const [dl] = await Promise.all([p.waitForEvent('download', { timeout: 15_000 }), p.click('#export-urdf')]);
      const urdf = fs.readFileSync(await dl.path(), 'utf8');
      assert(urdf.includes('<robot name="HP20D_calibrated">'), `the URDF download under accounts: ${urdf.slice(0, 120)}`);
      const [tab] = await Promise.all([context.waitForEvent('page', { timeout: 15_000 }), p.click('#report-link')]);
      await tab.waitForFunction(() => document.body && /kincal/i.test(document.body.textContent), null, { timeout: 15_000 });
      const styled = await tab.evaluate(() => getComputedStyle(document.querySelector('table')).borderCollapse);
      assert(styled === 'collapse', `the report opened under accounts, with its stylesheet (border-collapse ${styled})`);
      await tab.close();
      // Revoked while signed in: the next call is a 401 and the box comes back. The page's
      // background GETs (the job list's 3-s refresh) are held meanwhile, so that the click's
      // submit is the call that meets the revoked token, not a refresh that happens to come first.
      const held = [];
      const hold = (route) => (route.request().method() === 'GET' ? held.push(route) : route.continue());
      await p.route('**/api/**', hold);
      const r = spawnSync(BIN, ['users', 'revoke', 'olga', '--db', db], { encoding: 'utf8', timeout: 30_000 });
      assert(r.status === 0, `revoke: ${r.stderr}`);
      await new Promise((res) => setTimeout(res, 1500));
      await p.click('#run-stage2');
      await p.waitForSelector('#signin-msg:not([hidden])', { timeout: 15_000 });
      assert(await p.isVisible('#token-input'), 'the token box is back after the revoke');
      await p.unroute('**/api/**', hold);
      for (const h of held) await h.continue().catch(() => {});
      const audit = spawnSync(BIN, ['audit', '--json', '--db', db], { encoding: 'utf8', timeout: 30_000 });
      const entries = audit.stdout.trim().split('\n').map((l) => JSON.parse(l));
      assert(entries.some((e) => e.action === 'dataset.create' && e.actor === 'olga' && e.outcome === 'ok'), 'the upload is in the audit log');
      assert(entries.some((e) => e.action === 'job.create' && e.outcome === 'refused'), `the refused run is in the audit log: ${audit.stdout.slice(0, 400)}`);
      await p.close();
    } finally {
      proc.kill('SIGTERM');
    }
  });

  await test('axe-core finds no serious or critical violations on the GUI and the HTML report', async () => {
    if (!fs.existsSync(AXE)) throw new Error(`axe-core is missing (${AXE}): run npm ci in tests/browser`);
    await page.selectOption('#robot-select', 'HP20D');
    await page.waitForSelector('#robot-card[data-loaded="HP20D"]');
    const gui = await axeViolations(page);
    const report = await context.newPage();
    await report.goto(`${base}/api/jobs/${stage2Id}/report`, { waitUntil: 'load' });
    const rep = await axeViolations(report);
    await report.close();
    log(`axe: GUI ${gui.length} serious/critical rules, report ${rep.length}`);
    assert(gui.length === 0 && rep.length === 0, `GUI:\n  ${gui.join('\n  ')}\nreport:\n  ${rep.join('\n  ')}`);
  });

  if (MOCK) {
    log('browser protections: not checked against the mock API');
  } else {
    await protectionTests(page, csv);
  }

  if (pageErrors.length) {
    results.push({ name: 'no errors in the page console', ok: false });
    log(`FAIL page console errors:\n  ${pageErrors.join('\n  ')}`);
  } else {
    results.push({ name: 'no errors in the page console', ok: true });
  }
}

/** Browser protections: the headers, zero CSP violations over the whole flow, cross-site writes refused. */
async function protectionTests(page, csv) {
  const headersOf = (resp, what) => {
    const h = resp.headers();
    assert(h['content-security-policy'] === EXPECTED_CSP, `${what}: CSP is '${h['content-security-policy']}'`);
    assert(h['x-content-type-options'] === 'nosniff', `${what}: X-Content-Type-Options is '${h['x-content-type-options']}'`);
    assert(h['referrer-policy'] === 'no-referrer', `${what}: Referrer-Policy is '${h['referrer-policy']}'`);
  };

  await test('the GUI page, its files and the HTML report carry the CSP, nosniff and no-referrer', async () => {
    for (const p of ['/', '/app.js', '/style.css', '/api/robots', '/api/report.css', '/no-such-file.js']) {
      headersOf(await page.request.get(`${base}${p}`), `GET ${p}`);
    }
    const gui = await context.newPage();
    const g = await gui.goto(base, { waitUntil: 'load' });
    headersOf(g, 'the GUI page (navigation)');
    await gui.close();
    const rp = await context.newPage();
    const r = await rp.goto(`${base}/api/jobs/${await lastJobId()}/report`, { waitUntil: 'load' });
    headersOf(r, 'the HTML report (navigation)');
    // The report's look comes from its linked stylesheet, which the CSP lets through.
    const look = await rp.evaluate(() => ({ width: getComputedStyle(document.body).maxWidth, inline: document.querySelectorAll('style, [style], script').length }));
    assert(look.width === '900px', `the report's stylesheet did not apply: body max-width ${look.width}`);
    assert(look.inline === 0, `the report has ${look.inline} inline style or script elements`);
    await rp.close();
  });

  await test('the API reference (linked from the GUI) renders every operation of /api/openapi.json', async () => {
    const href = await page.getAttribute('a.api-link', 'href');
    assert(href === 'api.html', `the GUI links ${href}`);
    if (MOCK) return log('  (skipped: the mock serves no OpenAPI document)');
    const doc = await apiJson('/api/openapi.json');
    const ids = Object.values(doc.paths).flatMap((item) => Object.values(item).map((op) => op.operationId)).sort();
    const p = await context.newPage();
    await p.goto(`${base}/${href}`, { waitUntil: 'load' });
    await p.waitForSelector('body[data-ready="true"]', { timeout: 15_000 });
    const shown = (await p.$$eval('[data-operation]', (xs) => xs.map((x) => x.dataset.operation))).sort();
    assert(JSON.stringify(shown) === JSON.stringify(ids), `shown ${shown.length} operations of ${ids.length}`);
    const jobReq = await p.textContent('[data-schema="JobRequest"]');
    assert(jobReq.includes('dataset_id') && jobReq.includes('starts_from'), 'JobRequest is shown with its fields');
    const links = await p.$$eval('[data-operation="create_job"] .links a', (xs) => xs.map((a) => a.getAttribute('href')));
    assert(links.includes('#op-get_job'), `create_job's links: ${links}`);
    await p.close();
  });

  await test('no Content-Security-Policy violation anywhere in the GUI flow and the report', async () => {
    const seen = cspViolations.filter((v) => !v.control);
    assert(seen.length === 0, `${seen.length} CSP violations:\n  ${seen.map((v) => JSON.stringify(v)).join('\n  ')}`);
    // The listener does see one: an inline script and an inline style on a GUI page are refused.
    const c = await context.newPage();
    controlPages.add(c);
    await c.goto(base, { waitUntil: 'load' });
    const ran = await c.evaluate(async () => {
      const s = document.createElement('script');
      s.textContent = 'window.__inlineRan = true';
      document.head.appendChild(s);
      const d = document.createElement('div');
      d.setAttribute('style', 'color: rgb(1, 2, 3)');
      document.body.appendChild(d);
      await new Promise((r) => setTimeout(r, 300));
      return { script: window.__inlineRan === true, style: getComputedStyle(d).color === 'rgb(1, 2, 3)' };
    });
    await c.waitForTimeout(200);
    await c.close();
    const control = cspViolations.filter((v) => v.control).map((v) => v.directive);
    assert(!ran.script && !ran.style, `the inline script ran: ${ran.script}, the inline style applied: ${ran.style}`);
    assert(control.some((d) => d.startsWith('script-src')) && control.some((d) => d.startsWith('style-src')), `the control page reported ${JSON.stringify(control)}`);
    log(`CSP: 0 violations over the flow; the control page's inline script and style were refused and reported (${control.join(', ')})`);
  });

  await test('a page from another site cannot upload: 403 and nothing stored', async () => {
    // The other site is a real server on loopback (a page fulfilled by a route would not be in
    // the loopback address space, and Chromium itself would refuse its request to loopback).
    const http = await import('node:http');
    const evilPort = await freePort();
    const evilServer = http.createServer((req, res) => {
      res.writeHead(200, { 'content-type': 'text/html' });
      res.end('<!doctype html><html lang="en"><title>another site</title><p>another site</p></html>');
    });
    await new Promise((ok) => evilServer.listen(evilPort, '127.0.0.1', ok));
    const p = await context.newPage();
    controlPages.add(p);
    try {
      const trace = [];
      p.on('requestfailed', (r) => trace.push(`failed ${r.url()}: ${r.failure() && r.failure().errorText}`));
      p.on('console', (m) => trace.push(`console ${m.text()}`));
      await p.goto(`http://localhost:${evilPort}/`, { waitUntil: 'load' });
      const before = await apiJson('/api/datasets');
      const target = `${base}/api/datasets?name=cross-site-upload`;
      const [resp] = await Promise.all([
        p.waitForResponse((r) => r.url() === target && r.request().method() === 'POST', { timeout: 15_000 })
          .catch((e) => { throw new Error(`${e.message}\n${trace.join('\n')}`); }),
        p.evaluate(async ([url, text]) => {
          const fd = new FormData();
          fd.append('file', new Blob([text], { type: 'text/csv' }), 'x.csv');
          try { await fetch(url, { method: 'POST', mode: 'no-cors', body: fd }); } catch { /* opaque */ }
        }, [target, fs.readFileSync(csv, 'utf8')]),
      ]);
      // The answer is opaque to the page (and to Playwright); its status is not.
      assert(resp.status() === 403, `the cross-site upload got ${resp.status()}`);
      const after = await apiJson('/api/datasets');
      assert(after.length === before.length && !after.some((d) => d.name === 'cross-site-upload'), `datasets ${before.length} -> ${after.length}`);
      log(`upload from http://localhost:${evilPort}: ${resp.status()}, datasets still ${after.length}`);
      // The same request from the GUI's own origin is stored: only the origin made the difference.
      const own = await context.newPage();
      controlPages.add(own);
      await own.goto(base, { waitUntil: 'load' });
      const status = await own.evaluate(async ([url, text]) => {
        const fd = new FormData();
        fd.append('file', new Blob([text], { type: 'text/csv' }), 'x.csv');
        return (await fetch(url, { method: 'POST', body: fd })).status;
      }, [`${base}/api/datasets?name=same-origin-upload`, fs.readFileSync(csv, 'utf8')]);
      await own.close();
      const mine = (await apiJson('/api/datasets')).find((d) => d.name === 'same-origin-upload');
      assert(status === 201 && mine, `the same upload from ${base} got ${status}`);
      log(`the same upload from ${base}: ${status}`);
      await fetch(`${base}/api/datasets/${mine.id}`, { method: 'DELETE' });
    } finally {
      await p.close();
      evilServer.close();
    }
  });
}

async function lastJobId() {
  const jobs = await apiJson('/api/jobs');
  const done = jobs.find((j) => j.status === 'succeeded');
  assert(done, 'no succeeded job to report on');
  return done.id;
}

let fatal = null;
try {
  await main();
} catch (e) {
  fatal = e;
  log(`ERROR ${e.stack || e}`);
} finally {
  if (context) await context.close().catch(() => {});
  if (server) server.kill('SIGTERM');
  if (!results.every((r) => r.ok) && serverLog) log(`server log (tail):\n${serverLog.slice(-4000)}`);
  fs.rmSync(tmp, { recursive: true, force: true });
}
const passed = results.filter((r) => r.ok).length;
const failed = results.length - passed + (fatal ? 1 : 0);
console.log(`browser: ${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
