// Thin client for kincal's REST API (issue 4). Every call returns parsed JSON or throws an
// Error whose message is the server's {"error": ...} text, so the page can show it verbatim.

export class ApiError extends Error {
  constructor(status, message, body) {
    super(message);
    this.status = status;
    this.body = body;
  }
}

const TOKEN_KEY = 'kincal.token';

/** The API token the user signed in with (this tab only: sessionStorage), or ''. */
export function getToken() {
  try { return sessionStorage.getItem(TOKEN_KEY) || ''; } catch { return ''; }
}

export function setToken(token) {
  try {
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
  } catch { /* storage off: the token lives as long as the page */ }
}

async function request(method, path, body, headers = {}) {
  return (await send(method, path, body, headers)).data;
}

/** `request` that also gives the response, for its headers. */
async function send(method, path, body, headers = {}) {
  const init = { method, headers: { Accept: 'application/json', ...headers } };
  const token = getToken();
  if (token) init.headers.Authorization = `Bearer ${token}`;
  if (body instanceof FormData || typeof body === 'string') {
    init.body = body;
  } else if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers['Content-Type'] = 'application/json';
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch (e) {
    throw new ApiError(0, `cannot reach the server (${e.message})`);
  }
  const text = await res.text();
  let data = null;
  if (text) {
    try { data = JSON.parse(text); } catch { data = text; }
  }
  if (!res.ok) {
    const msg = (data && typeof data === 'object' && data.error) || (typeof data === 'string' && data) ||
      `${res.status} ${res.statusText}`;
    // A 401 brings the sign-in box back (see signin.js).
    if (res.status === 401) window.dispatchEvent(new CustomEvent('kincal:unauthorized', { detail: String(msg) }));
    throw new ApiError(res.status, String(msg), data);
  }
  return { data, res };
}

/**
 * GET `path` with the token, for what links cannot carry (a link sends no Authorization):
 * the Response of a 2xx, else an ApiError with the server's message (a 401 brings sign-in back).
 */
export async function fetchAuthed(path) {
  const headers = {};
  const token = getToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  let res;
  try { res = await fetch(path, { headers }); } catch (e) { throw new ApiError(0, `cannot reach the server (${e.message})`); }
  if (res.ok) return res;
  let msg = '';
  try { msg = (await res.json()).error || ''; } catch { /* not JSON */ }
  msg = msg || `${res.status} ${res.statusText}`;
  if (res.status === 401) window.dispatchEvent(new CustomEvent('kincal:unauthorized', { detail: String(msg) }));
  throw new ApiError(res.status, String(msg));
}

/** Every page of a list: the server sends a page at a time, with the next page's cursor in the
 *  `next-cursor` header (at most `maxPages` pages are read). */
async function listAll(path, maxPages = 50) {
  const items = [];
  let cursor = null;
  for (let i = 0; i < maxPages; i++) {
    const url = cursor ? `${path}?cursor=${encodeURIComponent(cursor)}` : path;
    const { data, res } = await send('GET', url);
    items.push(...data);
    cursor = res.headers && res.headers.get ? res.headers.get('next-cursor') : null;
    if (!cursor) break;
  }
  return items;
}

/** The query string of an upload's file format; only what differs from kincal's own format. */
export function formatQuery(format) {
  const q = new URLSearchParams();
  const f = format || {};
  if (f.length_unit && f.length_unit !== 'mm') q.set('length_unit', f.length_unit);
  if (f.angle_unit && f.angle_unit !== 'deg') q.set('angle_unit', f.angle_unit);
  if (f.delimiter) q.set('delimiter', f.delimiter);
  if (f.columns && f.columns.trim()) q.set('columns', f.columns.trim());
  const s = q.toString();
  return s ? `?${s}` : '';
}

export const api = {
  robots: () => listAll('/api/robots'),
  robot: (name) => request('GET', `/api/robots/${encodeURIComponent(name)}`),
  saveRobot: (robot) => request('POST', '/api/robots', robot),
  /** Every model of a robot (a name or a `RobotSpec`) for data with `targets` targets. */
  models: (body) => request('POST', '/api/models', body),
  datasets: () => listAll('/api/datasets'),
  /** One file; `format` {length_unit, angle_unit, delimiter, columns} goes in the query. */
  uploadDataset(file, name, format) {
    const form = new FormData();
    form.append('file', file, file.name || 'data.csv');
    if (name) form.append('name', name);
    return request('POST', `/api/datasets${formatQuery(format)}`, form);
  },
  /** A joints file and a positions file, paired row by row. */
  /** A joints file and its positions files: one per target (reflector), in order. */
  uploadPair(joints, positions, name, format) {
    const form = new FormData();
    form.append('joints', joints, joints.name || 'joints.txt');
    for (const p of [].concat(positions)) form.append('positions', p, p.name || 'positions.txt');
    if (name) form.append('name', name);
    return request('POST', `/api/datasets${formatQuery(format)}`, form);
  },
  /** The newest page of jobs (the table shows the newest 100). */
  jobs: () => request('GET', '/api/jobs'),
  job: (id) => request('GET', `/api/jobs/${encodeURIComponent(id)}`),
  submitJob: (body) => request('POST', '/api/jobs', body),
  /** Each point's remaining error with its joint readings (a succeeded Stage 2 job). */
  jointResiduals: (id) => request('GET', `/api/jobs/${encodeURIComponent(id)}/joint-residuals`),
  cancelJob: (id) => request('POST', `/api/jobs/${encodeURIComponent(id)}/cancel`),
  health: () => request('GET', '/healthz'),
  me: () => request('GET', '/api/me'),
  plan: (body) => request('POST', '/api/plans', body),
};
