// kincal's page: robot -> data -> model -> run -> results, talking only to the REST API.

import { api, fetchAuthed, getToken } from './api.js';
import { esc, fixed, text, when, DASH } from './format.js';
import { renderResult, resultCsv, isAssess } from './results.js';
import { jointPlots } from './plots.js';
import { robotRef, setupRobot } from './robot.js';
import { state, $, show } from './state.js';
import { allParams, applyModel, freezeFlagged, onGridChange, renderGrid, useRecommended } from './grid.js';
import { recall, refreshDatasets, setupData } from './data.js';
import { applyRole, may, refreshSession, session, setupSignin, whyNot } from './signin.js';
import { setupPlan, showPlanResult } from './plan.js';

const POLL_MS = 300;
const JOBS_MS = 3000;
const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);

// ---- runs ----------------------------------------------------------------------------

function numberOr(id) {
  const v = $(id).value.trim();
  return v === '' || !Number.isFinite(Number(v)) ? undefined : Number(v);
}

function jobBody(stage) {
  const body = {
    dataset_id: state.datasetId,
    robot: robotRef(state),
    stage,
    params: allParams(state.robot.joints.length, state.targets.length).filter((p) => state.checked.has(p)),
    solver: $('solver').value,
    bounds: $('bounds').value,
  };
  if (state.modelKind === 'auto' && stage === 'identify') {
    delete body.params;
    body.model = 'auto';
  }
  if ($('objective').value) body.objective = $('objective').value;
  const tb = numberOr('tool-bound');
  if (tb !== undefined) body.tool_bound = tb;
  if (stage === 'assess') {
    for (const [k, id] of [['starts', 'starts'], ['seed', 'seed'], ['threshold', 'threshold']]) {
      const v = numberOr(id);
      if (v !== undefined) body[k] = v;
    }
  }
  // The held-out set is scored after a Stage 2 fit; Stage 1 jobs do not take one.
  if (state.validationId !== null && stage === 'identify') body.validation_dataset_id = state.validationId;
  if (stage === 'identify' && $('drop-outliers').checked) body.drop_outliers = true;
  return body;
}

async function run(stage) {
  const err = $('run-error');
  show(err, '');
  show($('run-note'), '');
  if (!state.datasetId) return show(err, 'Upload or choose a calibration dataset first (step 2).');
  if (state.modelKind === 'auto' && stage === 'assess') return show(err, 'Stage 1 assesses a set you choose: pick a model or parameters first (step 3).');
  if (state.checked.size === 0 && state.modelKind !== 'auto') return show(err, 'Check at least one parameter to estimate, or press Auto (step 3).');
  const body = jobBody(stage);
  let job;
  try {
    job = await api.submitJob(body);
  } catch (e) {
    return show(err, e.message);
  }
  track(job.id, { id: job.id, status: job.status || 'queued', request: body, progress: 0, owner: session.name });
  refreshJobs();
}

function setProgress(job) {
  const box = $('current-job');
  box.hidden = false;
  const p = Math.max(0, Math.min(1, Number(job.progress) || 0));
  const done = job.status === 'succeeded';
  const pct = Math.round((done ? 1 : p) * 100);
  $('progress-fill').style.width = `${pct}%`;
  $('progress').setAttribute('aria-valuenow', String(pct));
  $('progress').classList.toggle('indeterminate', job.status === 'queued' || (job.status === 'running' && p === 0));
  const stage = (job.request && job.request.stage) === 'assess' ? 'Stage 1' : 'Stage 2';
  $('job-label').textContent = `${stage} · job ${job.id} · ${pct} %`;
  const st = $('job-status');
  st.textContent = text(job.status);
  st.className = `badge status-${job.status}`;
  $('cancel-job').hidden = TERMINAL.has(job.status);
  $('cancel-job').disabled = !may('change', job.owner);
  $('cancel-job').title = may('change', job.owner) ? '' : whyNot('change');
}

function track(id, initial) {
  clearTimeout(state.pollTimer);
  state.trackedJob = id;
  if (initial) setProgress(initial);
  const tick = async () => {
    if (state.trackedJob !== id) return;
    let job;
    try { job = await api.job(id); } catch (e) {
      $('job-status').textContent = `poll failed: ${e.message}`;
      state.pollTimer = setTimeout(tick, POLL_MS * 4);
      return;
    }
    if (state.trackedJob !== id) return;
    setProgress(job);
    if (TERMINAL.has(job.status)) {
      showJob(job);
      refreshJobs();
      const card = $('results-card');
      if (card.getBoundingClientRect().top > window.innerHeight * 0.6) card.scrollIntoView({ behavior: 'smooth', block: 'start' });
    } else {
      state.pollTimer = setTimeout(tick, POLL_MS);
    }
  };
  tick();
}

async function cancel() {
  if (!state.trackedJob) return;
  try { await api.cancelJob(state.trackedJob); } catch (e) { show($('run-error'), e.message); }
}

