// Step 1: pick a preset or saved robot, edit its DH table and tool, save it as a custom robot.

import { api } from './api.js';
import { esc } from './format.js';

const DEFAULT_ROBOT = 'HP20D';

/** The columns of a DH row and the keys of the tool, as `RobotSpec` has them. */
export const COLS = ['d', 'a', 'alpha', 'theta'];
export const TOOL_KEYS = ['x', 'y', 'z', 'rx', 'ry', 'rz'];

/** A robot as the editor holds it: the `spec` of GET /api/robots/{name} (a `RobotSpec`). */
export function robotOf(view) {
  return structuredClone({ ...view.spec, name: view.name });
}

export function sameRobot(a, b) {
  if (!a || !b || a.joints.length !== b.joints.length) return false;
  const eq = (x, y) => Math.abs(x - y) < 1e-9;
  const la = a.limits || [];
  const lb = b.limits || [];
  const sameLimits = la.length === lb.length && la.every((l, i) => eq(l[0], lb[i][0]) && eq(l[1], lb[i][1]));
  return a.joints.every((r, i) => COLS.every((c) => eq(r[c], b.joints[i][c]))) && TOOL_KEYS.every((k) => eq(a.tool[k], b.tool[k])) && sameLimits;
}

/** The robot a request sends: the loaded robot's name, or the edited robot whole. */
export function robotRef(state) {
  return sameRobot(state.robot, state.pristine) ? state.robot.name : { ...state.robot, name: state.robot.name || 'edited' };
}

