// "Plan poses": which poses to measure before measuring (POST /api/plans). Shows the
// predicted errors, the error-against-N plot and a CSV of the poses (q1..qn, degrees).

import { api } from './api.js';
import { esc, sig } from './format.js';
import { robotRef } from './robot.js';
import { errorCurvePlot } from './plots.js';

const MAX_AUTO_POINTS = 150;

function value(el) {
  const v = el.value.trim();
  return v === '' || !Number.isFinite(Number(v)) ? undefined : Number(v);
}

export function planBody(state, $) {
  const body = {
    robot: robotRef(state),
    kind: $('plan-kind').value,
    model: $('plan-model').value,
    calibrate_tool: $('plan-tool').checked,
    curve: true,
  };
  // The server plans synchronously up to points x candidates = 400000: 150 x 2000.
  if ($('plan-auto').checked) {
    body.target_um = value($('plan-target'));
    body.max_points = MAX_AUTO_POINTS;
  }
  else body.points = value($('plan-points'));
  for (const [k, id] of [['noise_um', 'plan-noise'], ['candidates', 'plan-candidates'], ['seed', 'plan-seed']]) {
    const v = value($(id));
    if (v !== undefined) body[k] = v;
  }
  if (body.kind === '3d' && $('plan-objective').value) body.objective = $('plan-objective').value;
  return body;
}

function render(plan, csv, out) {
  const um = (mm) => sig(mm * 1000, 3);
  const rows = plan.params.map((p) => `<tr><td>${esc(p.name)}</td><td>${sig(p.planned, 3)}</td><td>${sig(p.random, 3)}</td><td>${esc(p.unit)}</td></tr>`).join('');
  const enc = plan.encoder ? `<p>Encoder at x ${sig(plan.encoder.x, 4)}, y ${sig(plan.encoder.y, 4)}, z ${sig(plan.encoder.z, 4)} mm (base frame)${plan.encoder.proposed ? ', proposed' : ''}.</p>` : '';
  const target = plan.target_mm ? `<p>Target ${um(plan.target_mm)} µm ${plan.target_reached ? 'reached' : '<strong>not reached</strong>'} with ${plan.points} poses.</p>` : '';
  const warn = plan.warnings.map((w) => `<p class="msg bad">${esc(w)}</p>`).join('');
  out.innerHTML = `<p class="plan-summary" id="plan-summary">${plan.points} poses: predicted error <strong>${um(plan.predicted_rms_mm)} µm</strong> RMS, random poses ${um(plan.random_rms_mm)} µm (noise ${um(plan.noise_mm)} µm).</p>
${target}${enc}${warn}
<p><a id="plan-download" download="poses.csv">Download poses.csv</a></p>
${errorCurvePlot(plan.curve)}
<table class="plan-params"><thead><tr><th>parameter</th><th>std error, planned</th><th>random</th><th></th></tr></thead><tbody>${rows}</tbody></table>
<p class="muted small">${esc(plan.criterion)}</p>`;
  const link = out.querySelector('#plan-download');
  link.href = URL.createObjectURL(new Blob([csv], { type: 'text/csv' }));
}

/** Shows a plan job's result (a PlanResponse) in the panel. */
export function showPlanResult(result) {
  const out = document.getElementById('plan-out');
  if (out && result && result.plan) render(result.plan, result.csv, out);
}

const POLL_MS = 500;

/** Polls plan job `id` until it ends: its PlanResponse, or an Error with the job's message. */
async function followPlanJob(id, say) {
  for (;;) {
    const job = await api.job(id);
    if (job.status === 'succeeded') return job.result;
    if (job.status === 'failed' || job.status === 'cancelled') {
      throw new Error(`job ${id} ${job.status}${job.error ? `: ${job.error}` : ''}`);
    }
    const pct = Math.round((Number(job.progress) || 0) * 100);
    say(`Large plan queued as job ${id}: ${job.status}${job.status === 'running' ? ` ${pct} %` : ''}…`);
    await new Promise((r) => setTimeout(r, POLL_MS));
  }
}

export function setupPlan({ state, $ }) {
  const out = $('plan-out');
  const msg = $('plan-msg');
  const say = (t, bad = false) => { msg.textContent = t; msg.classList.toggle('bad', bad); };
  const sync = () => {
    $('plan-points').disabled = $('plan-auto').checked;
    $('plan-target').disabled = !$('plan-auto').checked;
  };
  $('plan-auto').addEventListener('change', sync);
  sync();
  $('plan-run').addEventListener('click', async () => {
    if (!state.robot) return say('Choose a robot first (step 1).', true);
    say('Planning…');
    $('plan-run').disabled = true;
    try {
      const answer = await api.plan(planBody(state, $));
      // A plan too large to answer at once comes back queued as a job: follow it.
      const done = answer.plan ? answer : await followPlanJob(answer.id, say);
      render(done.plan, done.csv, out);
      say(answer.plan ? '' : `Planned by job ${answer.id}.`);
    } catch (e) {
      say(`Not planned: ${e.message}`, true);
    } finally {
      $('plan-run').disabled = false;
    }
  });
}
