// Hand-drawn SVG plots (no chart library, works offline): the cost per iteration on a log scale
// (Figure 3.6), each point's residual before and after calibration, and Stage 1's variances.

import { esc, sig, isNum } from './format.js';

const W = 480;
const H = 250;
const M = { l: 58, r: 14, t: 14, b: 40 };
const PW = W - M.l - M.r;
const PH = H - M.t - M.b;

function frame(id, title, body, legend = '') {
  return `<figure class="plot" id="${id}"><figcaption>${esc(title)}</figcaption>
<svg viewBox="0 0 ${W} ${H}" role="img" aria-label="${esc(title)}" preserveAspectRatio="xMidYMid meet">${body}</svg>${legend}</figure>`;
}

function empty(id, title, why) {
  return frame(id, title, `<text x="${W / 2}" y="${H / 2}" text-anchor="middle" class="plot-empty">${esc(why)}</text>`);
}

/** Log-axis ticks: the powers of ten covering [lo, hi], thinned to at most 6. */
function logTicks(lo, hi) {
  let a = Math.floor(Math.log10(lo));
  let b = Math.ceil(Math.log10(hi));
  if (a === b) { a -= 1; b += 1; }
  const step = Math.max(1, Math.ceil((b - a) / 6));
  const ticks = [];
  for (let e = a; e <= b; e += step) ticks.push(e);
  return { a, b: ticks[ticks.length - 1] < b ? ticks[ticks.length - 1] + step : b, ticks };
}

function niceTicks(lo, hi, count = 5) {
  const span = hi - lo || 1;
  const raw = span / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => span / s <= count) || mag * 10;
  const start = Math.floor(lo / step) * step;
  const ticks = [];
  for (let v = start; v <= hi + step * 1e-9; v += step) ticks.push(Number(v.toFixed(12)));
  return { lo: start, hi: ticks[ticks.length - 1], ticks };
}

function powLabel(e) {
  return e === 0 ? '1' : e === 1 ? '10' : `10<tspan dy="-5" font-size="9">${e}</tspan>`;
}

function axes(yTicksSvg, xTicksSvg, xlabel, ylabel) {
  return `<g class="axis">${yTicksSvg}${xTicksSvg}
<line x1="${M.l}" y1="${M.t}" x2="${M.l}" y2="${M.t + PH}"/><line x1="${M.l}" y1="${M.t + PH}" x2="${M.l + PW}" y2="${M.t + PH}"/>
<text x="${M.l + PW / 2}" y="${H - 6}" text-anchor="middle" class="axis-label">${esc(xlabel)}</text>
<text transform="translate(13 ${M.t + PH / 2}) rotate(-90)" text-anchor="middle" class="axis-label">${esc(ylabel)}</text></g>`;
}

function xIntTicks(n, xOf) {
  const { ticks } = niceTicks(0, Math.max(1, n - 1), Math.min(8, Math.max(1, n - 1)));
  return ticks.filter((t) => Number.isInteger(t) && t <= n - 1).map((t) =>
    `<line x1="${xOf(t)}" y1="${M.t + PH}" x2="${xOf(t)}" y2="${M.t + PH + 4}"/><text x="${xOf(t)}" y="${M.t + PH + 16}" text-anchor="middle">${t}</text>`).join('');
}

/** Figure 3.6's convergence plot: cost at each iteration, log scale. */
export function costPlot(history) {
  const title = 'Cost at each iteration (log scale)';
  const ys = Array.isArray(history) ? history.filter(isNum) : [];
  const pos = ys.filter((v) => v > 0);
  if (ys.length === 0 || pos.length === 0) return empty('plot-cost', title, 'no cost history in this result');
  const floor = Math.min(...pos);
  const vals = ys.map((v) => Math.max(v, floor));
  const { a, b, ticks } = logTicks(Math.min(...vals), Math.max(...vals));
  const n = vals.length;
  const xOf = (i) => M.l + (n === 1 ? PW / 2 : (i / (n - 1)) * PW);
  const yOf = (v) => M.t + PH - ((Math.log10(v) - a) / (b - a)) * PH;
  const yt = ticks.map((e) => `<line class="grid" x1="${M.l}" y1="${yOf(10 ** e)}" x2="${M.l + PW}" y2="${yOf(10 ** e)}"/><text x="${M.l - 6}" y="${yOf(10 ** e) + 4}" text-anchor="end">${powLabel(e)}</text>`).join('');
  const pts = vals.map((v, i) => `${xOf(i).toFixed(1)},${yOf(v).toFixed(1)}`).join(' ');
  const dots = vals.map((v, i) => `<circle cx="${xOf(i).toFixed(1)}" cy="${yOf(v).toFixed(1)}" r="2.6"><title>iteration ${i}: ${sig(ys[i], 4)}</title></circle>`).join('');
  return frame('plot-cost', title, `${axes(yt, xIntTicks(n, xOf), 'iteration', 'cost (mm²)')}<polyline class="series-a" points="${pts}"/><g class="series-a-dots">${dots}</g>`);
}

