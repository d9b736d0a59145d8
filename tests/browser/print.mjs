// The HTML report printed to PDF by Chromium (`--headless --print-to-pdf`), its pages checked
// as images (`pdftoppm`, poppler-utils): a plausible page count, no blank page, and no table or
// plot cut at a page boundary. A cut shows as ink that runs through the break: columns inked in
// every one of the last rows of one page's content area and of the first rows of the next page's
// (a table's or a plot's vertical edges; a horizontal rule or a line of text does not run so).
// A control page (one table taller than a page, which must split) proves the check finds cuts.
// Runs a real `kincal serve` (KINCAL_BIN, default target/debug/kincal) with an auto Stage 2 job
// validated on held-out data, the report with every part (verdict, joint plots, candidates).

import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../..');
const BIN = path.resolve(root, process.env.KINCAL_BIN || 'target/debug/kincal');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'kincal-print-'));
/** Rendering resolution, and the report's `@page` margin (REPORT_CSS), in pixels at it. */
const DPI = 100;
const MARGIN_MM = 12;
const MARGIN = (MARGIN_MM / 25.4) * DPI;
/** Rows of the content area next to a page break that are compared. */
const BAND = 4;
/** A pixel darker than this is ink (the report's lightest lines, #eee, are 238). */
const INK = 245;

let failed = false;
const check = (ok, what) => { console.log(`[print] ${ok ? 'ok  ' : 'FAIL'} ${what}`); if (!ok) failed = true; };

async function freePort() {
  return new Promise((ok) => {
    const s = net.createServer();
    s.listen(0, '127.0.0.1', () => { const p = s.address().port; s.close(() => ok(p)); });
  });
}

async function json(res) {
  const body = await res.text();
  if (!res.ok) throw new Error(`${res.status} ${body}`);
  return JSON.parse(body);
}

async function upload(base, file) {
  return json(await fetch(`${base}/api/datasets?name=${path.basename(file)}`, {
    method: 'POST', headers: { 'content-type': 'text/csv' }, body: fs.readFileSync(file),
  }));
}

/** An auto Stage 2 job on simulated HP20D data, validated on held-out poses; its id. */
async function finishedJob(base) {
  const out = path.join(tmp, 'sim');
  const sim = spawnSync(BIN, ['simulate', '--robot', 'HP20D', '--kind', '3d', '--points', '60', '--noise', '0.02', '--seed', '1', '--out', out], { encoding: 'utf8', timeout: 60_000 });
  if (sim.status !== 0) throw new Error(`kincal simulate: ${sim.stderr}`);
  const cal = await upload(base, path.join(out, 'calibration.csv'));
  const val = await upload(base, path.join(out, 'validation.csv'));
  const job = await json(await fetch(`${base}/api/jobs`, {
    method: 'POST', headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ dataset_id: cal.id, validation_dataset_id: val.id, robot: 'HP20D', model: 'auto' }),
  }));
  for (let i = 0; i < 1200; i++) {
    const j = await json(await fetch(`${base}/api/jobs/${job.id}`));
    if (j.status === 'succeeded') return job.id;
    if (['failed', 'cancelled'].includes(j.status)) throw new Error(`job ${job.id} ${j.status}: ${j.error}`);
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error(`job ${job.id} did not finish`);
}

/** Prints `url` to PDF and returns its pages as grey images {w, h, px}. */
function printPages(url, name) {
  const pdf = path.join(tmp, `${name}.pdf`);
  const r = spawnSync(CHROMIUM, ['--headless', '--no-sandbox', '--disable-gpu', '--no-pdf-header-footer', `--print-to-pdf=${pdf}`, url], { encoding: 'utf8', timeout: 120_000 });
  if (!fs.existsSync(pdf)) throw new Error(`chromium printed no PDF (${r.status}): ${r.stderr}`);
  const prefix = path.join(tmp, name);
  const p = spawnSync('pdftoppm', ['-r', String(DPI), '-gray', pdf, prefix], { encoding: 'utf8', timeout: 120_000 });
  if (p.status !== 0) throw new Error(`pdftoppm: ${p.stderr}`);
  return fs.readdirSync(tmp).filter((f) => f.startsWith(`${name}-`) && f.endsWith('.pgm')).sort()
    .map((f) => readPgm(path.join(tmp, f)));
}

