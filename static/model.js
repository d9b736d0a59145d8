// Robots and models on the client: normalising the API's robot JSON, the parameter names of
// Table 3.1, and chapter 3.1's model builder (DH, DH(-), DH(-)(-)) so that an edited, unsaved
// robot still gets a model and every frozen parameter a reason. It mirrors src/calib/params.rs;
// the server's own selections win when it sends them.

export const TOOL_KEYS = ['x', 'y', 'z', 'rx', 'ry', 'rz'];
export const COLS = ['d', 'a', 'alpha', 'theta'];
const ZERO = 1e-9;

export const TARGET_KEYS = ['x', 'y', 'z'];

/** The offsets of target k >= 2 (an extra reflector): tool{k}_x, tool{k}_y, tool{k}_z. */
export function targetParams(k) {
  return TARGET_KEYS.map((a) => `tool${k}_${a}`);
}

/** Every parameter of an n-joint robot whose data has `targets` targets (reflectors). */
export function allParams(n, targets = 1) {
  const out = [];
  for (let i = 1; i <= n; i++) for (const c of COLS) out.push(`${c}${i}`);
  out.push(...TOOL_KEYS.map((k) => `tool_${k}`));
  for (let k = 2; k <= targets; k++) out.push(...targetParams(k));
  return out;
}

const num = (v, dflt = 0) => (typeof v === 'number' && Number.isFinite(v) ? v : Number.isFinite(Number(v)) && v !== '' && v !== null ? Number(v) : dflt);

/** Accepts {name,joints:[{d,a,alpha,theta}],tool} or the same under "robot", rows as arrays too. */
export function normaliseRobot(data) {
  const inner = data && ['spec', 'robot'].map((k) => data[k]).find((v) => v && typeof v === 'object' && !Array.isArray(v));
  const r = inner ? { name: data.name, ...inner } : data || {};
  const rows = Array.isArray(r.joints) ? r.joints : Array.isArray(r.rows) ? r.rows : Array.isArray(r.dh) ? r.dh : [];
  const joints = rows.map((row) => Array.isArray(row)
    ? { d: num(row[0]), a: num(row[1]), alpha: num(row[2]), theta: num(row[3]) }
    : { d: num(row.d), a: num(row.a), alpha: num(row.alpha), theta: num(row.theta ?? row.theta_offset ?? row.offset) });
  const t = r.tool || {};
  const tool = Object.fromEntries(TOOL_KEYS.map((k) => [k, num(t[k])]));
  const robot = { name: r.name || '', joints, tool };
  if (Array.isArray(r.targets)) robot.targets = r.targets.map((t) => ({ x: num(t && t.x), y: num(t && t.y), z: num(t && t.z) }));
  if (Array.isArray(r.pulses_per_rev)) robot.pulses_per_rev = r.pulses_per_rev;
  if (Array.isArray(r.limits)) robot.limits = r.limits.map((l) => [num(l && l[0]), num(l && l[1])]);
  return { robot, models: data && (data.models || r.models) };
}

const theta1Reason = 'distances do not see a rotation of the whole robot about the base axis (theta1 only rotates every point together) (§3.1)';
const lastRowReason = (name) => `the tool is calibrated, and ${name} of the last row is redundant with the tool position (§3.1, Table 3.6)`;
const toolOnAxisReason = (n) => `the tool point lies on the axis of joint ${n}, so theta${n} moves nothing`;

function dhMinusReason(col, i, row, last, parallelPrev, tool, onAxis) {
  const n = i + 1;
  const zero = (v) => Math.abs(v) < ZERO;
  if (col === 'alpha') return 'DH(-) freezes every twist: controllers do not let alpha be changed, and zero twists are discontinuous (§3.1)';
  if (col === 'theta' && i === 0) return theta1Reason;
  if (col === 'd' && i === 0 && !zero(row.d)) return 'distances do not see a translation of the whole robot along the base axis (d1 only shifts every point together) (§3.1)';
  if ((col === 'd' && zero(row.d)) || (col === 'a' && zero(row.a))) return `${col}${n} is zero-valued; DH(-) does not perturb zero lengths (§3.1)`;
  if ((col === 'd' || col === 'theta') && last && tool) return lastRowReason(`${col}${n}`);
  if (col === 'theta' && last && onAxis) return toolOnAxisReason(n);
  if (col === 'd' && parallelPrev) return `joints ${i} and ${n} are parallel, so d${i} and d${n} are redundant; d${i} is kept (§3.1)`;
  if (col === 'd' && !zero(row.a)) return `a${n} and d${n} of the same link are redundant (Figure 3.2); a${n} is kept`;
  return null;
}

/** Chapter 3.1's builder: {params:[names], frozen:{name: reason}}. Extra targets' offsets are
 * calibrated with the tool, and always when the robot gives no offset for them (the server
 * places those from the data: they are estimates, never known). */
