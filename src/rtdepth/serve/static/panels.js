// The optional panels as a person reads them: labelled horizontal bars (percentages) and one sentence.
// Quality: a QualityReport dict {score, probs: {label: p}, primary, severity}; route: a RouteDecision dict
// {expert, index, scale, probs: [p per expert, in the router's order]}; either may be {error: message}.
const LABEL_NAMES = { clean: 'clean', noise: 'noise', motion_blur: 'motion blur', defocus: 'defocus',
  low_light: 'low light', haze: 'haze', rain: 'rain', jpeg: 'JPEG artefacts' };

export const labelName = (key) => LABEL_NAMES[key] || String(key).replace(/_/g, ' ');

/** A probability as a percentage with one decimal; below 0.1 % it reads "<0.1 %" (never 2.56e-32). */
export function percent(p) {
  const v = Number(p);
  if (!Number.isFinite(v)) return '–';
  return v < 0.001 ? '<0.1 %' : `${(100 * Math.min(1, v)).toFixed(1)} %`;
}

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

/** rows: [{key, label, p, chosen}] → a list of bars, the chosen one highlighted. */
function bars(rows) {
  const list = el('div', 'bars');
  for (const r of rows) {
    const row = el('div', r.chosen ? 'bar chosen' : 'bar');
    const v = Number(r.p); const width = Number.isFinite(v) ? Math.max(0, Math.min(1, v)) * 100 : 0;
    row.dataset.key = r.key; row.dataset.p = String(r.p);
    row.setAttribute('aria-label', `${r.label}: ${percent(r.p)}${r.chosen ? ' (chosen)' : ''}`);
    const track = el('div', 'bar-track'); const fill = el('div', 'bar-fill'); fill.style.width = `${width}%`;
    track.append(fill);
    row.append(el('span', 'bar-label', r.label), track, el('span', 'bar-value', percent(r.p)));
    list.append(row);
  }
  return list;
}

const sentence = (text, cls = 'sentence') => el('p', cls, text);
const score = (q) => (Number.isFinite(Number(q.score)) ? ` (score ${Number(q.score).toFixed(2)})` : '');

/** "Looks clean (score 0.93)" / "Probably haze, severity 3 of 5 (score 0.41)". */
export function qualitySentence(q) {
  if (q.primary === 'clean') return `Looks clean${score(q)}`;
  if (!q.primary) return `No verdict${score(q)}`;
  const sev = Number.isFinite(Number(q.severity)) ? `, severity ${q.severity} of 5` : '';
  return `Probably ${labelName(q.primary)}${sev}${score(q)}`;
}

export function renderQuality(host, q, restored) {
  host.replaceChildren();
  if (q.error) host.append(sentence(q.error, 'sentence err'));
  else {
    host.append(sentence(qualitySentence(q)));
    const probs = q.probs && typeof q.probs === 'object' ? Object.entries(q.probs) : [];
    if (probs.length) host.append(bars(probs.map(([k, p]) => ({ key: k, label: labelName(k), p, chosen: k === q.primary }))));
  }
  if (restored !== null && restored !== undefined) {
    host.append(restored === 'yes' ? sentence('Restored before the depth was predicted.', 'note')
      : sentence(`Not restored: ${restored}`, 'note err'));
  }
}

/** "Routed to speed_real_indoor at scale ×1.04". */
export function routeSentence(r) {
  const s = Number(r.scale);
  return `Routed to ${r.expert}` + (Number.isFinite(s) ? ` at scale ×${s.toFixed(2)}` : '');
}

/** names: the router's experts in order (the model description's `experts`), or null: then the chosen bar
 * carries the decision's name and the others their index. */
export function renderRoute(host, r, names) {
  host.replaceChildren();
  if (r.error) { host.append(sentence(r.error, 'sentence err')); return; }
  host.append(sentence(routeSentence(r)));
  const probs = Array.isArray(r.probs) ? r.probs : [];
  const label = (i) => (Array.isArray(names) && names[i] !== undefined ? String(names[i])
    : i === r.index ? String(r.expert) : `expert ${i}`);
  if (probs.length) host.append(bars(probs.map((p, i) => ({ key: String(i), label: label(i), p, chosen: i === r.index }))));
}