export async function setupRobot({ state, $, applyModel, renderGrid }) {
  const select = $('robot-select');
  const msg = $('robot-msg');
  const savedNames = new Set();
  const say = (text, bad = false) => { msg.textContent = text; msg.classList.toggle('bad', bad); };

  function markEdited() {
    const edited = !sameRobot(state.robot, state.pristine);
    $('robot-card').classList.toggle('edited', edited);
    say(edited ? 'Edited: jobs will send this DH table; save it to keep it.' : '');
  }

  function renderDh() {
    const body = $('dh-table').querySelector('tbody');
    const lim = state.robot.limits;
    const limitCell = (i, k) => `<td><input type="number" step="any" data-joint="${i}" data-limit="${k}" value="${lim && lim[i] ? lim[i][k] : ''}" aria-label="q${i + 1} ${k ? 'max' : 'min'}, deg"></td>`;
    body.innerHTML = state.robot.joints.map((row, i) => `<tr><th scope="row">${i + 1}</th>${COLS.map((c) =>
      `<td><input type="number" step="any" data-joint="${i}" data-col="${c}" value="${row[c]}" aria-label="${c}${i + 1}"></td>`).join('')}${limitCell(i, 0)}${limitCell(i, 1)}</tr>`).join('');
    for (const input of document.querySelectorAll('#tool-table input[data-tool]')) input.value = state.robot.tool[input.dataset.tool];
  }

  function afterShapeChange() {
    renderDh();
    renderGrid();
    markEdited();
    return applyModel(state.modelKind || 'dh-');
  }

  async function load(name) {
    say('');
    try {
      const robot = robotOf(await api.robot(name));
      state.robot = robot;
      state.pristine = structuredClone(robot);
      // The dissertation calibrates the HP20D's tool (Table 3.2) but not the MH5-Hi's or MH6's.
      if (!savedNames.has(name)) $('calibrate-tool').checked = robot.name.toUpperCase() === 'HP20D';
      $('robot-name').value = '';
      $('robot-name').placeholder = `name, e.g. ${robot.name}-cell2`;
      renderDh();
      renderGrid();
      markEdited();
      // A new calibration starts on Auto (the recipe for real data); a model the user chose stays.
      await applyModel(state.modelKind || 'auto');
      $('robot-card').dataset.loaded = robot.name;
    } catch (e) {
      say(`Cannot load robot ${name}: ${e.message}`, true);
    }
  }

  async function refreshList(selectName) {
    let list = [];
    try { list = await api.robots(); } catch (e) { say(`Cannot list robots: ${e.message}`, true); }
    const items = list;
    const isSaved = (r) => r.source === 'saved';
    const opt = (r) => `<option value="${esc(r.name)}">${esc(r.name)}</option>`;
    const presets = items.filter((r) => !isSaved(r));
    const custom = items.filter(isSaved);
    custom.forEach((r) => savedNames.add(r.name));
    select.innerHTML = `<optgroup label="Presets">${presets.map(opt).join('')}</optgroup>` +
      (custom.length ? `<optgroup label="Saved">${custom.map(opt).join('')}</optgroup>` : '');
    const names = items.map((r) => r.name);
    const pick = names.includes(selectName) ? selectName : names.includes(DEFAULT_ROBOT) ? DEFAULT_ROBOT : names[0];
    if (pick) {
      select.value = pick;
      await load(pick);
    }
  }

  select.addEventListener('change', () => load(select.value));

  /** The limits as typed: every cell empty (none), or every cell a number with min < max. */
  function readLimits() {
    const cells = [...document.querySelectorAll('#dh-table input[data-limit]')];
    if (cells.every((c) => c.value.trim() === '')) return { limits: undefined };
    const n = state.robot.joints.length;
    const limits = Array.from({ length: n }, () => [NaN, NaN]);
    for (const c of cells) limits[Number(c.dataset.joint)][Number(c.dataset.limit)] = c.value.trim() === '' ? NaN : Number(c.value);
    const bad = limits.findIndex(([lo, hi]) => !Number.isFinite(lo) || !Number.isFinite(hi) || lo >= hi);
    if (bad >= 0) return { error: `Joint ${bad + 1}: give both limits with min below max, or leave every limit empty.` };
    return { limits };
  }

  $('dh-table').addEventListener('input', (e) => {
    const t = e.target;
    if (t.dataset.limit !== undefined) {
      const { limits, error } = readLimits();
      for (const c of document.querySelectorAll('#dh-table input[data-limit]')) c.classList.toggle('invalid', Boolean(error) && c.value.trim() !== '' && !Number.isFinite(Number(c.value)));
      if (!error) {
        if (limits) state.robot.limits = limits;
        else delete state.robot.limits;
      }
      markEdited();
      if (error) say(error, true);
      return;
    }
    if (!t.dataset.col) return;
    const v = Number(t.value);
    t.classList.toggle('invalid', t.value === '' || !Number.isFinite(v));
    if (Number.isFinite(v) && t.value !== '') state.robot.joints[Number(t.dataset.joint)][t.dataset.col] = v;
    markEdited();
  });
  $('dh-table').addEventListener('change', () => applyModel(state.modelKind || 'dh-'));
  $('tool-table').addEventListener('input', (e) => {
    const t = e.target;
    const v = Number(t.value);
    t.classList.toggle('invalid', t.value === '' || !Number.isFinite(v));
    if (Number.isFinite(v) && t.value !== '') state.robot.tool[t.dataset.tool] = v;
    markEdited();
  });
  $('add-joint').addEventListener('click', () => {
    state.robot.joints.push({ d: 0, a: 0, alpha: 0, theta: 0 });
    if (state.robot.pulses_per_rev) delete state.robot.pulses_per_rev;
    if (state.robot.limits) state.robot.limits.push([-180, 180]);
    afterShapeChange();
  });
  $('remove-joint').addEventListener('click', () => {
    if (state.robot.joints.length <= 1) return;
    state.robot.joints.pop();
    if (state.robot.pulses_per_rev) delete state.robot.pulses_per_rev;
    if (state.robot.limits) state.robot.limits.pop();
    afterShapeChange();
  });
  $('save-robot').addEventListener('click', async () => {
    const name = $('robot-name').value.trim();
    if (!name) return say('Give the robot a name first.', true);
    if (document.querySelector('#robot-card input.invalid')) return say('Some DH values are not numbers.', true);
    const typed = readLimits();
    if (typed.error) return say(typed.error, true);
    const robot = { name, joints: state.robot.joints, tool: state.robot.tool };
    if (state.robot.pulses_per_rev) robot.pulses_per_rev = state.robot.pulses_per_rev;
    if (typed.limits) robot.limits = typed.limits;
    try {
      await api.saveRobot(robot);
      await refreshList(name);
      say(`Saved ${name}.`);
    } catch (e) {
      say(`Not saved: ${e.message}`, true);
    }
  });

  await refreshList();
  // Loads the list again (after a sign-in that follows a 401).
  return { refresh: () => refreshList(select.value) };
}
