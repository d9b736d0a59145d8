// The API reference page: renders /api/openapi.json (operations, parameters, request bodies,
// responses with their links, and the schemas) with no library, so it works offline and
// under the page's CSP (script-src 'self'; style-src 'self').

const $ = (id) => document.getElementById(id);
const esc = (s) => String(s ?? '').replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
const refName = (ref) => ref.replace('#/components/schemas/', '');
const anchor = (kind, s) => `${kind}-${String(s).replace(/[^A-Za-z0-9_-]/g, '_')}`;

/** One line's worth of a schema: its type, with links to named schemas. */
function typeOf(s) {
  if (!s || typeof s !== 'object') return 'any';
  if (s.$ref) return `<a href="#${anchor('schema', refName(s.$ref))}">${esc(refName(s.$ref))}</a>`;
  for (const k of ['oneOf', 'anyOf', 'allOf']) {
    if (Array.isArray(s[k])) {
      const parts = s[k].filter((x) => x.type !== 'null').map(typeOf);
      const nullable = s[k].some((x) => x.type === 'null') ? ' | null' : '';
      return parts.join(k === 'allOf' ? ' & ' : ' | ') + nullable;
    }
  }
  const types = [].concat(s.type || (s.properties ? 'object' : 'any'));
  return types.map((t) => {
    if (t === 'array') return `[${typeOf(s.items)}]`;
    if (t === 'object' && s.additionalProperties && typeof s.additionalProperties === 'object') return `{string: ${typeOf(s.additionalProperties)}}`;
    return esc(s.format ? `${t} (${s.format})` : t);
  }).join(' | ');
}

/** The constraints a schema states: enum, range, lengths, default. */
function limits(s) {
  if (!s || typeof s !== 'object') return '';
  const out = [];
  if (Array.isArray(s.enum)) out.push(`one of ${s.enum.filter((v) => v !== null).map((v) => `<code>${esc(v)}</code>`).join(', ')}`);
  if (s.minimum !== undefined) out.push(`≥ ${esc(s.minimum)}`);
  if (s.exclusiveMinimum !== undefined) out.push(`> ${esc(s.exclusiveMinimum)}`);
  if (s.maximum !== undefined) out.push(`≤ ${esc(s.maximum)}`);
  if (s.minLength !== undefined) out.push(`at least ${esc(s.minLength)} characters`);
  if (s.maxLength !== undefined) out.push(`at most ${esc(s.maxLength)} characters`);
  if (s.minItems !== undefined) out.push(`at least ${esc(s.minItems)} items`);
  if (s.maxItems !== undefined) out.push(`at most ${esc(s.maxItems)} items`);
  if (s.default !== undefined) out.push(`default <code>${esc(JSON.stringify(s.default))}</code>`);
  if (s.items) { const inner = limits(s.items); if (inner) out.push(`items: ${inner}`); }
  return out.join('; ');
}

/** A schema as a table of its properties, or one line when it has none. */
function schemaBlock(s) {
  if (s && s.type === 'object' || (s && s.properties)) {
    const req = new Set(s.required || []);
    const rows = Object.entries(s.properties || {}).map(([name, p]) => `<tr><td><code>${esc(name)}</code>${req.has(name) ? ' <span class="req" title="required">*</span>' : ''}</td><td>${typeOf(p)}</td><td>${esc(p.description || '')}${limits(p) ? `<div class="muted small">${limits(p)}</div>` : ''}</td></tr>`);
    const closed = s.additionalProperties === false ? '<p class="muted small">No other fields are accepted.</p>' : '';
    return `<table><thead><tr><th>field</th><th>type</th><th>meaning</th></tr></thead><tbody>${rows.join('') || '<tr><td colspan="3" class="muted">any object</td></tr>'}</tbody></table>${closed}`;
  }
  const l = limits(s);
  return `<p>${typeOf(s)}${l ? ` <span class="muted small">(${l})</span>` : ''}${s && s.description ? ` — ${esc(s.description)}` : ''}</p>`;
}

function content(c) {
  return Object.entries(c || {}).map(([type, m]) => `<div><span class="muted small">${esc(type)}</span>${m.schema ? schemaBlock(m.schema) : ''}</div>`).join('');
}