/** Each point's residual before and after calibration: dots on a log scale, dashed RMS lines.
 * `flagged` (indices into the arrays) are ringed as suspected outliers; `threshold` draws the
 * outlier screen's limit. */
export function residualPlot(before, after, rmsBefore, rmsAfter, flagged = [], threshold = null) {
  const title = 'Residual of each point, before and after (log scale)';
  const b = Array.isArray(before) ? before : [];
  const a = Array.isArray(after) ? after : [];
  const out = new Set((Array.isArray(flagged) ? flagged : []).filter((i) => Number.isInteger(i) && i >= 0 && i < Math.max(b.length, a.length)));
  const n = Math.max(b.length, a.length);
  const all = b.concat(a, isNum(threshold) ? [threshold] : []).filter(isNum).map(Math.abs).filter((v) => v > 0);
  if (n === 0 || all.length === 0) return empty('plot-residuals', title, 'no per-point residuals in this result');
  const { a: lo, b: hi, ticks } = logTicks(Math.min(...all), Math.max(...all));
  const xOf = (i) => M.l + (n === 1 ? PW / 2 : (i / (n - 1)) * PW);
  const yOf = (v) => M.t + PH - ((Math.log10(Math.max(Math.abs(v), 10 ** lo)) - lo) / (hi - lo)) * PH;
  const yt = ticks.map((e) => `<line class="grid" x1="${M.l}" y1="${yOf(10 ** e)}" x2="${M.l + PW}" y2="${yOf(10 ** e)}"/><text x="${M.l - 6}" y="${yOf(10 ** e) + 4}" text-anchor="end">${powLabel(e)}</text>`).join('');
  const dots = (arr, cls) => arr.map((v, i) => (isNum(v)
    ? `<circle class="${cls}" cx="${xOf(i).toFixed(1)}" cy="${yOf(v).toFixed(1)}" r="2.8"><title>point ${i + 1}: ${sig(v, 4)} mm</title></circle>` : '')).join('');
  const rings = [...out].filter((i) => isNum(a[i])).map((i) =>
    `<circle class="dot-outlier" data-row="${i}" cx="${xOf(i).toFixed(1)}" cy="${yOf(a[i]).toFixed(1)}" r="5.5"><title>point ${i + 1}: ${sig(a[i], 4)} mm, suspected outlier</title></circle>`).join('');
  const rms = (v, cls) => (isNum(v) && v > 0 ? `<line class="${cls}" x1="${M.l}" y1="${yOf(v).toFixed(1)}" x2="${M.l + PW}" y2="${yOf(v).toFixed(1)}"><title>RMS ${sig(v, 4)} mm</title></line>` : '');
  const th = isNum(threshold) && threshold > 0 ? `<line class="threshold" x1="${M.l}" y1="${yOf(threshold).toFixed(1)}" x2="${M.l + PW}" y2="${yOf(threshold).toFixed(1)}"><title>outlier threshold ${sig(threshold, 4)} mm</title></line>` : '';
  const xt = niceTicks(1, n, Math.min(8, n)).ticks.filter((t) => Number.isInteger(t) && t >= 1 && t <= n)
    .map((t) => `<text x="${xOf(t - 1).toFixed(1)}" y="${M.t + PH + 16}" text-anchor="middle">${t}</text>`).join('');
  const legend = `<div class="legend"><span class="key key-b"></span> before <span class="key key-a"></span> after <span class="key key-th"></span> RMS${th ? ' / threshold' : ''}${out.size ? ' <span class="key key-out"></span> suspected outlier' : ''}</div>`;
  return frame('plot-residuals', title, `${axes(yt, xt, 'point', 'residual (mm)')}${rms(rmsBefore, 'rms-before')}${rms(rmsAfter, 'rms-after')}${th}<g>${dots(b, 'dot-before')}${dots(a, 'dot-after')}</g><g class="outliers">${rings}</g>`, legend);
}

