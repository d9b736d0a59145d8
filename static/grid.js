// Step 3: the parameter grid of Table 3.1 (checked = estimated), filled by the model buttons,
// and the changes Stage 1's results make to it (freeze flagged, use the recommended selection).

import { COLS, TARGET_KEYS, TOOL_KEYS, allParams, buildModel, sameRobot, serverModel } from './model.js';
import { esc } from './format.js';
import { state, $ } from './state.js';
import { may, whyNot } from './signin.js';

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

export function applyModel(kind) {
  if (!state.robot) return;
  if (kind === 'auto') {
    // The server picks the set; show the full model greyed as what it chooses from.
    const full = buildModel(state.robot, 'dh', true, state.targets.length);
    state.checked = new Set();
    state.reasons = {};
    for (const p of paramsNow()) {
      state.reasons[p] = full.params.includes(p) ? 'a candidate: auto decides by cross-validation' : (full.frozen[p] || 'not a candidate');
    }
    state.modelKind = 'auto';
    syncGrid();
    return;
  }
  const tool = $('calibrate-tool').checked;
  const fromServer = sameRobot(state.robot, state.pristine) ? serverModel(state.models, kind, tool) : null;
  const local = buildModel(state.robot, kind, tool, state.targets.length);
  const model = fromServer && kind !== 'dh' ? fromServer : local;
  const valid = new Set(paramsNow());
  state.checked = new Set(model.params.filter((p) => valid.has(p)));
  // The server's selections know one target: the extra targets' offsets come from the builder.
  for (const p of local.params) if (/^tool\d+_/.test(p)) state.checked.add(p);
  state.reasons = { ...local.frozen, ...model.frozen };
  state.modelKind = kind;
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
