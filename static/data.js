// Step 2: upload a calibration CSV (file picker or drag-and-drop, or a joints file and a positions
// file paired row by row) in the file format chosen (units, delimiter, columns) and an optional
// validation CSV, or pick an earlier dataset; the choice is remembered across reloads.

import { api } from './api.js';
import { esc, text } from './format.js';
import { state, $, show } from './state.js';
import { setTargets } from './grid.js';
import { may, whyNot } from './signin.js';

function datasetLabel(d) {
  return `${d.name || `dataset ${d.id}`} · ${String(d.kind || '?').toUpperCase()}, ${text(d.points)} points`;
}

function describeFormat(d) {
  const parts = [];
  if (d.converted_from && typeof d.converted_from === 'object') parts.push(`converted from ${d.converted_from.length_unit} and ${d.converted_from.angle_unit}`);
  if (d.delimiter) parts.push(`${d.delimiter}-separated`);
  if (Array.isArray(d.columns)) parts.push(`columns ${d.columns.join(',')}`);
  if (d.paired) parts.push('joints and positions files paired');
  return parts.length ? `<div><dt>File</dt><dd data-field="format">${esc(parts.join('; '))}</dd></div>` : '';
}

function describeDataset(d) {
  return `<dl class="facts"><div><dt>Name</dt><dd>${esc(text(d.name))} <span class="muted">#<span data-field="id">${esc(text(d.id))}</span></span></dd></div><div><dt>Kind</dt><dd data-field="kind">${esc(String(text(d.kind)).toUpperCase())}</dd></div>
<div><dt>Points</dt><dd data-field="points">${esc(text(d.points))}</dd></div><div><dt>Joints</dt><dd>${esc(text(d.joints))}</dd></div>${d.owner ? `<div><dt>Owner</dt><dd data-field="owner">${esc(d.owner)}</dd></div>` : ''}${describeTargets(d)}${describeFormat(d)}</dl>`;
}

function describeTargets(d) {
  const t = Array.isArray(d.targets) ? d.targets : [];
  if (t.length < 2) return '';
  return `<div><dt>Targets</dt><dd data-field="targets">${t.length}: ${t.map((l) => esc(text(l))).join(', ')}</dd></div>`;
}

/** The tool row of the grid follows the selected dataset's targets. */
function useTargets(d) {
  setTargets(d && Array.isArray(d.targets) && d.targets.length ? d.targets : ['1']);
}

/** The upload box's file format: units, delimiter and columns (see POST /api/datasets). */
function fileFormat() {
  const v = (id) => { const el = $(id); return el ? el.value : ''; };
  return { length_unit: v('length-unit'), angle_unit: v('angle-unit'), delimiter: v('delimiter'), columns: v('columns') };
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
    useTargets(sel._datasets[String(keep)]);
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

async function upload(file, which, positions) {
  const info = $(which === 'validation' ? 'validation-info' : 'dataset-info');
  const err = $(which === 'validation' ? 'validation-error' : 'dataset-error');
  show(err, '');
  info.innerHTML = `<span class="muted">uploading ${esc(file.name)}…</span>`;
  try {
    const name = file.name.replace(/\.[^.]*$/, '');
    const d = positions
      ? await api.uploadPair(file, positions, name, fileFormat())
      : await api.uploadDataset(file, name, fileFormat());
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
  const pairReady = () => { $('upload-pair').disabled = !may('upload') || !($('joints-file').files[0] && $('positions-file').files.length); };
  $('joints-file').addEventListener('change', pairReady);
  $('positions-file').addEventListener('change', pairReady);
  window.addEventListener('kincal:role', pairReady);
  $('upload-pair').addEventListener('click', () => {
    const j = $('joints-file').files[0];
    const p = [...$('positions-file').files];
    if (j && p.length) upload(j, 'data', p);
  });
  const zone = $('drop-zone');
  for (const ev of ['dragenter', 'dragover']) zone.addEventListener(ev, (e) => { e.preventDefault(); zone.classList.add('over'); });
  for (const ev of ['dragleave', 'drop']) zone.addEventListener(ev, () => zone.classList.remove('over'));
  zone.addEventListener('drop', (e) => {
    e.preventDefault();
    const f = e.dataTransfer && e.dataTransfer.files[0];
    if (f && !may('upload')) { show($('dataset-error'), `Cannot upload: ${whyNot('upload')}`); return; }
    if (f) upload(f, 'data');
  });
  $('dataset-select').addEventListener('change', (e) => {
    const d = e.target._datasets && e.target._datasets[e.target.value];
    state.datasetId = d ? d.id : null;
    remember('kincal.dataset', state.datasetId);
    show($('dataset-error'), '');
    $('dataset-info').innerHTML = d ? describeDataset(d) : '';
    useTargets(d);
  });
}