/** Stage 1: variance of each parameter across the starts (log scale), flagged in red. */
export function variancePlot(params, threshold) {
  const title = 'Stage 1 variance across starts (log scale)';
  const rows = (Array.isArray(params) ? params : []).filter((p) => p && isNum(p.variance));
  if (rows.length === 0) return empty('plot-variance', title, 'no variances in this result');
  const h = Math.max(H, M.t + M.b + rows.length * 16);
  const ph = h - M.t - M.b;
  const floorV = 1e-12;
  const vals = rows.map((p) => Math.max(p.variance, floorV));
  const lo = Math.max(floorV, Math.min(...vals, isNum(threshold) && threshold > 0 ? threshold : Infinity));
  const { a, b, ticks } = logTicks(lo, Math.max(...vals, isNum(threshold) ? threshold : 0, lo * 10));
  const left = 70;
  const pw = W - left - M.r;
  const xOf = (v) => left + ((Math.log10(Math.max(v, 10 ** a)) - a) / (b - a)) * pw;
  const band = ph / rows.length;
  const bars = rows.map((p, i) => {
    const y = M.t + i * band + band * 0.15;
    const cls = p.flagged ? 'bar-flagged' : 'bar-ok';
    return `<rect class="${cls}" x="${left}" y="${y.toFixed(1)}" width="${Math.max(1, xOf(vals[i]) - left).toFixed(1)}" height="${(band * 0.7).toFixed(1)}"><title>${esc(p.name)}: ${sig(p.variance, 4)}</title></rect>
<text x="${left - 6}" y="${(y + band * 0.5).toFixed(1)}" text-anchor="end" class="bar-label">${esc(p.name)}</text>`;
  }).join('');
  const xt = ticks.map((e) => `<line class="grid" x1="${xOf(10 ** e)}" y1="${M.t}" x2="${xOf(10 ** e)}" y2="${M.t + ph}"/><text x="${xOf(10 ** e)}" y="${M.t + ph + 16}" text-anchor="middle">${powLabel(e)}</text>`).join('');
  const th = isNum(threshold) && threshold > 0
    ? `<line class="threshold" x1="${xOf(threshold)}" y1="${M.t}" x2="${xOf(threshold)}" y2="${M.t + ph}"><title>threshold ${sig(threshold)}</title></line>` : '';
  const body = `<g class="axis">${xt}<line x1="${left}" y1="${M.t + ph}" x2="${left + pw}" y2="${M.t + ph}"/>
<text x="${left + pw / 2}" y="${h - 6}" text-anchor="middle" class="axis-label">variance (unit²)</text></g>${bars}${th}`;
  const legend = `<div class="legend"><span class="key key-ok"></span> kept <span class="key key-flag"></span> flagged${th ? ' <span class="key key-th"></span> threshold' : ''}</div>`;
  return `<figure class="plot" id="plot-variance"><figcaption>${esc(title)}</figcaption>
<svg viewBox="0 0 ${W} ${h}" role="img" aria-label="${esc(title)}">${body}</svg>${legend}</figure>`;
}