function parameters(ps) {
  if (!ps || !ps.length) return '';
  const rows = ps.map((p) => `<tr><td><code>${esc(p.name)}</code>${p.required ? ' <span class="req" title="required">*</span>' : ''}</td><td>${esc(p.in)}</td><td>${typeOf(p.schema)}</td><td>${esc(p.description || '')}${limits(p.schema) ? `<div class="muted small">${limits(p.schema)}</div>` : ''}</td></tr>`);
  return `<h4>Parameters</h4><table><thead><tr><th>name</th><th>in</th><th>type</th><th>meaning</th></tr></thead><tbody>${rows.join('')}</tbody></table>`;
}

function responses(rs) {
  const rows = Object.entries(rs || {}).map(([status, r]) => {
    const headers = Object.entries(r.headers || {}).map(([h, v]) => `<div class="small">header <code>${esc(h)}</code>: ${esc(v.description || '')}</div>`).join('');
    const links = Object.entries(r.links || {}).map(([name, l]) => `<li><a href="#${anchor('op', l.operationId)}">${esc(name)}</a>: ${esc(l.description || '')} <span class="muted small">${esc(JSON.stringify(l.parameters || l.requestBody || {}))}</span></li>`).join('');
    return `<tr><td><strong>${esc(status)}</strong></td><td>${esc(r.description || '')}${headers}${content(r.content)}${links ? `<div class="small">links:</div><ul class="links small">${links}</ul>` : ''}</td></tr>`;
  });
  return `<h4>Responses</h4><table><tbody>${rows.join('')}</tbody></table>`;
}

function operation(method, path, op) {
  const body = op.requestBody ? `<h4>Request body${op.requestBody.required ? ' <span class="req">(required)</span>' : ''}</h4>${esc(op.requestBody.description || '')}${content(op.requestBody.content)}` : '';
  const open = Array.isArray(op.security) && op.security.some((s) => Object.keys(s).length === 0);
  return `<section class="card op" id="${anchor('op', op.operationId)}" data-operation="${esc(op.operationId)}">
    <h3><span class="verb ${esc(method)}">${esc(method)}</span><code>${esc(path)}</code><span class="muted small">${esc(op.operationId)}${open ? ' · no token needed' : ''}</span></h3>
    ${op.summary ? `<p>${esc(op.summary)}</p>` : ''}${op.description && op.description !== op.summary ? `<p class="muted">${esc(op.description)}</p>` : ''}
    ${parameters(op.parameters)}${body}${responses(op.responses)}
  </section>`;
}

function render(doc) {
  const byTag = new Map();
  for (const [path, item] of Object.entries(doc.paths || {})) {
    for (const [method, op] of Object.entries(item)) {
      const tag = (op.tags && op.tags[0]) || 'other';
      if (!byTag.has(tag)) byTag.set(tag, []);
      byTag.get(tag).push({ method, path, op });
    }
  }
  const toc = [];
  const body = [`<section class="card"><h2>${esc(doc.info.title)} ${esc(doc.info.version || '')}</h2><p>${esc(doc.info.description || '')}</p><p class="muted small">OpenAPI ${esc(doc.openapi)}. Send <code>Authorization: Bearer &lt;token&gt;</code> when the server has accounts. Lengths in mm, angles in degrees.</p></section>`];
  for (const [tag, ops] of byTag) {
    toc.push(`<h2>${esc(tag)}</h2><ul>${ops.map(({ method, path, op }) => `<li><a href="#${anchor('op', op.operationId)}"><span class="verb ${esc(method)}">${esc(method)}</span> ${esc(path)}</a></li>`).join('')}</ul>`);
    body.push(...ops.map(({ method, path, op }) => operation(method, path, op)));
  }
  const schemas = Object.entries((doc.components && doc.components.schemas) || {});
  toc.push(`<h2>schemas</h2><ul>${schemas.map(([name]) => `<li><a href="#${anchor('schema', name)}">${esc(name)}</a></li>`).join('')}</ul>`);
  body.push(...schemas.map(([name, s]) => `<section class="card op" id="${anchor('schema', name)}" data-schema="${esc(name)}"><h3>${esc(name)}</h3>${s.description ? `<p>${esc(s.description)}</p>` : ''}${schemaBlock(s)}</section>`));
  $('doc-toc').innerHTML = toc.join('');
  $('doc-body').innerHTML = body.join('');
  document.body.dataset.ready = 'true';
  if (location.hash) document.getElementById(location.hash.slice(1))?.scrollIntoView();
}

fetch('/api/openapi.json')
  .then((r) => { if (!r.ok) throw new Error(`${r.status} ${r.statusText}`); return r.json(); })
  .then(render)
  .catch((e) => { $('doc-status').textContent = `Cannot load /api/openapi.json: ${e.message}`; });