// ---- jobs list and results -------------------------------------------------------------

function jobRobot(req) {
  if (!req) return DASH;
  return typeof req.robot === 'string' ? req.robot : (req.robot && req.robot.name) || DASH;
}

function jobParams(req) {
  if (!req) return DASH;
  if (Array.isArray(req.params)) return `${req.params.length}`;
  if (req.model === 'auto') return 'auto';
  if (req.model) return `${req.model}${req.calibrate_tool ? ' + tool' : ''}`;
  return DASH;
}

/** A job's id in the table: the UUID's random tail (its head is the time, alike for jobs of the
 * same minute); the whole id is the cell's title and in the result's heading. */
const shortId = (id) => `…${String(id).slice(-8)}`;

async function refreshJobs() {
  let jobs;
  try { jobs = await api.jobs(); } catch { return; }
  const body = $('jobs').querySelector('tbody');
  if (!jobs.length) {
    body.innerHTML = '<tr><td colspan="7" class="muted">no jobs yet</td></tr>';
    return jobs;
  }
  body.innerHTML = jobs.slice(0, 100).map((j) => {
    const req = j.request || {};
    const stage = j.kind === 'plan' ? 'plan' : req.stage === 'assess' ? '1 assess' : req.stage === 'identify' || req.stage === undefined ? '2 identify' : text(req.stage);
    const sel = String(j.id) === String(state.shownJob) ? ' class="selected"' : '';
    const pct = j.status === 'running' && Number(j.progress) > 0 ? ` ${Math.round(j.progress * 100)} %` : '';
    return `<tr data-job-id="${esc(j.id)}" tabindex="0"${sel}><td><code class="id" title="${esc(j.id)}">${esc(shortId(j.id))}</code></td><td>${esc(stage)}</td><td>${esc(jobRobot(req))}</td>
<td>${esc(jobParams(req))}</td><td><span class="badge status-${esc(j.status)}">${esc(text(j.status))}${pct}</span></td><td data-col="owner">${esc(j.owner || DASH)}</td><td>${esc(when(j.created_at))}</td></tr>`;
  }).join('');
  return jobs;
}

function download(name, type, content) {
  const url = URL.createObjectURL(new Blob([content], { type }));
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

function showJob(job) {
  state.shownJob = job.id;
  // The address names the shown job, so a reload or a copied link opens it again.
  const link = `?job=${encodeURIComponent(job.id)}`;
  if (location.search !== link || location.hash) history.replaceState(null, '', link);
  const req = job.request || {};
  $('result-title').textContent = `job ${job.id} · ${jobRobot(req)} · ${job.status}${job.finished_at ? ` · ${when(job.finished_at)}` : ''}`;
  const root = $('results');
  if (job.kind === 'plan') {
    // A plan queued as a job: its poses go to the "Plan poses" panel.
    root.innerHTML = `<p class="muted" id="plan-job-note">Job ${esc(job.id)} is a pose plan (${esc(text(job.status))}); ${job.status === 'succeeded' ? 'its poses are shown under “Plan poses”.' : 'nothing to show here.'}</p>`;
    root.dataset.jobId = String(job.id);
    if (job.status === 'succeeded' && job.result) showPlanResult(job.result);
    return;
  }
  root.innerHTML = renderResult(job);
  root.dataset.jobId = String(job.id);
  root.dataset.stage = isAssess(job) ? 'assess' : 'identify';
  const ff = $('freeze-flagged');
  if (ff) ff.addEventListener('click', () => freezeFlagged(ff.dataset.flagged ? ff.dataset.flagged.split(',') : []));
  const ur = $('use-recommended');
  if (ur) ur.addEventListener('click', () => useRecommended(job.result.identifiability.recommended.map(String)));
  const base = `kincal-job-${job.id}-${isAssess(job) ? 'stage1' : 'stage2'}`;
  const dj = $('download-json');
  if (dj) dj.addEventListener('click', () => download(`${base}.json`, 'application/json', JSON.stringify(job.result, null, 2)));
  const dc = $('download-csv');
  if (dc) dc.addEventListener('click', () => download(`${base}.csv`, 'text/csv', resultCsv(job)));
  for (const tr of document.querySelectorAll('#jobs tbody tr[data-job-id]')) tr.classList.toggle('selected', tr.dataset.jobId === String(job.id));
  fillJointPlots(job.id);
}

/** The per-joint plots of a finished Stage 2 job, fetched once its result is shown. */
async function fillJointPlots(id) {
  const slot = $('joint-plots');
  if (!slot || slot.dataset.jobId !== String(id)) return;
  let html;
  try {
    html = jointPlots(await api.jointResiduals(id));
  } catch (e) {
    html = `<p class="muted small" id="joint-plots-error">No plots against the joints: ${esc(e.message)}</p>`;
  }
  // Another job may have been opened meanwhile.
  const now = $('joint-plots');
  if (now && now.dataset.jobId === String(id)) now.innerHTML = html;
}

async function openJob(id) {
  try {
    const job = await api.job(id);
    if (TERMINAL.has(job.status)) {
      if (state.trackedJob === null || TERMINAL.has($('job-status').textContent)) setProgress(job);
      showJob(job);
    } else {
      showJob(job);
      track(job.id, job);
    }
  } catch (e) {
    $('results').innerHTML = `<div class="error">job ${esc(id)}: ${esc(e.message)}</div>`;
  }
}

/** The file name a download is saved under: the server's, else one from the path. */
function fileName(res, href) {
  const cd = res.headers.get('content-disposition') || '';
  const m = /filename="([^"]+)"/.exec(cd);
  if (m) return m[1];
  const u = new URL(href, location.href);
  const ext = { csv: 'csv', urdf: 'urdf', pulses: 'csv', json: 'json' }[u.searchParams.get('format')] || 'txt';
  return `kincal-${u.pathname.split('/').filter(Boolean).slice(1).join('-')}.${ext}`;
}