/** Stage 2: correlation matrix of the estimates, blue (-1) to white (0) to red (+1). */
export function correlationPlot(matrix, names) {
  const title = 'Correlation of the estimates';
  const n = Array.isArray(matrix) ? matrix.length : 0;
  if (n === 0 || !matrix.every((r) => Array.isArray(r) && r.length === n)) return empty('plot-correlation', title, 'no correlation matrix in this result');
  const left = 64;
  const top = 8;
  const size = Math.min(W - left - 14, H * 1.6);
  const cell = size / n;
  const colour = (v) => {
    if (!isNum(v)) return '#eee';
    const t = Math.min(1, Math.abs(v));
    const [r, g, b] = v >= 0 ? [198, 40, 40] : [31, 111, 235];
    const mix = (c) => Math.round(255 + (c - 255) * t);
    return `rgb(${mix(r)},${mix(g)},${mix(b)})`;
  };
  const label = (i) => esc(String((names && names[i]) || i + 1));
  let body = '';
  for (let i = 0; i < n; i++) {
    body += `<text x="${left - 4}" y="${(top + (i + 0.5) * cell + 3.5).toFixed(1)}" text-anchor="end" class="bar-label">${label(i)}</text>`;
    for (let j = 0; j < n; j++) {
      const v = matrix[i][j];
      body += `<rect x="${(left + j * cell).toFixed(1)}" y="${(top + i * cell).toFixed(1)}" width="${cell.toFixed(1)}" height="${cell.toFixed(1)}" fill="${colour(v)}" stroke="#fff" stroke-width="0.5"><title>${label(i)} · ${label(j)}: ${isNum(v) ? v.toFixed(3) : '—'}</title></rect>`;
    }
  }
  const h = top + size + 8;
  const legend = '<div class="legend"><span class="key key-neg"></span> −1 <span class="key key-zero"></span> 0 <span class="key key-pos"></span> +1 · hover a cell for its value</div>';
  return `<figure class="plot" id="plot-correlation"><figcaption>${esc(title)}</figcaption>
<svg viewBox="0 0 ${W} ${h}" role="img" aria-label="${esc(title)}">${body}</svg>${legend}</figure>`;
}

/** Pose planning: predicted RMS validation error against the number of poses, planned
 * (greedy designs) and random poses in the same limits, log scale on the error. */
export function errorCurvePlot(curve) {
  const title = 'Predicted validation error against the number of poses';
  const rows = (Array.isArray(curve) ? curve : []).filter((c) => c && isNum(c.points) && isNum(c.planned_mm) && c.planned_mm > 0);
  if (rows.length < 2) return empty('plot-plan', title, 'no curve in this plan');
  const ys = rows.flatMap((c) => [c.planned_mm, c.random_mm]).filter((v) => isNum(v) && v > 0).map((v) => v * 1000);
  const { a, b, ticks } = logTicks(Math.min(...ys), Math.max(...ys));
  const x0 = rows[0].points;
  const x1 = rows[rows.length - 1].points;
  const xOf = (n) => M.l + (x1 === x0 ? PW / 2 : ((n - x0) / (x1 - x0)) * PW);
  const yOf = (um) => M.t + PH - ((Math.log10(um) - a) / (b - a)) * PH;
  const yt = ticks.map((e) => `<line class="grid" x1="${M.l}" y1="${yOf(10 ** e)}" x2="${M.l + PW}" y2="${yOf(10 ** e)}"/><text x="${M.l - 6}" y="${yOf(10 ** e) + 4}" text-anchor="end">${powLabel(e)}</text>`).join('');
  const xt = niceTicks(x0, x1, 6).ticks.filter((t) => t >= x0 && t <= x1)
    .map((t) => `<line x1="${xOf(t)}" y1="${M.t + PH}" x2="${xOf(t)}" y2="${M.t + PH + 4}"/><text x="${xOf(t).toFixed(1)}" y="${M.t + PH + 16}" text-anchor="middle">${t}</text>`).join('');
  const line = (key, cls) => {
    const pts = rows.filter((c) => isNum(c[key]) && c[key] > 0);
    const poly = pts.map((c) => `${xOf(c.points).toFixed(1)},${yOf(c[key] * 1000).toFixed(1)}`).join(' ');
    const dots = pts.map((c) => `<circle class="${cls}" cx="${xOf(c.points).toFixed(1)}" cy="${yOf(c[key] * 1000).toFixed(1)}" r="2.8"><title>${c.points} poses: ${sig(c[key] * 1000, 3)} µm</title></circle>`).join('');
    return `<polyline class="line-${cls}" points="${poly}"/>${dots}`;
  };
  const legend = '<div class="legend"><span class="key key-a"></span> planned <span class="key key-b"></span> random poses</div>';
  return frame('plot-plan', title, `${axes(yt, xt, 'poses', 'RMS error (µm)')}${line('random_mm', 'dot-before')}${line('planned_mm', 'dot-after')}`, legend);
}

