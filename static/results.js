// The results panel: Stage 2 in the manner of Table 4.1, Stage 1 in the manner of Table 3.6,
// plots, and client-side JSON/CSV downloads. Every field may be missing: it shows as "—".

import { DASH, esc, fixed, sig, text, ms, isNum, paramHtml, unitOf, unitLabel } from './format.js';
import { correlationPlot, costPlot, residualPlot, variancePlot } from './plots.js';

export function isAssess(job) {
  const r = job && job.result;
  if (r && typeof r.stage === 'string') return r.stage.toLowerCase() === 'assess';
  if (job && job.request && job.request.stage) return job.request.stage === 'assess';
  return !!(r && Array.isArray(r.parameters) && r.parameters.some((p) => p && 'variance' in p));
}

function chip(label, value, cls = '') {
  return `<span class="chip ${cls}"><span class="chip-k">${esc(label)}</span> ${value}</span>`;
}

function paramCell(p) {
  const name = p && p.name ? String(p.name) : '';
  return `<th scope="row" class="pname">${name ? paramHtml(name) : DASH} <span class="muted small">in ${esc(unitLabel(unitOf(name, p && p.unit)))}</span></th>`;
}

function stage2Table(params) {
  const rows = params.map((p) => {
    const at = p.at_bound === true;
    return `<tr data-param="${esc(p.name ?? '')}"${at ? ' class="at-bound"' : ''}>${paramCell(p)}
<td data-col="nominal">${fixed(p.nominal)}</td><td data-col="estimate">${fixed(p.estimate)}</td>
<td data-col="delta">${fixed(p.delta)}</td><td data-col="std_error">${sig(p.std_error)}</td>
<td data-col="at_bound">${at ? '<span class="bound-mark" title="the estimate ended on a bound of Ω: widen the bounds or freeze this parameter">● at bound</span>' : p.at_bound === false ? '' : DASH}</td></tr>`;
  }).join('');
  return `<div class="table-wrap"><table id="result-table" class="result-table">
<thead><tr><th>Selected parameter</th><th>Nominal</th><th>Estimate</th><th>Delta</th><th>Std error</th><th>Bound</th></tr></thead>
<tbody>${rows || `<tr><td colspan="6">${DASH}</td></tr>`}</tbody></table></div>`;
}

function residualStats(r) {
  const red = (b, a) => (isNum(b) && isNum(a) && b > 0 ? `${fixed(100 * (a / b - 1), 1)} %` : DASH);
  return `<table id="residual-stats" class="stats-table">
<thead><tr><th>Residual</th><th>Before</th><th>After</th><th>Change</th></tr></thead>
<tbody><tr data-stat="rms"><th scope="row">RMS, mm</th><td data-col="before">${sig(r.rms_before_mm, 4)}</td><td data-col="after">${sig(r.rms_after_mm, 4)}</td><td>${red(r.rms_before_mm, r.rms_after_mm)}</td></tr>
<tr data-stat="max"><th scope="row">Max, mm</th><td data-col="before">${sig(r.max_before_mm, 4)}</td><td data-col="after">${sig(r.max_after_mm, 4)}</td><td>${red(r.max_before_mm, r.max_after_mm)}</td></tr></tbody></table>`;
}

function scalarList(obj) {
  if (!obj || typeof obj !== 'object') return '';
  const rows = Object.entries(obj).filter(([, v]) => v === null || typeof v !== 'object')
    .map(([k, v]) => `<tr><th scope="row">${esc(k)}</th><td>${isNum(v) ? (Number.isInteger(v) ? String(v) : sig(v, 4)) : esc(text(v))}</td></tr>`).join('');
  return rows ? `<table class="stats-table kv">${rows}</table>` : '';
}

function validationPlot(v) {
  return residualPlot(v.nominal.errors, v.calibrated && v.calibrated.errors, v.nominal.rms, v.calibrated && v.calibrated.rms)
    .replace('id="plot-residuals"', 'id="plot-validation"')
    .replace(/Residual of each point, before and after \(log scale\)/g, 'Validation error of each held-out point (log scale)')
    .replace('</span> before <', '</span> nominal <').replace('</span> after <', '</span> calibrated <');
}

function modelLabel(m, tool) {
  const l = { auto: 'Auto', dh: 'DH', 'dh-': 'DH(-)', 'dh--': 'DH(-)(-)' }[m] || m;
  return `${l}${tool ? ' + tool' : ''}`;
}