/**
 * With a token, the report and export links are fetched with it (a link sends none): the
 * report opens in a new tab, an export is saved. Without one the links work as they are.
 */
async function authedLink(e) {
  const a = e.target.closest('a#report-link, a[download][href^="/api/"]');
  if (!a || !getToken()) return;
  e.preventDefault();
  const href = a.getAttribute('href');
  const tab = a.id === 'report-link' ? window.open('', '_blank') : null;
  try {
    const res = await fetchAuthed(href);
    if (tab) {
      // The report links its stylesheet relative to its own URL; the tab is about:blank.
      const at = new URL(href, location.href);
      const html = (await res.text()).replace(/(href|src)="(\.\.?\/[^"]*)"/g, (m, attr, rel) => `${attr}="${new URL(rel, at)}"`);
      tab.document.open();
      tab.document.write(html);
      tab.document.close();
    } else {
      download(fileName(res, href), res.headers.get('content-type') || 'application/octet-stream', await res.blob());
    }
  } catch (err) {
    if (tab) tab.close();
    show($('run-error'), `${a.textContent}: ${err.message}`);
  }
}

function setupRuns() {
  $('results').addEventListener('click', authedLink);
  $('run-stage1').addEventListener('click', () => run('assess'));
  $('run-stage2').addEventListener('click', () => run('identify'));
  $('cancel-job').addEventListener('click', cancel);
  const jobs = $('jobs');
  jobs.addEventListener('click', (e) => {
    const tr = e.target.closest('tr[data-job-id]');
    if (tr) openJob(tr.dataset.jobId);
  });
  jobs.addEventListener('keydown', (e) => {
    const tr = e.target.closest('tr[data-job-id]');
    if (tr && (e.key === 'Enter' || e.key === ' ')) { e.preventDefault(); openJob(tr.dataset.jobId); }
  });
}

// ---- start ---------------------------------------------------------------------------

async function main() {
  $('param-grid').addEventListener('change', onGridChange);
  for (const b of document.querySelectorAll('.model-buttons button[data-model]')) b.addEventListener('click', () => applyModel(b.dataset.model));
  $('calibrate-tool').addEventListener('change', () => applyModel(state.modelKind || 'dh-'));
  setupSignin();
  setupData();
  setupRuns();
  try {
    await api.health();
    $('server-status').textContent = 'server connected';
  } catch {
    $('server-status').textContent = 'server not answering /healthz';
  }
  await refreshSession();
  const robots = await setupRobot({ state, $, applyModel, renderGrid });
  setupPlan({ state, $ });
  await refreshDatasets(recall('kincal.dataset'));
  const jobs = (await refreshJobs()) || [];
  applyRole();
  // Signing in after a 401 left the lists empty loads them again.
  window.addEventListener('kincal:signed-in', async (e) => {
    if (e.detail && e.detail.reload) {
      await robots.refresh();
      await refreshDatasets(recall('kincal.dataset'));
    }
    refreshJobs();
    applyRole();
  });
  // A link opens a job: /?job=ID (to share) or /#job=ID (what the page itself writes).
  const linked = new URLSearchParams(location.search).get('job');
  const m = /^#job=(.+)$/.exec(location.hash);
  if (linked) openJob(linked);
  else if (m) openJob(decodeURIComponent(m[1]));
  else if (jobs[0] && !TERMINAL.has(jobs[0].status)) openJob(jobs[0].id);
  window.addEventListener('hashchange', () => {
    const h = /^#job=(.+)$/.exec(location.hash);
    if (h && decodeURIComponent(h[1]) !== String(state.shownJob)) openJob(decodeURIComponent(h[1]));
  });
  setInterval(() => { if (!document.hidden) refreshJobs(); }, JOBS_MS);
  document.body.dataset.ready = 'true';
}

main();
