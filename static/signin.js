// Sign-in: the API token, kept in sessionStorage (this tab only) and sent on every request
// (api.js). A 401 from any call opens the box again with the server's message. Who is signed
// in, and with which role, comes from GET /api/me; what the role may not do is disabled.

import { api, getToken, setToken } from './api.js';
import { $ } from './state.js';

/** The caller as the server sees it: accounts off means everyone may do everything. */
export const session = { known: false, accounts: false, name: null, role: 'viewer' };

const RANK = { viewer: 0, operator: 1, admin: 2 };
const rank = () => (session.known ? RANK[session.role] ?? 0 : 0);

/**
 * May the caller do `action`? upload and submit need an operator, robot (save a custom robot)
 * an admin; change (cancel or delete) needs an admin, or the operator who owns it.
 */
export function may(action, owner) {
  if (session.known && !session.accounts) return true;
  const r = rank();
  if (action === 'upload' || action === 'submit') return r >= RANK.operator;
  if (action === 'robot') return r >= RANK.admin;
  if (action === 'change') {
    if (r >= RANK.admin) return true;
    return r >= RANK.operator && typeof owner === 'string' && owner.toLowerCase() === String(session.name || '').toLowerCase();
  }
  return true;
}

const NEEDS = { upload: 'operator', submit: 'operator', robot: 'admin' };

/** Why an action is disabled, for its title. */
export function whyNot(action) {
  const who = session.name ? `${session.name} is a ${session.role}` : 'not signed in';
  if (action === 'change') return `only its owner (an operator) or an admin may cancel it; ${who}`;
  return `needs the ${NEEDS[action]} role; ${who}`;
}

function allow(id, action) {
  const el = $(id);
  if (!el) return;
  const ok = may(action);
  if (!ok) el.disabled = true;
  else if (el.dataset.roleDisabled === 'true') el.disabled = false;
  el.dataset.roleDisabled = String(!ok);
  if (!ok) el.title = whyNot(action);
  else if (el.title.startsWith('needs the ')) el.title = '';
}

/** Disables what the role may not do (and enables it again after a sign-in). */
export function applyRole() {
  for (const id of ['csv-file', 'joints-file', 'positions-file', 'validation-file', 'upload-pair']) allow(id, 'upload');
  for (const id of ['run-stage1', 'run-stage2']) allow(id, 'submit');
  allow('save-robot', 'robot');
  // Controls with conditions of their own (a pair needs both files, Stage 1 no auto model)
  // apply them again, with may(), where they are kept (data.js, grid.js).
  window.dispatchEvent(new Event('kincal:role'));
  $('drop-zone').classList.toggle('disabled', !may('upload'));
  document.body.dataset.role = session.known ? (session.accounts ? session.role : 'open') : '';
}

/** Nobody is known to be signed in (signed out, or a 401). */
function forget() {
  Object.assign(session, { known: false, accounts: true, name: null, role: 'viewer' });
}

function render(message) {
  const signed = session.known && session.accounts;
  $('signin-form').hidden = (signed || (session.known && !session.accounts)) && !message;
  $('signed-in').hidden = !signed || Boolean(message);
  $('open-server').hidden = !(session.known && !session.accounts) || Boolean(message);
  $('who').textContent = signed ? `signed in as ${session.name} (${session.role})` : '';
  $('who').dataset.role = signed ? session.role : '';
  $('signin-msg').textContent = message || '';
  $('signin-msg').hidden = !message;
}

/** Asks the server who we are; a 401 leaves the sign-in box open. */
export async function refreshSession() {
  try {
    const me = await api.me();
    Object.assign(session, { known: true, accounts: Boolean(me.accounts), name: me.name, role: me.role });
    render('');
  } catch (e) {
    forget();
    if (e.status !== 401) render(`cannot tell who is signed in: ${e.message}`);
  }
  applyRole();
  return session;
}

export function setupSignin() {
  $('signin-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    const t = $('token-input').value.trim();
    if (!t) return;
    setToken(t);
    $('token-input').value = '';
    const before = session.known;
    await refreshSession();
    // Lists that a 401 left empty are loaded again.
    if (session.known) window.dispatchEvent(new CustomEvent('kincal:signed-in', { detail: { reload: !before } }));
  });
  $('sign-out').addEventListener('click', () => {
    setToken('');
    forget();
    render('');
    applyRole();
  });
  window.addEventListener('kincal:unauthorized', (e) => {
    setToken('');
    forget();
    render(`${e.detail}: sign in with an API token`);
    applyRole();
    $('token-input').focus();
  });
  render('');
}