/** The held-out set after the alignment fit, as Table 4.1's "Performance Analysis" rows. */
function validationTable(v) {
  if (!v || typeof v !== 'object') return '';
  const nom = v.nominal || {};
  const cal = v.calibrated || {};
  const imp = v.improvement || {};
  const axis = (o, i) => (Array.isArray(o.axis_rms) ? o.axis_rms[i] : undefined);
  const st = (o, k) => (o.stats && typeof o.stats === 'object' ? o.stats[k] : undefined);
  const rows = [
    ...['X', 'Y', 'Z'].map((a, i) => [`Δ${a} (RMS)`, axis(nom, i), axis(cal, i), axis(imp, i)]),
    ['RMS', nom.rms ?? st(nom, 'rms'), cal.rms ?? st(cal, 'rms'), imp.rms],
    ['Mean', st(nom, 'mean'), st(cal, 'mean'), imp.mean],
    ['Max', st(nom, 'max'), st(cal, 'max'), imp.max],
    ['Std dev', st(nom, 'std_dev'), st(cal, 'std_dev'), imp.std_dev],
  ].filter(([, a, b]) => isNum(a) || isNum(b));
  const body = rows.map(([k, a, b, c]) => `<tr><th scope="row">${k}, mm</th><td>${fixed(a, 4)}</td><td>${fixed(b, 4)}</td><td>${isNum(c) ? `${fixed(c, 1)} %` : DASH}</td></tr>`).join('');
  const n = v.points ?? st(cal, 'count');
  const iso = v.iso9283 && typeof v.iso9283 === 'object' ? `<p class="small">ISO 9283${v.iso9283_poses_from ? ` (poses from ${esc(text(v.iso9283_poses_from))})` : ''}:</p>${scalarList(v.iso9283)}` : '';
  return `<h3>Validation: ${esc(text(n))} held-out points, after alignment</h3>
<table id="validation-table" class="stats-table"><thead><tr><th>Statistic</th><th>Nominal</th><th>Calibrated</th><th>Better by</th></tr></thead>
<tbody>${body || `<tr><td colspan="4">${DASH}</td></tr>`}</tbody></table>${iso}${orientationTable(v.orientation)}${perTestTable(v.per_test)}`;
}

/** 6D data: the held-out orientation error (degrees) and ISO 9283's AP_a, AP_b, AP_c. */
function orientationTable(o) {
  if (!o || typeof o !== 'object') return '';
  const n = o.nominal || {};
  const c = o.calibrated || {};
  const ap = (x, i) => (x && Array.isArray(x.ap_abc_max_deg) ? x.ap_abc_max_deg[i] : undefined);
  const rows = [['RMS', n.rms_deg, c.rms_deg], ['Max', n.max_deg, c.max_deg],
    ...['a', 'b', 'c'].map((k, i) => [`ISO 9283 max |AP_${k}|`, ap(o.iso9283_nominal, i), ap(o.iso9283_calibrated, i)])]
    .filter(([, a, b]) => isNum(a) || isNum(b));
  const body = rows.map(([k, a, b]) => `<tr><th scope="row">${k}, deg</th><td>${fixed(a, 4)}</td><td>${fixed(b, 4)}</td></tr>`).join('');
  return `<h3>Orientation: ${esc(text(o.rows))} held-out rows</h3>
<table id="orientation-table" class="stats-table"><thead><tr><th>Statistic</th><th>Nominal</th><th>Calibrated</th></tr></thead><tbody>${body}</tbody></table>`;
}

/** One block of rows per validation test (Table 4.3's Step, Cube, Roll), in one common frame. */
function perTestTable(tests) {
  if (!Array.isArray(tests) || !tests.length) return '';
  const stats = [['mean', 'Mean error'], ['min', 'Minimum error'], ['max', 'Maximum error'], ['spread', 'Spread'], ['std_dev', 'Standard deviation']];
  const blocks = tests.filter((t) => t && typeof t === 'object').map((t) => {
    const nom = t.nominal || {};
    const cal = t.calibrated || {};
    const imp = t.improvement || {};
    const rows = stats.map(([k, label]) => `<tr data-stat="${k}"><th scope="row">${label}, mm</th><td>${fixed(nom[k], 3)}</td><td>${fixed(cal[k], 3)}</td><td>${isNum(imp[k]) ? `${fixed(imp[k], 1)} %` : DASH}</td></tr>`).join('');
    return `<tbody data-test="${esc(text(t.test))}"><tr class="test-head"><th scope="rowgroup" colspan="4">${esc(text(t.test))} <span class="muted">(${esc(text(t.points))} points)</span></th></tr>${rows}</tbody>`;
  }).join('');
  return `<h3>Validation per test</h3>
<table id="per-test-table" class="stats-table"><thead><tr><th>Statistic</th><th>Nominal</th><th>Calibrated</th><th>Better by</th></tr></thead>${blocks}</table>`;
}

