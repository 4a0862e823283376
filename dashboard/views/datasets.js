// Datasets: the list, one dataset's summary with its sea-state scatter (Hs against Tz, bubbles sized
// by record count), and the form that asks the simulator for a new dataset (a paper case or listed
// sea states). A dataset still generating follows its job's event stream and redraws when it ends.

import { api, listAll, withQuery } from '../api.js';
import { seaStateChart } from '../charts.js';
import { followJob } from '../jobstream.js';
import {
  clear, errorBox, field, h, hideError, kv, num, plural, RESPONSES, section, select, shortId, showError, stateBadge, table, when,
} from '../ui.js';

export async function render(main, { id }) {
  const cleanups = [];
  const listBox = h('div#datasets-list');
  const detailBox = h('div#dataset-detail');
  main.append(
    section(
      'Datasets',
      h('div.toolbar', {}, h('button', { type: 'button', on: { click: () => loadList(listBox, id) } }, 'Refresh')),
      listBox,
    ),
    detailBox,
    generateForm(),
  );
  await loadList(listBox, id);
  if (id) cleanups.push(await renderDetail(detailBox, id));
  return () => cleanups.forEach((c) => c && c());
}

async function loadList(box, selected) {
  const page = await listAll('/v1/datasets');
  const columns = [
    { label: 'name', cell: (d) => h('a', { href: `#/datasets/${d.id}` }, d.name) },
    { label: 'status', cell: (d) => stateBadge(d.status) },
    { label: 'source', cell: (d) => d.source },
    { label: 'records', cls: 'num', cell: (d) => d.summary?.n ?? '–' },
    { label: 'nt', cls: 'num', cell: (d) => d.summary?.nt ?? '–' },
    { label: 'dt (s)', cls: 'num', cell: (d) => num(d.summary?.dt) },
    { label: 'responses', cell: (d) => (d.summary?.responses ?? []).join(', ') || '–' },
    { label: 'created', cell: (d) => when(d.created_at) },
  ];
  clear(
    box,
    table(columns, page.items, {
      id: 'datasets-table',
      empty: 'No datasets yet: generate one below, or upload a file with POST /v1/datasets.',
      rowAttrs: (d) => ({ dataset: { id: d.id }, class: d.id === selected ? 'selected' : undefined }),
    }),
  );
}

