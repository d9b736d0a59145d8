// Step 3: the parameter grid of Table 3.1 (checked = estimated), filled by the model buttons
// from the server's model builder (POST /api/models), and the changes Stage 1's results make
// to it (freeze flagged, use the recommended selection).

import { api } from './api.js';
import { COLS, TOOL_KEYS, robotRef } from './robot.js';
import { esc } from './format.js';
import { state, $ } from './state.js';
import { may, whyNot } from './signin.js';

const TARGET_KEYS = ['x', 'y', 'z'];

/** Harmonic orders the grid offers per joint (the server's default K). */
export const HARMONICS = 2;

/** The non-geometric group of an n-joint robot, as POST /api/models lists it: compliances
 *  c1..cn (deg/kNm), then h{i}_s{k}, h{i}_c{k} (degrees) per joint for k = 1..HARMONICS. */
export function nongeometricParams(n) {
  const out = [];
  for (let i = 1; i <= n; i++) out.push(`c${i}`);
  for (let i = 1; i <= n; i++) {
    for (let k = 1; k <= HARMONICS; k++) out.push(`h${i}_s${k}`, `h${i}_c${k}`);
  }
  return out;
}

/** Every parameter name of an n-joint robot whose data has `targets` targets (Table 3.1):
 *  d1..theta{n}, tool_x..tool_rz, then tool{k}_x..z for each further target, then the
 *  non-geometric group. */
export function allParams(n, targets = 1) {
  const out = [];
  for (let i = 1; i <= n; i++) for (const c of COLS) out.push(`${c}${i}`);
  out.push(...TOOL_KEYS.map((k) => `tool_${k}`));
  for (let k = 2; k <= targets; k++) out.push(...TARGET_KEYS.map((a) => `tool${k}_${a}`));
  out.push(...nongeometricParams(n));
  return out;
}

/** The rows of the non-geometric group: a heading, the compliances on one row, then each
 *  joint's harmonics on a row of its own. Frozen unless ticked, like any other parameter. */
function nongeometricRows(n) {
  if (n === 0) return [];
  const rows = [`<tr class="nongeo-head"><th scope="rowgroup" colspan="5">Non-geometric <span class="muted small">pose-dependent joint errors: compliance c<sub>i</sub> (Δθ = c·τ, deg/kNm), harmonics s<sub>k</sub>, c<sub>k</sub> (Δθ = s·sin kq + c·cos kq, deg)</span></th></tr>`];
  const comp = [];
  for (let i = 1; i <= n; i++) comp.push(gridCell(`c${i}`, `c${i}`));
  rows.push(`<tr class="nongeo-row" data-group="compliance"><th scope="row">Compliance</th><td colspan="4"><div class="tool-cells">${comp.join('')}</div></td></tr>`);
  for (let i = 1; i <= n; i++) {
    const cells = [];
    for (let k = 1; k <= HARMONICS; k++) cells.push(gridCell(`h${i}_s${k}`, `s${k}`), gridCell(`h${i}_c${k}`, `c${k}`));
    rows.push(`<tr class="nongeo-row" data-group="harmonics" data-joint="${i}"><th scope="row" title="transmission harmonics of joint ${i}">h${i}<span class="sr-only"> harmonics of joint ${i}</span></th><td colspan="4"><div class="harm-cells">${cells.join('')}</div></td></tr>`);
  }
  return rows;
}

// The server's models of the robot and targets asked for last (one request per change).
let modelsKey = null;
let modelsAnswer = null;
let applying = 0;

function serverModels() {
  const body = { robot: robotRef(state), targets: state.targets.length };
  const key = JSON.stringify(body);
  if (key !== modelsKey) {
    modelsKey = key;
    modelsAnswer = api.models(body);
    modelsAnswer.catch(() => { if (modelsKey === key) modelsKey = null; });
  }
  return modelsAnswer;
}

function gridCell(name, label) {
  // The visible text is the column or axis; the accessible name says which parameter it is.
  return `<label class="pcell" data-cell="${name}"><input type="checkbox" data-param="${name}"><span aria-hidden="true">${label}</span><span class="sr-only">estimate ${name}</span></label>`;
}

export function renderGrid() {
  const n = state.robot ? state.robot.joints.length : 0;
  const rows = [];
  for (let i = 1; i <= n; i++) {
    rows.push(`<tr><th scope="row">${i}</th>${COLS.map((c) => `<td>${gridCell(`${c}${i}`, '')}</td>`).join('')}</tr>`);
  }
  // One tool line per target: the first is the tool point (position and orientation), each
  // further reflector has its own offset tool{k}_x, tool{k}_y, tool{k}_z.
  const t = state.targets;
  const label = (k) => (t.length > 1 ? ` <span class="muted small">target ${esc(t[k - 1])}</span>` : '');
  rows.push(`<tr class="tool-row" data-target="1"><th scope="row">Tool${label(1)}</th><td colspan="4"><div class="tool-cells">${TOOL_KEYS.map((k) => gridCell(`tool_${k}`, k)).join('')}</div></td></tr>`);
  for (let k = 2; k <= t.length; k++) {
    rows.push(`<tr class="tool-row" data-target="${k}"><th scope="row">Tool ${k}${label(k)}</th><td colspan="4"><div class="tool-cells">${TARGET_KEYS.map((a) => gridCell(`tool${k}_${a}`, a)).join('')}</div></td></tr>`);
  }
  rows.push(...nongeometricRows(n));
  $('param-grid').querySelector('tbody').innerHTML = rows.join('');
  syncGrid();
}