/** What model auto tried: each candidate's cross-validated error, the choice and why. */
function autoTable(a) {
  if (!a || typeof a !== 'object') return '';
  const list = Array.isArray(a.candidates) ? a.candidates.filter(Boolean) : [];
  const rows = list.map((c) => {
    const chosen = c.name === a.chosen;
    const ps = Array.isArray(c.parameters) ? c.parameters.join(', ') : '';
    return `<tr data-candidate="${esc(c.name ?? '')}"${chosen ? ' class="chosen"' : ''}><th scope="row" title="${esc(ps)}">${esc(text(c.name))}${chosen ? ' <span class="chip ok">chosen</span>' : ''}</th>
<td>${esc(text(c.unknowns))}</td><td data-col="cv">${isNum(c.cv_rms_mm) ? fixed(c.cv_rms_mm, 4) : DASH}</td><td class="small muted">${esc(c.note ?? '')}</td></tr>`;
  }).join('');
  const widened = Array.isArray(a.widened_bounds) && a.widened_bounds.length
    ? `<p class="small" id="auto-widened">Widened bounds: ${a.widened_bounds.map((w) => `${esc(w.name)} ±${fixed(w.from)} → ±${fixed(w.to)} ${esc(w.unit ?? '')}`).join('; ')}.</p>` : '';
  const below = a.below_points_rule && typeof a.below_points_rule === 'object'
    ? `<p class="small warn" id="auto-below-rule">${esc(text(a.below_points_rule.poses))} poses for ${esc(text(a.below_points_rule.unknowns))} unknowns: ${esc(text(a.below_points_rule.short_by))} short of the twice-the-unknowns rule, accepted by cross-validation.</p>` : '';
  return `<section class="auto-choice" id="auto-choice"><h3>Model auto</h3><p class="small" id="auto-reason">${esc(text(a.reason))}</p>${widened}${below}
<div class="table-wrap"><table class="stats-table" id="auto-table"><thead><tr><th>Candidate</th><th>Unknowns</th><th>CV RMS, mm</th><th>Note</th></tr></thead><tbody>${rows}</tbody></table></div></section>`;
}

/** The outlier screen's suspects (file lines), and the refit's before/after when dropped. */
function outlierTable(r) {
  const list = Array.isArray(r.outliers) ? r.outliers.filter(Boolean) : null;
  if (!list) return '';
  const scr = r.outlier_screen && typeof r.outlier_screen === 'object' ? r.outlier_screen : {};
  const dropped = Array.isArray(r.dropped_lines) && r.dropped_lines.length > 0;
  const rows = list.map((o) => `<tr data-line="${esc(text(o.line))}"><th scope="row">${esc(text(o.line))}</th><td data-col="residual">${fixed(o.residual_mm, 4)}</td><td class="small muted">${o.whole_pose ? 'every reading of its pose' : ''}${dropped ? ' dropped' : ''}</td></tr>`).join('');
  const first = scr.first_fit && typeof scr.first_fit === 'object' ? scr.first_fit : null;
  const vr = r.validation && r.validation.calibrated ? r.validation.calibrated.rms : undefined;
  const refit = first ? `<p class="small" id="outlier-refit">Dropped ${list.length} rows: residual RMS ${sig(first.rms_after_mm, 4)} mm on ${esc(text(first.points))} points → ${sig(r.rms_after_mm, 4)} mm on ${esc(text(r.points))}${isNum(first.validation_rms_mm) && isNum(vr) ? `; validation RMS ${sig(first.validation_rms_mm, 4)} → ${sig(vr, 4)} mm` : ''}. Largest change of an estimate: ${sig(Math.max(0, ...(Array.isArray(first.changes) ? first.changes : []).map((c) => Math.abs(c.change_in_std_errors)).filter(isNum)), 3)} standard errors.</p>` : '';
  const head = `<h3>Outliers</h3><p class="small" id="outlier-rule" title="${esc(text(scr.rule))}">${list.length ? `${list.length} suspected` : 'No suspected rows'}: residual beyond ${sig(scr.threshold_mm, 4)} mm (median ${sig(scr.median_mm, 4)} + ${esc(text(scr.k))} × robust σ ${sig(scr.scale_mm, 4)} mm).${list.length && !dropped ? ' Refit without them with “drop outliers”.' : ''}</p>`;
  return `<section id="outliers">${head}${list.length ? `<table class="stats-table" id="outlier-table"><thead><tr><th>Line</th><th>Residual, mm</th><th>Extent</th></tr></thead><tbody>${rows}</tbody></table>` : ''}${refit}</section>`;
}