async function renderDetail(box, id) {
  const ds = await api(`/v1/datasets/${encodeURIComponent(id)}`);
  const s = ds.summary ?? {};
  const canvas = h('canvas#sea-state-chart', { 'aria-label': 'sea states: Hs against Tz' });
  const progress = h('div#dataset-progress.muted');
  const errBox = errorBox('dataset-error');
  const del = h('button.danger', { type: 'button' }, 'Delete dataset');
  del.addEventListener('click', async () => {
    if (!confirm(`Delete dataset ${ds.name} and its file?`)) return;
    try {
      await api(`/v1/datasets/${encodeURIComponent(id)}`, { method: 'DELETE' });
      location.hash = '#/datasets';
    } catch (e) {
      showError(errBox, e);
    }
  });
  clear(
    box,
    section(
      `Dataset ${ds.name}`,
      h(
        'div.two-col',
        {},
        h(
          'div',
          {},
          kv([
            ['id', h('code', {}, ds.id)],
            ['status', stateBadge(ds.status)],
            ['source', ds.source + (ds.format ? ` (${ds.format})` : '')],
            ['records', s.n ?? '–'],
            ['points per record', s.nt ?? '–'],
            ['dt', s.dt !== undefined ? `${num(s.dt)} s` : '–'],
            ['duration', s.duration_s !== undefined ? `${num(s.duration_s)} s` : '–'],
            ['responses', (s.responses ?? []).join(', ') || '–'],
            ['initial conditions', s.nonzero_ic === undefined ? '–' : s.nonzero_ic ? 'varying' : 'zero'],
            ['split (train / validation / test)', s.split_counts ? `${s.split_counts.train} / ${s.split_counts.validation} / ${s.split_counts.test}` : 'drawn at training time'],
            ['sha256', h('code.small', {}, ds.sha256 ?? '–')],
            ['job', ds.job_id ? h('a', { href: `#/jobs/${ds.job_id}` }, shortId(ds.job_id)) : '–'],
            ['created', when(ds.created_at)],
          ]),
          ds.error ? h('p.error', {}, ds.error) : null,
          progress,
          h('div.toolbar', {}, h('a.button', { href: withQuery('#/train', { dataset: ds.id }) }, 'Train on this dataset'), del),
          errBox,
        ),
        h('div', {}, h('h3', {}, 'Sea states'), h('div.chart.chart-square', {}, canvas), h('p.muted', {}, s.sea_states ? `${plural(s.sea_states.length, 'sea state')}; bubble area proportional to the number of records` : null)),
      ),
    ),
  );
  box.append(predictabilitySection(s));
  if (s.sea_states) seaStateChart(canvas, s.sea_states);
  else canvas.replaceWith(h('p.muted', {}, 'The sea states appear when the dataset is ready.'));

  if (ds.status === 'generating' && ds.job_id) {
    return followJob(ds.job_id, {
      onProgress: (d) => {
        if (d.records_total) progress.textContent = `simulated ${d.records_done} of ${d.records_total} records`;
      },
      onEnd: () => {
        if (location.hash.startsWith(`#/datasets/${id}`)) window.dispatchEvent(new HashChangeEvent('hashchange'));
      },
    });
  }
  return null;
}

/** Per response: what a linear filter of the record explains on held-out records, and the trivial
 * predictor's error (the summary's `predictability`, computed when the dataset became ready). */
function predictabilitySection(s) {
  const p = s.predictability;
  if (!p) return h('div');
  const rows = Object.entries(p).map(([response, v]) => ({ response, ...v }));
  const used = rows.find((r) => r.records_used !== undefined);
  return section(
    'Predictability',
    h('p.muted', {}, 'How much of each response a linear filter of the wave record (and the initial conditions) explains on held-out records, and the error of the trivial predictor (the training mean at each time step). Skill = 1 − MSE / trivial MSE.'),
    table(
      [
        { label: 'response', cell: (r) => r.response },
        { label: 'R² (linear)', cls: 'num', cell: (r) => (r.error ? r.error : num(r.explained_variance)) },
        { label: 'linear rel. L2', cls: 'num', cell: (r) => num(r.linear_rel_l2) },
        { label: 'linear skill', cls: 'num', cell: (r) => num(r.linear_skill) },
        { label: 'trivial MSE', cls: 'num', cell: (r) => num(r.trivial_mse) },
        { label: 'trivial rel. L2', cls: 'num', cell: (r) => num(r.trivial_rel_l2) },
        { label: 'held out', cell: (r) => (r.heldout ? `${r.heldout_records} (${r.heldout})` : '–') },
      ],
      rows,
      { id: 'predictability-table', rowAttrs: (r) => ({ dataset: { response: r.response } }) },
    ),
    used && used.records_used < used.records_total ? h('p.muted', {}, `computed on ${used.records_used} of ${used.records_total} records (evenly subsampled)`) : null,
  );
}

