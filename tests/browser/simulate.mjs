// Fallback simulator for the e2e test when `kincal simulate` is not available: HP20D forward
// kinematics (A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i + offset_i, tool point
// = A_1..A_6 * (x, y, z)), with Table 4.1's estimates as the true robot, a random measuring frame
// and Gaussian noise. Writes a 3D calibration CSV (q1..q6,x,y,z in degrees and mm).

const RAD = Math.PI / 180;

export const HP20D = {
  rows: [[0, 150, 90, 0], [0, 760, 0, 90], [0, 140, 90, 0], [795, 0, -90, 0], [0, 0, 90, -90], [105, 0, 0, 0]],
  tool: [2.549, 0.342, 70.079],
};

/** Table 4.1's 3DCAL estimates: absolute a/d/tool, offset errors for theta (degrees). */
const TRUTH = { a1: 149.901, a2: 760.971, a3: 140.071, d4: 794.966, theta2: 0.135, theta3: 1.001, theta4: -0.156, theta5: 0.614, tool_x: 0.046, tool_y: 0.015, tool_z: 70.615 };

function mul(A, B) {
  const C = new Array(16).fill(0);
  for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) for (let k = 0; k < 4; k++) C[i * 4 + j] += A[i * 4 + k] * B[k * 4 + j];
  return C;
}

function dh(theta, d, a, alpha) {
  const ct = Math.cos(theta), st = Math.sin(theta), ca = Math.cos(alpha), sa = Math.sin(alpha);
  return [ct, -st * ca, st * sa, a * ct, st, ct * ca, -ct * sa, a * st, 0, sa, ca, d, 0, 0, 0, 1];
}

export function toolPoint(rows, tool, qDeg) {
  let T = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];
  rows.forEach(([d, a, alpha, off], i) => { T = mul(T, dh((qDeg[i] + off) * RAD, d, a, alpha * RAD)); });
  const [x, y, z] = tool;
  return [0, 1, 2].map((r) => T[r * 4] * x + T[r * 4 + 1] * y + T[r * 4 + 2] * z + T[r * 4 + 3]);
}

function rng(seed) {
  let s = seed >>> 0 || 1;
  const u = () => ((s = (s * 1664525 + 1013904223) >>> 0) + 0.5) / 2 ** 32;
  return { u, n: () => Math.sqrt(-2 * Math.log(u())) * Math.cos(2 * Math.PI * u()) };
}

function rotation(a, b, c) {
  const [ca, sa, cb, sb, cc, sc] = [Math.cos(a), Math.sin(a), Math.cos(b), Math.sin(b), Math.cos(c), Math.sin(c)];
  return [[cc * cb, cc * sb * sa - sc * ca, cc * sb * ca + sc * sa], [sc * cb, sc * sb * sa + cc * ca, sc * sb * ca - cc * sa], [-sb, cb * sa, cb * ca]];
}

export function simulateCsv({ points = 60, noise = 0.02, seed = 1 } = {}) {
  const g = rng(seed);
  const rows = HP20D.rows.map(([d, a, alpha, off], i) => [TRUTH[`d${i + 1}`] ?? d, TRUTH[`a${i + 1}`] ?? a, alpha, off + (TRUTH[`theta${i + 1}`] ?? 0)]);
  const tool = [TRUTH.tool_x, TRUTH.tool_y, TRUTH.tool_z];
  const R = rotation(g.u() * 0.4, g.u() * 0.4, g.u() * 3);
  const t = [1500 + g.u() * 100, -200 + g.u() * 100, 300 + g.u() * 100];
  const ranges = [[-60, 60], [-30, 50], [-40, 40], [-90, 90], [-70, 70], [-120, 120]];
  const lines = ['q1,q2,q3,q4,q5,q6,x,y,z'];
  for (let k = 0; k < points; k++) {
    const q = ranges.map(([lo, hi]) => lo + (hi - lo) * g.u());
    const p = toolPoint(rows, tool, q);
    const m = R.map((row, i) => row[0] * p[0] + row[1] * p[1] + row[2] * p[2] + t[i] + noise * g.n());
    lines.push(q.map((v) => v.toFixed(4)).concat(m.map((v) => v.toFixed(4))).join(','));
  }
  return lines.join('\n') + '\n';
}