/** The first fit's screen residuals (all rows), when the main result is the refit. */
function screenPlot(r) {
  const scr = r.outlier_screen || {};
  if (!(Array.isArray(r.dropped_lines) && r.dropped_lines.length && Array.isArray(scr.residuals_mm))) return '';
  const rows = (r.outliers || []).map((o) => o && o.row);
  return residualPlot([], scr.residuals_mm, null, null, rows, scr.threshold_mm)
    .replace('id="plot-residuals"', 'id="plot-outliers"')
    .replace(/Residual of each point, before and after \(log scale\)/g, 'Outlier screen: each row of the first fit (log scale)');
}

function stage2(job) {
  const r = job.result || {};
  const params = Array.isArray(r.parameters) ? r.parameters.filter(Boolean) : [];
  const conv = r.converged === true ? chip('converged', 'yes', 'ok') : r.converged === false ? chip('converged', 'no', 'warn') : chip('converged', DASH);
  const nb = params.filter((p) => p.at_bound === true).length;
  const enc = r.encoder && typeof r.encoder === 'object'
    ? `<p class="encoder" id="encoder">Encoder location: x ${fixed(r.encoder.x)}, y ${fixed(r.encoder.y)}, z ${fixed(r.encoder.z)} mm</p>` : '';
  const val = r.validation ? validationTable(r.validation) : '';
  return `<div class="chips">${chip('stage', '2 · identify')}${chip('method', esc(String(text(r.method)).toUpperCase() + 'CAL'))}${chip('robot', esc(text(r.robot)))}
${r.model ? chip('model', esc(modelLabel(r.model, r.calibrate_tool))) : ''}${r.objective ? chip('objective', esc(text(r.objective))) : ''}${chip('solver', esc(text(r.solver).toUpperCase()))}${chip('points', esc(text(r.points)))}${isNum(r.sigma_mm) ? chip('σ', `${sig(r.sigma_mm)} mm`) : ''}${conv}${chip('termination', esc(text(r.termination)))}${chip('iterations', esc(text(r.iterations)))}
${chip('evaluations', esc(text(r.evaluations)))}${chip('time', ms(r.elapsed_ms))}${nb ? chip('at bound', String(nb), 'warn') : ''}</div>
<div class="result-grid"><div class="main-col">${stage2Table(params)}${enc}${autoTable(r.auto)}</div><div class="side-col">${residualStats(r)}${outlierTable(r)}${val}</div></div>
<div class="plots">${costPlot(r.cost_history)}${residualPlot(r.point_residuals_before_mm, r.point_residuals_after_mm, r.rms_before_mm, r.rms_after_mm, r.dropped_lines && r.dropped_lines.length ? [] : (r.outliers || []).map((o) => o && o.row))}${screenPlot(r)}${r.validation && r.validation.nominal && Array.isArray(r.validation.nominal.errors) ? validationPlot(r.validation) : ''}${correlationPlot(r.correlation, params.map((p) => p.name).concat(r.method === '1d' ? ['encoder_x', 'encoder_y', 'encoder_z'] : r.objective === 'positions' ? ['frame_x', 'frame_y', 'frame_z', 'frame_rx', 'frame_ry', 'frame_rz'] : []))}</div>
${job.status === 'succeeded' ? `<section class="joint-plots-slot" id="joint-plots" aria-label="Remaining error against each joint" data-job-id="${esc(job.id)}"><p class="muted small">Loading the error against each joint…</p></section>` : ''}`;
}