export function buildModel(robot, kind, calibrateTool, targets = 1) {
  const n = robot.joints.length;
  const onAxis = Math.abs(robot.tool.x) < ZERO && Math.abs(robot.tool.y) < ZERO;
  const params = [];
  const frozen = {};
  robot.joints.forEach((row, i) => {
    const last = i + 1 === n;
    const parallelPrev = i > 0 && Math.abs(robot.joints[i - 1].alpha) < ZERO;
    for (const col of COLS) {
      let reason = null;
      if (kind === 'dh') {
        if (col === 'alpha' && Math.abs(row.alpha) < ZERO) reason = `zero-valued twist: joints ${i + 1} and ${i + 2} are parallel and perturbing alpha${i + 1} makes the model discontinuous (§3.1)`;
      } else if (kind === 'dh-') {
        reason = dhMinusReason(col, i, row, last, parallelPrev, calibrateTool, onAxis);
      } else if (col === 'theta') {
        if (i === 0) reason = theta1Reason;
        else if (last && calibrateTool) reason = lastRowReason(`theta${n}`);
        else if (last && onAxis) reason = toolOnAxisReason(n);
      } else {
        reason = 'DH(-)(-) calibrates the home position (joint offsets) only (§3.1, Table 3.5)';
      }
      const name = `${col}${i + 1}`;
      if (reason) frozen[name] = reason; else params.push(name);
    }
  });
  for (const k of TOOL_KEYS) {
    const name = `tool_${k}`;
    let reason = null;
    if (!calibrateTool) reason = 'tool not calibrated: its definition is taken as known';
    else if (k.startsWith('r') && kind !== 'dh') reason = 'the measured point is the tool frame\'s origin, so the tool orientation never moves it';
    if (reason) frozen[name] = reason; else params.push(name);
  }
  const declared = Array.isArray(robot.targets) ? robot.targets.length : 0;
  for (let k = 2; k <= targets; k++) {
    for (const name of targetParams(k)) {
      if (calibrateTool || k - 1 > declared) params.push(name);
      else frozen[name] = 'tool not calibrated: its definition is taken as known';
    }
  }
  return { params, frozen };
}

const MODEL_ALIASES = { dh: ['dh'], 'dh-': ['dh-', 'dh(-)', 'dh_minus', 'dhminus'], 'dh--': ['dh--', 'dh(-)(-)', 'dh_minus_minus', 'dhminusminus'] };
const TOOL_KEYS_TRUE = ['tool', 'with_tool', 'calibrate_tool', 'true', 'tool_on'];
const TOOL_KEYS_FALSE = ['no_tool', 'without_tool', 'false', 'tool_off'];

function frozenMap(frozen) {
  const out = {};
  if (Array.isArray(frozen)) {
    for (const f of frozen) {
      if (typeof f === 'string') out[f] = 'frozen by the model';
      else if (f && (f.name || f.param)) out[f.name || f.param] = f.reason || 'frozen by the model';
    }
  } else if (frozen && typeof frozen === 'object') {
    for (const [k, v] of Object.entries(frozen)) out[k] = typeof v === 'string' ? v : 'frozen by the model';
  }
  return out;
}

/** Finds the server's selection for (kind, tool) in whatever shape "models" has, or null. */
export function serverModel(models, kind, calibrateTool) {
  if (!models) return null;
  const found = [];
  const visit = (node, path) => {
    if (!node || typeof node !== 'object') return;
    if (Array.isArray(node.parameters) || Array.isArray(node.params)) {
      found.push({ node, path });
      return;
    }
    for (const [k, v] of Object.entries(node)) visit(v, path.concat(String(k).toLowerCase()));
  };
  visit(models, []);
  for (const { node, path } of found) {
    const m = String(node.model || node.kind || '').toLowerCase();
    const modelOk = m ? MODEL_ALIASES[kind].includes(m) : path.some((p) => MODEL_ALIASES[kind].includes(p));
    let tool = node.calibrate_tool;
    if (typeof tool !== 'boolean') {
      if (path.some((p) => TOOL_KEYS_FALSE.includes(p))) tool = false;
      else if (path.some((p) => TOOL_KEYS_TRUE.includes(p))) tool = true;
    }
    if (modelOk && tool === calibrateTool) {
      return { params: (node.parameters || node.params).map(String), frozen: frozenMap(node.frozen) };
    }
  }
  return null;
}

export function sameRobot(a, b) {
  if (!a || !b || a.joints.length !== b.joints.length) return false;
  const eq = (x, y) => Math.abs(x - y) < 1e-9;
  const la = a.limits || [];
  const lb = b.limits || [];
  const sameLimits = la.length === lb.length && la.every((l, i) => eq(l[0], lb[i][0]) && eq(l[1], lb[i][1]));
  return a.joints.every((r, i) => COLS.every((c) => eq(r[c], b.joints[i][c]))) && TOOL_KEYS.every((k) => eq(a.tool[k], b.tool[k])) && sameLimits;
}
