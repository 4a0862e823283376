// Small DOM helpers shared by the views: an element builder, number and date formatting, the units
// of each response, and the one place an API error becomes a message on the page.

/** h('tag.class#id', {attrs, on: {event: fn}}, ...children) */
export function h(spec, attrs = {}, ...children) {
  const [, tag = 'div', rest = ''] = /^([a-z0-9]+)?(.*)$/i.exec(spec);
  const el = document.createElement(tag);
  for (const part of rest.match(/[.#][^.#]+/g) ?? []) {
    if (part[0] === '.') el.classList.add(part.slice(1));
    else el.id = part.slice(1);
  }
  for (const [k, v] of Object.entries(attrs ?? {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') {
      el.classList.add(...String(v).split(/\s+/).filter(Boolean));
    } else if (k === 'on') {
      for (const [ev, fn] of Object.entries(v)) el.addEventListener(ev, fn);
    } else if (k === 'dataset') {
      Object.assign(el.dataset, v);
    } else if (k in el && typeof v !== 'string') {
      el[k] = v;
    } else {
      el.setAttribute(k, v === true ? '' : v);
    }
  }
  append(el, children);
  return el;
}

function append(el, children) {
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
}

export function clear(el, ...children) {
  el.replaceChildren();
  append(el, children);
  return el;
}

/** A table: columns [{label, cell: row => content, cls}], rows; rowAttrs(row) adds attributes. */
export function table(columns, rows, { id, rowAttrs, empty = 'nothing yet' } = {}) {
  const head = h('thead', {}, h('tr', {}, columns.map((c) => h('th', { class: c.cls }, c.label))));
  const body = h(
    'tbody',
    {},
    rows.length
      ? rows.map((r) => h('tr', rowAttrs ? rowAttrs(r) : {}, columns.map((c) => h('td', { class: c.cls }, c.cell(r)))))
      : h('tr', {}, h('td.muted', { colSpan: columns.length }, empty)),
  );
  return h('div.table-wrap', {}, h('table.grid', { id }, head, body));
}

export function num(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return '–';
  if (typeof x !== 'number') return String(x);
  if (x === 0) return '0';
  const a = Math.abs(x);
  if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

/** "1 thread", "2 threads": a count with its noun. */
export function plural(n, noun) {
  return `${n} ${noun}${n === 1 ? '' : 's'}`;
}

export function when(iso) {
  if (!iso) return '–';
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString();
}

export function shortId(id) {
  return id ? id.slice(-8) : '–';
}

/** Units of each response, as the simulator and the API report them. */
export const UNITS = { surge: 'm', heave: 'm', pitch: 'deg', tension: 'kN' };
export const RESPONSES = ['surge', 'heave', 'pitch', 'tension'];
export const KINDS = [
  'deeponet', 'pod-deeponet', 'deeponet-history', 'sa-deeponet', 'w-deeponet', 'fno', 'wno', 'sa-wno', 'gru', 'linear',
];
export const PRESETS = ['paper', 'small', ...Array.from({ length: 10 }, (_, i) => `paper-case${i + 1}`)];

export function stateBadge(state) {
  return h(`span.badge.state-${state}`, { dataset: { state } }, state);
}

/** Shows an API (or other) error in `box`; a 401 says what to do about the token. */
export function showError(box, err) {
  box.hidden = false;
  box.classList.add('error');
  const status = err && err.status ? `${err.status} ${err.code}` : 'error';
  const parts = [h('strong', {}, status), ': ', h('span.error-message', {}, err.message ?? String(err))];
  if (err && err.status === 401) {
    parts.push(
      h(
        'p.hint',
        {},
        'This server requires an API token for changes and predictions: enter it in the "API token" field at the top of the page, press Save, and try again.',
      ),
    );
  }
  clear(box, parts);
}

export function hideError(box) {
  box.hidden = true;
  clear(box);
}

export function errorBox(id) {
  return h('div.error', { id, role: 'alert', hidden: true });
}

/** A labelled form field. */
export function field(label, control, hint) {
  return h('label.field', {}, h('span.label', {}, label), control, hint ? h('span.hint', {}, hint) : null);
}

export function select(name, options, value) {
  return h(
    'select',
    { name, id: `f-${name}` },
    options.map((o) => {
      const [v, text] = Array.isArray(o) ? o : [o, o];
      return h('option', { value: v, selected: v === value }, text);
    }),
  );
}

export function section(title, ...children) {
  return h('section.card', {}, title ? h('h2', {}, title) : null, ...children);
}

export function kv(pairs) {
  return h('dl.kv', {}, pairs.flatMap(([k, v]) => [h('dt', {}, k), h('dd', {}, v)]));
}