function stage1Table(params) {
  const rows = params.map((p) => `<tr data-param="${esc(p.name ?? '')}" class="${p.flagged ? 'flagged' : ''}">${paramCell(p)}
<td data-col="nominal">${fixed(p.nominal)}</td><td data-col="mean">${fixed(p.mean)}</td>
<td data-col="variance" title="${esc(sig(p.variance, 4))}">${p.flagged ? `<strong>${fixed(p.variance)}</strong>` : fixed(p.variance)}</td>
<td data-col="min">${fixed(p.min)}</td><td data-col="max">${fixed(p.max)}</td>
<td data-col="flagged">${p.flagged ? '<span class="flag-mark">flagged</span>' : p.flagged === false ? '' : DASH}</td></tr>`).join('');
  return `<div class="table-wrap"><table id="assess-table" class="result-table">
<thead><tr><th>Selected parameter</th><th>Nominal</th><th>Mean</th><th>Variance</th><th>Min</th><th>Max</th><th>Flag</th></tr></thead>
<tbody>${rows || `<tr><td colspan="7">${DASH}</td></tr>`}</tbody></table></div>`;
}

function names(list) {
  return Array.isArray(list) && list.length ? list.map((n) => `<code>${esc(n)}</code>`).join(' ') : DASH;
}

function condition(idf) {
  if (isNum(idf.condition_number)) return sig(idf.condition_number);
  const sv = Array.isArray(idf.singular_values) ? idf.singular_values : [];
  return sv.some((v) => v === 0) || (isNum(idf.rank) && sv.length > idf.rank) ? '∞ (rank-deficient)' : DASH;
}

function agreement(a) {
  if (!a || typeof a !== 'object') return '';
  const verdict = a.agrees === true ? 'The SA-TR variances and the Jacobian analysis agree.'
    : a.agrees === false ? 'The SA-TR variances and the Jacobian analysis disagree.' : '';
  const extra = [['Flagged yet independent in the Jacobian', a.flagged_not_in_jacobian], ['In a dependency yet not flagged', a.in_dependency_not_flagged]]
    .filter(([, l]) => Array.isArray(l) && l.length).map(([k, l]) => `${esc(k)}: ${names(l)}`).join('; ');
  return `<p class="small agreement${a.agrees === false ? ' warn' : ''}" id="agreement">${esc(verdict)}${extra ? ` ${extra}.` : ''}${a.note ? ` <span class="muted">(${esc(a.note)})</span>` : ''}</p>`;
}

function identifiability(idf, agree) {
  if (!idf || typeof idf !== 'object') return `<h3>Identifiability</h3><p>${DASH}</p>`;
  const groups = Array.isArray(idf.dependent_groups) && idf.dependent_groups.length
    ? `<ul class="groups">${idf.dependent_groups.map((g) => `<li>${names(g)}</li>`).join('')}</ul>` : `<p>${DASH}</p>`;
  return `<h3>Identifiability (Jacobian SVD)</h3>
<table class="stats-table kv" id="identifiability"><tr><th scope="row">Rank</th><td>${esc(text(idf.rank))}</td></tr>
<tr><th scope="row">Condition number</th><td>${condition(idf)}</td></tr>
<tr><th scope="row">Unidentifiable</th><td data-list="unidentifiable">${names(idf.unidentifiable)}</td></tr>
<tr><th scope="row">Recommended</th><td data-list="recommended">${names(idf.recommended)}</td></tr></table>
<p class="small"><strong>Linearly dependent groups</strong> (keep one of each):</p><div id="dependent-groups">${groups}</div>${agreement(agree)}`;
}