// Small per-joint scatters: the remaining error of each point against one joint's angle.
const SW = 260;
const SH = 180;
const SM = { l: 46, r: 16, t: 8, b: 34 };
const short = (v) => String(Number(v.toPrecision(3)));

function jointScatter(k, q, err, r2) {
  const title = `Error against q${k + 1}${isNum(r2) ? ` (R² ${r2.toFixed(2)})` : ''}`;
  const pts = q.map((row, i) => [Array.isArray(row) ? row[k] : NaN, err[i]]).filter(([x, y]) => isNum(x) && isNum(y));
  if (!pts.length) return `<figure class="plot joint-plot" id="plot-joint-${k + 1}" data-points="0"><figcaption>${esc(title)}</figcaption><p class="muted small">no readings of q${k + 1}</p></figure>`;
  const pw = SW - SM.l - SM.r;
  const ph = SH - SM.t - SM.b;
  const xs = niceTicks(Math.min(...pts.map((p) => p[0])), Math.max(...pts.map((p) => p[0])), 4);
  const ys = niceTicks(Math.min(0, ...pts.map((p) => p[1])), Math.max(...pts.map((p) => p[1])), 4);
  const xOf = (v) => SM.l + ((v - xs.lo) / ((xs.hi - xs.lo) || 1)) * pw;
  const yOf = (v) => SM.t + ph - ((v - ys.lo) / ((ys.hi - ys.lo) || 1)) * ph;
  const yt = ys.ticks.map((t) => `<line class="grid" x1="${SM.l}" y1="${yOf(t).toFixed(1)}" x2="${SM.l + pw}" y2="${yOf(t).toFixed(1)}"/><text x="${SM.l - 4}" y="${(yOf(t) + 4).toFixed(1)}" text-anchor="end">${short(t)}</text>`).join('');
  const xt = xs.ticks.map((t) => `<line x1="${xOf(t).toFixed(1)}" y1="${SM.t + ph}" x2="${xOf(t).toFixed(1)}" y2="${SM.t + ph + 3}"/><text x="${xOf(t).toFixed(1)}" y="${SM.t + ph + 14}" text-anchor="middle">${short(t)}</text>`).join('');
  const dots = pts.map(([x, y]) => `<circle class="dot-after" cx="${xOf(x).toFixed(1)}" cy="${yOf(y).toFixed(1)}" r="2"/>`).join('');
  const body = `<g class="axis">${yt}${xt}<line x1="${SM.l}" y1="${SM.t}" x2="${SM.l}" y2="${SM.t + ph}"/><line x1="${SM.l}" y1="${SM.t + ph}" x2="${SM.l + pw}" y2="${SM.t + ph}"/>
<text x="${SM.l + pw / 2}" y="${SH - 4}" text-anchor="middle" class="axis-label">q${k + 1} (deg)</text></g><g>${dots}</g>`;
  return `<figure class="plot joint-plot" id="plot-joint-${k + 1}" data-points="${pts.length}"><figcaption>${esc(title)}</figcaption>
<svg viewBox="0 0 ${SW} ${SH}" role="img" aria-label="${esc(title)}, ${pts.length} points, error in mm" preserveAspectRatio="xMidYMid meet">${body}</svg></figure>`;
}

/**
 * One small plot per joint of the remaining error (mm) against the joint's angle, from
 * `GET /api/jobs/{id}/joint-residuals` (the report draws the same).
 */
export function jointPlots(doc) {
  const err = doc && Array.isArray(doc.residuals_mm) ? doc.residuals_mm : [];
  const q = doc && Array.isArray(doc.q_deg) ? doc.q_deg : [];
  const joints = doc && Number.isInteger(doc.joints) ? doc.joints : 0;
  if (!err.length || q.length !== err.length || joints < 1) return '<p class="muted" id="joint-plots-empty">No per-point errors to plot against the joints.</p>';
  const r2 = Array.isArray(doc.r2) ? doc.r2 : [];
  const on = doc.points_from === 'held_out' ? `the ${err.length} held-out points` : `the ${err.length} calibration points (no held-out data)`;
  const plots = Array.from({ length: joints }, (_, k) => jointScatter(k, q, err, r2[k])).join('');
  return `<h3 class="joint-plots-title">Remaining error against each joint, on ${esc(on)}</h3><div class="joint-plots">${plots}</div>`;
}