/** The dataset's targets changed: one tool line per target, and the model re-applied. */
export function setTargets(labels) {
  const same = labels.length === state.targets.length && labels.every((l, i) => l === state.targets[i]);
  if (same) return;
  state.targets = labels.slice();
  const n = state.robot ? state.robot.joints.length : 0;
  const valid = new Set(allParams(n, labels.length));
  for (const p of [...state.checked]) if (!valid.has(p)) state.checked.delete(p);
  renderGrid();
  if (state.modelKind) applyModel(state.modelKind);
}

const paramsNow = () => allParams(state.robot ? state.robot.joints.length : 0, state.targets.length);

// The role decides whether Stage 1 may run (signin.js).
window.addEventListener('kincal:role', () => syncGrid());

/** Puts state.checked and the reasons onto the checkboxes. */
export function syncGrid() {
  for (const box of document.querySelectorAll('#param-grid input[data-param]')) {
    const name = box.dataset.param;
    const on = state.checked.has(name);
    box.checked = on;
    const cell = box.closest('.pcell');
    const why = on ? `${name}: estimated` : `${name} frozen: ${state.reasons[name] || 'frozen by you'}`;
    cell.title = why;
    box.title = why;
    cell.classList.toggle('on', on);
  }
  const total = state.robot ? paramsNow().length : 0;
  $('model-count').textContent = `${state.checked.size} of ${total} estimated`;
  for (const b of document.querySelectorAll('.model-buttons button[data-model]')) {
    b.setAttribute('aria-pressed', String(b.dataset.model === state.modelKind));
  }
  const auto = state.modelKind === 'auto';
  $('auto-note').hidden = !auto;
  $('param-grid').classList.toggle('auto', auto);
  if (auto) $('model-count').textContent = 'chosen by cross-validation when Stage 2 runs';
  $('run-stage1').disabled = auto || !may('submit');
  $('run-stage1').title = auto ? 'Stage 1 assesses a set you choose: pick DH, DH(-), DH(-)(-) or parameters first' : may('submit') ? '' : whyNot('submit');
}

/** Fills the grid with the server's model `kind` (or the candidates of `auto`); the grid is
 *  aria-busy until the answer is in, and a later call wins over an earlier one. */
export async function applyModel(kind) {
  if (!state.robot) return;
  const mine = ++applying;
  const grid = $('param-grid');
  grid.setAttribute('aria-busy', 'true');
  let view;
  try {
    view = await serverModels();
  } catch (e) {
    if (mine === applying) {
      grid.setAttribute('aria-busy', 'false');
      $('model-count').textContent = `No model for this robot: ${e.message}`;
    }
    return;
  }
  if (mine !== applying) return;
  const pick = (model, tool) => view.models.find((m) => m.model === model && m.calibrate_tool === tool);
  const reasons = (m) => Object.fromEntries(m.frozen.map((f) => [f.param, f.reason]));
  if (kind === 'auto') {
    // The server picks the set; show the full model greyed as what it chooses from.
    const full = pick('dh', true);
    const why = reasons(full);
    state.checked = new Set();
    state.reasons = {};
    for (const p of view.parameters) state.reasons[p] = full.params.includes(p) ? 'a candidate: auto decides by cross-validation' : (why[p] || 'not a candidate');
  } else {
    const model = pick(kind, $('calibrate-tool').checked);
    state.checked = new Set(model.params);
    state.reasons = reasons(model);
  }
  state.modelKind = kind;
  grid.setAttribute('aria-busy', 'false');
  syncGrid();
}

export function onGridChange(e) {
  const box = e.target.closest('input[data-param]');
  if (!box) return;
  const name = box.dataset.param;
  if (box.checked) state.checked.add(name);
  else {
    state.checked.delete(name);
    if (!state.reasons[name]) state.reasons[name] = 'frozen by you';
  }
  state.modelKind = null;
  syncGrid();
}

export function freezeFlagged(names) {
  for (const name of names) {
    state.checked.delete(name);
    state.reasons[name] = 'flagged by Stage 1: its variance across the starts exceeds the threshold';
  }
  state.modelKind = null;
  syncGrid();
}

export function useRecommended(names) {
  const valid = new Set(paramsNow());
  const keep = new Set(names.filter((n) => valid.has(n)));
  for (const n of state.checked) if (!keep.has(n)) state.reasons[n] = 'not in the identifiability analysis\'s recommended selection';
  state.checked = keep;
  state.modelKind = null;
  syncGrid();
}