/** A binary PGM (P5, 8 bit), as pdftoppm -gray writes it. */
function readPgm(file) {
  const buf = fs.readFileSync(file);
  const fields = [];
  let i = 0;
  while (fields.length < 4) {
    while (/\s/.test(String.fromCharCode(buf[i]))) i++;
    if (buf[i] === 0x23) { while (buf[i] !== 0x0a) i++; continue; }
    let s = '';
    while (!/\s/.test(String.fromCharCode(buf[i]))) s += String.fromCharCode(buf[i++]);
    fields.push(s);
  }
  if (fields[0] !== 'P5' || fields[3] !== '255') throw new Error(`${file}: not an 8-bit P5 PGM`);
  return { w: Number(fields[1]), h: Number(fields[2]), px: buf.subarray(i + 1) };
}

/** Columns inked in every row of [from, to) of a page: something vertical runs through them. */
function runningColumns(page, from, to) {
  const cols = new Set();
  for (let x = 0; x < page.w; x++) {
    let all = true;
    for (let y = Math.max(0, from); y < Math.min(page.h, to) && all; y++) all = page.px[y * page.w + x] < INK;
    if (all) cols.add(x);
  }
  return cols;
}

function inkShare(page) {
  let n = 0;
  for (const v of page.px) if (v < INK) n++;
  return n / page.px.length;
}

/** The page breaks that something runs through: [page number, columns inked across]. */
function cutsAcrossBreaks(pages) {
  const cuts = [];
  for (let k = 0; k + 1 < pages.length; k++) {
    const end = Math.floor(pages[k].h - MARGIN) - 1;
    const bottom = runningColumns(pages[k], end - BAND, end);
    const start = Math.ceil(MARGIN) + 1;
    const top = runningColumns(pages[k + 1], start, start + BAND);
    const across = [...bottom].filter((x) => top.has(x)).length;
    if (across > 0) cuts.push([k + 1, across]);
  }
  return cuts;
}

/** A page whose one table is taller than a page: printed, it must be cut. */
function controlPage() {
  const rows = Array.from({ length: 160 }, (_, i) => `<tr><td>row ${i + 1}</td><td>${(i * 0.137).toFixed(3)}</td></tr>`).join('');
  const file = path.join(tmp, 'control.html');
  fs.writeFileSync(file, `<!doctype html><html><head><style>@page{margin:${MARGIN_MM}mm}body{margin:0;font:14px system-ui}table{border-collapse:collapse}td{border:1px solid #ccc;padding:3px 8px}</style></head><body><table>${rows}</table></body></html>`);
  return pathToFileURL(file).href;
}

const port = await freePort();
const server = spawn(BIN, ['serve', '--addr', `127.0.0.1:${port}`, '--db', path.join(tmp, 'p.db'), '--static-dir', path.join(root, 'static')], { stdio: 'ignore' });
const base = `http://127.0.0.1:${port}`;
try {
  for (let i = 0; i < 100; i++) {
    try { if ((await fetch(`${base}/healthz`)).ok) break; } catch { /* not yet */ }
    await new Promise((r) => setTimeout(r, 100));
  }
  const control = printPages(controlPage(), 'control');
  const controlCuts = cutsAcrossBreaks(control);
  check(control.length >= 2 && controlCuts.length > 0, `the control table taller than a page is found cut (${control.length} pages, cut at the end of ${controlCuts.map((c) => `page ${c[0]}`).join(', ') || 'no page'})`);
  const id = await finishedJob(base);
  const pages = printPages(`${base}/api/jobs/${id}/report`, 'report');
  check(pages.length >= 2 && pages.length <= 12, `the report of auto job ${id} prints on ${pages.length} pages (2 to 12)`);
  const shares = pages.map(inkShare);
  check(shares.every((s) => s > 0.003), `no blank page (ink per page: ${shares.map((s) => `${(100 * s).toFixed(1)}%`).join(', ')})`);
  const cuts = cutsAcrossBreaks(pages);
  check(cuts.length === 0, `no table or plot runs through a page break${cuts.length ? `: ${cuts.map(([k, n]) => `page ${k}/${k + 1} (${n} columns)`).join(', ')}` : ''}`);
  console.log(`[print] pages in ${tmp}`);
} catch (e) {
  check(false, e.stack || String(e));
} finally {
  server.kill();
}
process.exit(failed ? 1 : 0);