function generateForm() {
  const errBox = errorBox('generate-error');
  const okBox = h('div#generate-result.ok', { hidden: true });
  const mode = select('mode', [['case', 'a case of the paper'], ['sea_states', 'listed sea states']], 'case');
  const caseFields = h(
    'fieldset#case-fields',
    {},
    field('case', select('case', Array.from({ length: 10 }, (_, i) => String(i + 1)), '1')),
    field('response', select('case_response', RESPONSES, 'heave'), 'the case of the paper for this response'),
    field('scale', h('input', { name: 'scale', type: 'number', step: 'any', value: '0.05' }), 'fraction of the case\'s records (0 < scale ≤ 1)'),
  );
  const seaFields = h(
    'fieldset#sea-state-fields',
    { hidden: true },
    field(
      'sea states',
      h('textarea', { name: 'sea_states', rows: 4, placeholder: 'Hs (m)  Tz (s)  records\n5.5 13.5 10\n3.0 9.0 5' }),
      'one sea state a line: Hs in m, Tz in s, number of records',
    ),
  );
  mode.addEventListener('change', () => {
    caseFields.hidden = mode.value !== 'case';
    seaFields.hidden = mode.value === 'case';
  });
  const submit = h('button.primary', { type: 'submit' }, 'Generate');
  const form = h(
    'form#generate-form.form',
    { novalidate: true },
    field('name', h('input', { name: 'name', type: 'text', placeholder: 'e.g. case1-small' })),
    field('from', mode),
    caseFields,
    seaFields,
    field('initial state', select('initial', [['', '(default)'], ['zero', 'zero: 200 s from rest'], ['varying', 'varying: last 200 s of 600 s']], '')),
    field('seed', h('input', { name: 'seed', type: 'number', step: '1', value: '1' })),
    field('JONSWAP peak enhancement γ', h('input', { name: 'gamma', type: 'number', step: 'any', placeholder: '3.3' }), 'leave empty for 3.3'),
    field('validation / test fractions', h('span.inline', {}, h('input', { name: 'split_validation', type: 'number', step: 'any', placeholder: 'validation' }), h('input', { name: 'split_test', type: 'number', step: 'any', placeholder: 'test' })), 'leave empty for the default 80/10/10 split'),
    h('div.toolbar', {}, submit),
    errBox,
    okBox,
  );
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    hideError(errBox);
    okBox.hidden = true;
    let body;
    try {
      body = generateBody(new FormData(form));
    } catch (e) {
      showError(errBox, e);
      return;
    }
    submit.disabled = true;
    try {
      const r = await api('/v1/datasets/generate', { method: 'POST', body });
      okBox.hidden = false;
      clear(okBox, `Queued: dataset ${r.dataset_id} (${r.records} records), job `, h('a', { href: `#/jobs/${r.job.id}` }, shortId(r.job.id)), '.');
      location.hash = `#/datasets/${r.dataset_id}`;
    } catch (e) {
      showError(errBox, e);
    } finally {
      submit.disabled = false;
    }
  });
  return section('Generate a dataset', form);
}

/** The GenerateRequest from the form; numbers are passed as typed so the API judges them. */
function generateBody(fd) {
  const body = {};
  const name = fd.get('name').trim();
  if (name) body.name = name;
  if (fd.get('mode') === 'case') {
    body.case = { case: Number(fd.get('case')), response: fd.get('case_response') };
    const scale = fd.get('scale').trim();
    if (scale) body.case.scale = Number(scale);
  } else {
    body.sea_states = fd
      .get('sea_states')
      .split('\n')
      .map((l) => l.trim())
      .filter(Boolean)
      .map((line, i) => {
        const parts = line.split(/[\s,;]+/).map(Number);
        if (parts.length !== 3 || parts.some(Number.isNaN)) {
          throw new Error(`sea states, line ${i + 1}: expected three numbers "Hs Tz records", got "${line}"`);
        }
        return { hs: parts[0], tz: parts[1], count: parts[2] };
      });
  }
  if (fd.get('initial')) body.initial = fd.get('initial');
  const seed = fd.get('seed').trim();
  if (seed) body.seed = Number(seed);
  const gamma = fd.get('gamma').trim();
  if (gamma) body.spectrum = { gamma: Number(gamma) };
  const v = fd.get('split_validation').trim();
  const t = fd.get('split_test').trim();
  if (v || t) body.split = { validation: Number(v || 0), test: Number(t || 0) };
  return body;
}