function stage1(job) {
  const r = job.result || {};
  const params = Array.isArray(r.parameters) ? r.parameters.filter(Boolean) : [];
  const flagged = params.filter((p) => p.flagged === true);
  const sols = Array.isArray(r.solutions) ? r.solutions.filter(Boolean) : [];
  const costs = sols.map((s) => s.cost).filter(isNum);
  const its = sols.map((s) => s.iterations).filter(isNum);
  const mean = (a) => (a.length ? a.reduce((x, y) => x + y, 0) / a.length : NaN);
  const threshold = isNum(r.threshold) ? r.threshold : job.request && isNum(job.request.threshold) ? job.request.threshold : null;
  const rec = r.identifiability && Array.isArray(r.identifiability.recommended) && r.identifiability.recommended.length;
  return `<div class="chips">${chip('stage', '1 · assess')}${chip('method', esc(String(text(r.method)).toUpperCase() + 'CAL'))}${chip('robot', esc(text(r.robot)))}
${chip('starts', esc(text(r.starts)))}${chip('flagged', String(flagged.length), flagged.length ? 'warn' : 'ok')}${chip('best cost', sig(costs.length ? Math.min(...costs) : NaN))}
${chip('TR iterations / start', sig(isNum(r.mean_tr_iterations) ? r.mean_tr_iterations : mean(its), 3))}${r.starts_from ? chip('starts from', esc(r.starts_from)) : ''}${r.seed !== undefined ? chip('seed', esc(text(r.seed))) : ''}${threshold !== null ? chip('threshold', sig(threshold)) : ''}${chip('time', ms(r.elapsed_ms))}</div>
<div class="row wrap actions"><button type="button" id="freeze-flagged" class="primary" data-flagged="${esc(flagged.map((p) => p.name).join(','))}">Freeze flagged (${flagged.length})</button>
${rec ? '<button type="button" id="use-recommended">Use recommended selection</button>' : ''}
<span class="muted small">Flagged: ${names(flagged.map((p) => p.name))}</span></div>
${stage1Table(params)}
<div class="plots"><div class="panel">${identifiability(r.identifiability, r.agreement)}</div>${variancePlot(params, threshold)}</div>`;
}

function downloads(job) {
  const id = encodeURIComponent(String(job.id));
  const report = `<a class="button" id="report-link" href="/api/jobs/${id}/report" target="_blank" rel="noopener">Report (HTML)</a>`;
  const exports = isAssess(job)
    ? ''
    : `<span class="muted small">For the controller:</span>
<a class="button" id="export-dh" href="/api/jobs/${id}/export?format=csv" download>DH table CSV</a>
<a class="button" id="export-urdf" href="/api/jobs/${id}/export?format=urdf" download>URDF</a>
${job.result && job.result.calibrated_robot && job.result.calibrated_robot.pulses_per_rev ? `<a class="button" id="export-pulses" href="/api/jobs/${id}/export?format=pulses" download>Home pulses</a>` : ''}`;
  return `<div class="row wrap downloads"><button type="button" id="download-json">Download JSON</button><button type="button" id="download-csv">Download CSV</button>${report}${exports}</div>`;
}

/** HTML for a job's result (or its state while it has none). */
export function renderResult(job) {
  if (!job) return '<p class="muted">No job selected.</p>';
  if (job.status === 'failed') return `<div class="error" id="job-error">Job ${esc(job.id)} failed: ${esc(text(job.error))}</div>`;
  if (job.status === 'cancelled') return `<p class="muted" id="job-cancelled">Job ${esc(job.id)} was cancelled.</p>`;
  if (!job.result) return `<p class="muted">Job ${esc(job.id)} is ${esc(text(job.status))}: the result appears here when it finishes.</p>`;
  return warnings(job.result) + (isAssess(job) ? stage1(job) : stage2(job)) + downloads(job);
}

/** The result's warnings (e.g. joint readings outside the robot's limits): shown, not refused. */
function warnings(r) {
  const w = Array.isArray(r.warnings) ? r.warnings : [];
  return w.length ? `<div class="note" id="result-warnings">${w.map((x) => `<p>${esc(text(x))}</p>`).join('')}</div>` : '';
}

function csvCell(v) {
  if (v === undefined || v === null) return '';
  const s = String(v);
  return /[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
}

/** The parameter table as CSV (full precision). */
export function resultCsv(job) {
  const r = (job && job.result) || {};
  const params = Array.isArray(r.parameters) ? r.parameters.filter(Boolean) : [];
  const cols = isAssess(job)
    ? ['name', 'unit', 'nominal', 'mean', 'variance', 'min', 'max', 'flagged']
    : ['name', 'unit', 'nominal', 'estimate', 'delta', 'std_error', 'at_bound'];
  const lines = [cols.join(',')].concat(params.map((p) => cols.map((c) => csvCell(p[c])).join(',')));
  if (!isAssess(job)) {
    const b = r.point_residuals_before_mm || [];
    const a = r.point_residuals_after_mm || [];
    if (b.length || a.length) {
      lines.push('', 'point,residual_before_mm,residual_after_mm');
      for (let i = 0; i < Math.max(b.length, a.length); i++) lines.push([i + 1, csvCell(b[i]), csvCell(a[i])].join(','));
    }
  }
  return lines.join('\n') + '\n';
}
