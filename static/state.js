// Shared page state and tiny DOM helpers.

export const $ = (id) => document.getElementById(id);

export const state = {
  robot: null, // {name, joints, tool}
  pristine: null, // the robot as the server sent it
  checked: new Set(),
  reasons: {}, // name -> why it is frozen
  modelKind: null,
  datasetId: null,
  targets: ['1'], // the selected dataset's targets (reflectors), in order
  validationId: null,
  trackedJob: null,
  shownJob: null,
  pollTimer: null,
};

export function show(el, msg) {
  el.textContent = msg || '';
  el.hidden = !msg;
}
