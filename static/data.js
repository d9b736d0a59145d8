// Step 2: upload a calibration CSV (file picker or drag-and-drop) and an optional validation CSV,
// or pick an earlier dataset; the choice is remembered across reloads.

import { api } from './api.js';
import { esc, text } from './format.js';
import { state, $, show } from './state.js';

function datasetLabel(d) {
  return `${d.name || `dataset ${d.id}`} · ${String(d.kind || '?').toUpperCase()}, ${text(d.points)} points`;
}

function describeDataset(d) {
  return `<dl class="facts"><div><dt>Name</dt><dd>${esc(text(d.name))} <span class="muted">#<span data-field="id">${esc(text(d.id))}</span></span></dd></div><div><dt>Kind</dt><dd data-field="kind">${esc(String(text(d.kind)).toUpperCase())}</dd></div>
<div><dt>Points</dt><dd data-field="points">${esc(text(d.points))}</dd></div><div><dt>Joints</dt><dd>${esc(text(d.joints))}</dd></div></dl>`;
}

export async function refreshDatasets(select) {
  let list = [];
  try { list = await api.datasets(); } catch { /* the list is a convenience */ }
  const sel = $('dataset-select');
  const keep = select ?? state.datasetId;
  sel.innerHTML = '<option value="">— choose or upload —</option>' +
    list.map((d) => `<option value="${esc(d.id)}">${esc(datasetLabel(d))}</option>`).join('');
  sel._datasets = Object.fromEntries(list.map((d) => [String(d.id), d]));
  if (keep !== null && keep !== undefined && sel._datasets[String(keep)]) {
    sel.value = String(keep);
    state.datasetId = sel._datasets[String(keep)].id;
    $('dataset-info').innerHTML = describeDataset(sel._datasets[String(keep)]);
  }
}

function remember(key, value) {
  try {
    if (value === null || value === undefined) localStorage.removeItem(key);
    else localStorage.setItem(key, String(value));
  } catch { /* private mode: nothing to remember */ }
}

export function recall(key) {
  try { return localStorage.getItem(key); } catch { return null; }
}

async function upload(file, which) {
  const info = $(which === 'validation' ? 'validation-info' : 'dataset-info');
  const err = $(which === 'validation' ? 'validation-error' : 'dataset-error');
  show(err, '');
  info.innerHTML = `<span class="muted">uploading ${esc(file.name)}…</span>`;
  try {
    const d = await api.uploadDataset(file, file.name.replace(/\.[^.]*$/, ''));
    info.innerHTML = describeDataset(d);
    if (which === 'validation') state.validationId = d.id;
    else {
      state.datasetId = d.id;
      remember('kincal.dataset', d.id);
      await refreshDatasets(d.id);
    }
  } catch (e) {
    info.innerHTML = '';
    show(err, `${file.name}: ${e.message}`);
    if (which === 'validation') state.validationId = null;
    else state.datasetId = null;
  }
}

export function setupData() {
  $('csv-file').addEventListener('change', (e) => e.target.files[0] && upload(e.target.files[0], 'data'));
  $('validation-file').addEventListener('change', (e) => e.target.files[0] && upload(e.target.files[0], 'validation'));
  const zone = $('drop-zone');
  for (const ev of ['dragenter', 'dragover']) zone.addEventListener(ev, (e) => { e.preventDefault(); zone.classList.add('over'); });
  for (const ev of ['dragleave', 'drop']) zone.addEventListener(ev, () => zone.classList.remove('over'));
  zone.addEventListener('drop', (e) => {
    e.preventDefault();
    const f = e.dataTransfer && e.dataTransfer.files[0];
    if (f) upload(f, 'data');
  });
  $('dataset-select').addEventListener('change', (e) => {
    const d = e.target._datasets && e.target._datasets[e.target.value];
    state.datasetId = d ? d.id : null;
    remember('kincal.dataset', state.datasetId);
    show($('dataset-error'), '');
    $('dataset-info').innerHTML = d ? describeDataset(d) : '';
  });
}
