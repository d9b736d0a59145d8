// Browser check of the "Plan poses" panel and the DH editor's joint limits, in headless Chromium
// against a real `kincal serve` (KINCAL_BIN, default target/release/kincal). Fails on any console
// error (a CSP violation included), if the plan's plot or CSV link is missing, or if the limits
// of the HP20D preset are not shown.

import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../..');
const BIN = path.resolve(root, process.env.KINCAL_BIN || 'target/release/kincal');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'kincal-plan-'));

const port = await new Promise((ok) => {
  const s = net.createServer();
  s.listen(0, '127.0.0.1', () => { const p = s.address().port; s.close(() => ok(p)); });
});
const server = spawn(BIN, ['serve', '--addr', `127.0.0.1:${port}`, '--db', path.join(tmp, 'p.db'), '--static-dir', path.join(root, 'static')], { stdio: 'ignore' });
const base = `http://127.0.0.1:${port}`;
let failed = false;
const check = (ok, what) => { console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`); if (!ok) failed = true; };

try {
  for (let i = 0; i < 100; i++) {
    try { if ((await fetch(`${base}/healthz`)).ok) break; } catch { /* not yet */ }
    await new Promise((r) => setTimeout(r, 100));
  }
  const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium' });
  const page = await browser.newPage();
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(base);
  await page.waitForSelector('body[data-ready="true"]', { timeout: 30_000 });
  await page.click('#dh-details summary');
  const q2min = await page.inputValue('#dh-table input[data-joint="1"][data-limit="0"]');
  check(Number(q2min) === -110, `HP20D joint 2 lower limit shown (${q2min})`);
  await page.fill('#plan-points', '24');
  await page.check('#plan-tool');
  await page.click('#plan-run');
  await page.waitForSelector('#plan-summary', { timeout: 60_000 });
  const summary = await page.textContent('#plan-summary');
  check(/24 poses: predicted error/.test(summary), `summary: ${summary}`);
  check(await page.locator('#plot-plan polyline').count() === 2, 'plot has the planned and random lines');
  const href = await page.getAttribute('#plan-download', 'href');
  check(href && href.startsWith('blob:'), 'CSV download link');
  const rows = await page.locator('.plan-params tbody tr').count();
  check(rows === 11, `11 parameter rows (${rows})`);
  await page.check('#plan-auto');
  await page.fill('#plan-target', '0.1');
  await page.click('#plan-run');
  await page.waitForFunction(() => /not reached/.test(document.getElementById('plan-card').textContent), null, { timeout: 60_000 });
  check(true, 'an unreachable target is reported');
  // Above the synchronous limit (30 x 14000 > 400000) the plan is queued as a job: the panel
  // follows the job and shows its plan; the job list names it a plan.
  await page.uncheck('#plan-auto');
  await page.fill('#plan-points', '30');
  await page.fill('#plan-candidates', '14000');
  await page.click('#plan-run');
  await page.waitForFunction(() => /Planned by job/.test(document.getElementById('plan-msg').textContent), null, { timeout: 120_000 });
  const jobSummary = await page.textContent('#plan-summary');
  check(/^30 poses: predicted error/.test(jobSummary), `a plan job's result is shown: ${jobSummary}`);
  await page.waitForFunction(() => [...document.querySelectorAll('#jobs tbody tr td:nth-child(2)')].some((td) => td.textContent === 'plan'), null, { timeout: 30_000 });
  check(true, 'the job list shows the plan job');
  check(errors.length === 0, `no console errors ${JSON.stringify(errors)}`);
  await page.screenshot({ path: path.join(tmp, 'plan.png'), fullPage: true });
  console.log(`screenshot ${path.join(tmp, 'plan.png')}`);
  await browser.close();
} finally {
  server.kill();
}
process.exit(failed ? 1 : 0);
