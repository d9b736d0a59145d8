// Formatting helpers shared by the tables and plots. Missing values are shown as "—".

export const DASH = '—';

export function isNum(v) {
  return typeof v === 'number' && Number.isFinite(v);
}

/** Fixed decimals, as in Tables 3.6 and 4.1 (three by default). */
export function fixed(v, digits = 3) {
  if (!isNum(v)) return DASH;
  const s = v.toFixed(digits);
  return /^-0\.?0*$/.test(s) ? s.slice(1) : s;
}

/** Small magnitudes (standard errors, variances, costs) keep three significant digits. */
export function sig(v, digits = 3) {
  if (!isNum(v)) return DASH;
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e-3 && a < 1e5) return fixed(v, Math.max(0, digits - 1 - Math.floor(Math.log10(a))));
  return v.toExponential(digits - 1);
}

export function text(v) {
  return v === undefined || v === null || v === '' ? DASH : String(v);
}

export function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
}

export function when(iso) {
  if (!iso) return DASH;
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return text(iso);
  return d.toLocaleString(undefined, { month: 'short', day: 'numeric', hour: '2-digit', minute: '2-digit', second: '2-digit' });
}

export function ms(v) {
  if (!isNum(v)) return DASH;
  return v < 1000 ? `${sig(v)} ms` : `${sig(v / 1000)} s`;
}

const TOOL_LABEL = { x: 'X', y: 'Y', z: 'Z', rx: 'RX', ry: 'RY', rz: 'RZ' };
const GREEK = { alpha: 'α', theta: 'θ' };

/** "a1" -> a<sub>1</sub>; "theta2" -> θ<sub>2</sub> offset (the API gives the joint offset, not δθ); "tool_x" -> X<sub>tool</sub>. */
export function paramHtml(name) {
  const tool = /^tool_(x|y|z|rx|ry|rz)$/.exec(name);
  if (tool) return `${TOOL_LABEL[tool[1]]}<sub>tool</sub>`;
  const target = /^tool(\d+)_(x|y|z)$/.exec(name);
  if (target) return `${TOOL_LABEL[target[2]]}<sub>tool ${target[1]}</sub>`;
  const m = /^(d|a|alpha|theta)(\d+)$/.exec(name);
  if (!m) return esc(name);
  const sym = GREEK[m[1]] || m[1];
  return `${sym}<sub>${m[2]}</sub>${m[1] === 'theta' ? ' offset' : ''}`;
}

export function unitOf(name, given) {
  if (given) return given === 'deg' ? 'deg' : given;
  return /^(alpha|theta)\d+$|^tool_r[xyz]$/.test(name) ? 'deg' : 'mm';
}

export function unitLabel(u) {
  return u === 'deg' ? 'degrees' : u === 'mm' ? 'mm' : text(u);
}
