// Models: the list, and one model's page where a test record of its dataset is predicted through
// POST /v1/models/{id}/predict and drawn against the simulator's response, with the pointwise error
// (predicted − true) and the record's MSE. A multi-response model lists all its responses; its page
// draws its first (`response`).

import { api, listAll, withQuery } from '../api.js';
import { PALETTE, timeChart } from '../charts.js';
import { clear, errorBox, h, hideError, kv, num, section, shortId, showError, table, UNITS, when } from '../ui.js';

export async function render(main, { id, query }) {
  if (id) return renderModel(main, id, query);
  const page = await listAll('/v1/models');
  const columns = [
    { label: 'name', cell: (m) => h('a', { href: `#/models/${m.id}` }, m.name) },
    { label: 'kind', cell: (m) => m.kind },
    { label: 'response', cell: (m) => (m.responses ?? [m.response]).join(', ') },
    { label: 'nt', cls: 'num', cell: (m) => m.nt },
    { label: 'dt (s)', cls: 'num', cell: (m) => num(m.dt) },
    { label: 'initial conditions', cell: (m) => (m.varying_ic ? 'varying' : 'zero') },
    { label: 'test MSE', cls: 'num', cell: (m) => num(m.metrics?.test_mse) },
    { label: 'test rel. L2', cls: 'num', cell: (m) => num(m.metrics?.test_rel_l2) },
    { label: 'skill', cls: 'num', cell: (m) => num(m.metrics?.test_skill) },
    { label: 'run', cell: (m) => (m.run_id ? h('a', { href: `#/runs/${m.run_id}` }, shortId(m.run_id)) : '–') },
    { label: 'created', cell: (m) => when(m.created_at) },
  ];
  main.append(section('Models', table(columns, page.items, { id: 'models-table', empty: 'No models yet: train one.', rowAttrs: (m) => ({ dataset: { modelId: m.id } }) })));
  return null;
}

async function renderModel(main, id, query) {
  const model = await api(`/v1/models/${encodeURIComponent(id)}`);
  // The run knows the split seed (records of a dataset without its own split are drawn with it) and,
  // for deeponet-history, how many true values the prediction is given as its prefix.
  const run = model.run_id ? await api(`/v1/runs/${encodeURIComponent(model.run_id)}`).catch(() => null) : null;
  const seed = run?.params?.seed ?? run?.params?.options?.seed;
  const history = run?.params?.spec?.kind === 'deeponet-history' ? run.params.spec.history : 0;
  const unit = UNITS[model.response] ?? '';
  const m = model.metrics ?? {};

  const errBox = errorBox('predict-error');
  const del = h('button.danger', { type: 'button' }, 'Delete model');
  del.addEventListener('click', async () => {
    if (!confirm(`Delete model ${model.name} and its checkpoint?`)) return;
    try {
      await api(`/v1/models/${encodeURIComponent(id)}`, { method: 'DELETE' });
      location.hash = '#/models';
    } catch (e) {
      showError(errBox, e);
    }
  });
  main.append(
    section(
      `Model ${model.name}`,
      kv([
        ['id', h('code', {}, model.id)],
        ['kind', model.kind],
        ['response', `${model.response} (${unit})`],
        ...((model.responses?.length ?? 1) > 1 ? [['responses (one network)', model.responses.join(', ')]] : []),
        ['record', `${model.nt} points at ${num(model.dt)} s`],
        ['initial conditions', model.varying_ic ? 'varying (sent with each record)' : 'zero'],
        ['dataset', model.dataset_id ? h('a', { href: `#/datasets/${model.dataset_id}` }, shortId(model.dataset_id)) : '–'],
        ['run', model.run_id ? h('a', { href: `#/runs/${model.run_id}` }, shortId(model.run_id)) : '–'],
        ['test MSE', `${num(m.test_mse)} ${unit}²`],
        ['test relative L2', num(m.test_rel_l2)],
        ['test skill (1 − MSE / trivial MSE)', num(m.test_skill)],
        ['test fluctuation relative L2', num(m.test_fluct_rel_l2)],
        ['parameters', m.parameters ?? '–'],
        ['checkpoint', h('a', { href: `/v1/models/${model.id}/checkpoint` }, 'download (zip)')],
      ]),
      h('div.toolbar', {}, del),
    ),
  );

  const picker = h('select#record-select', { name: 'record' });
  const predictBtn = h('button#predict-button.primary', { type: 'button' }, 'Predict');
  const stats = h('div#predict-stats');
  const charts = h(
    'div#predict-charts',
    { hidden: true },
    h('h3', {}, `${model.response}: predicted and true`),
    h('div.chart', {}, h('canvas#predict-chart', { 'aria-label': 'predicted and true response against time' })),
    h('h3', {}, 'Error: predicted − true'),
    h('div.chart.chart-short', {}, h('canvas#error-chart', { 'aria-label': 'pointwise error against time' })),
    h('h3', {}, 'Input: wave elevation'),
    h('div.chart.chart-short', {}, h('canvas#eta-chart', { 'aria-label': 'wave elevation against time' })),
  );
  main.append(section('Predict a test record', h('div.toolbar', {}, h('label', { for: 'record-select' }, 'test record '), picker, predictBtn), errBox, stats, charts));

  if (!model.dataset_id) {
    predictBtn.disabled = true;
    clear(stats, h('p.muted', {}, 'This model has no dataset on this server to take a test record from.'));
    return null;
  }
  let records;
  try {
    records = await api(withQuery(`/v1/datasets/${encodeURIComponent(model.dataset_id)}/records`, { split: 'test', seed, limit: 1000 }));
  } catch (e) {
    predictBtn.disabled = true;
    showError(errBox, e);
    return null;
  }
  for (const r of records.items) picker.append(h('option', { value: String(r.index) }, `#${r.index}: Hs ${num(r.hs)} m, Tz ${num(r.tz)} s`));
  const wanted = query.get('record');
  if (wanted && records.items.some((r) => String(r.index) === wanted)) picker.value = wanted;
  if (!records.items.length) {
    predictBtn.disabled = true;
    clear(stats, h('p.muted', {}, 'The dataset has no test records.'));
  }

  predictBtn.addEventListener('click', async () => {
    hideError(errBox);
    predictBtn.disabled = true;
    main.dataset.predicted = 'pending';
    try {
      const index = picker.value;
      const rec = await api(withQuery(`/v1/datasets/${encodeURIComponent(model.dataset_id)}/records/${index}`, { seed }));
      const truth = rec.responses[model.response];
      if (!truth) throw new Error(`record ${index} has no ${model.response} response`);
      const body = { eta: rec.eta };
      if (model.varying_ic) body.ic = rec.ic;
      if (history > 0) body.prefix = truth.slice(0, history);
      const p = await api(`/v1/models/${encodeURIComponent(id)}/predict`, { method: 'POST', body });
      // a multi-response model answers every response: draw the page's one
      const out = p.responses ? p.responses[model.response] : p;
      const pred = Array.isArray(out.prediction[0]) ? out.prediction[0] : out.prediction;
      const err = pred.map((v, k) => v - truth[k]);
      const mse = err.reduce((s, e) => s + e * e, 0) / err.length;
      const l2 = Math.sqrt(err.reduce((s, e) => s + e * e, 0) / truth.reduce((s, v) => s + v * v, 0));
      const u = out.unit || unit;
      clear(
        stats,
        kv([
          ['record', `#${rec.index} (${rec.split}), Hs ${num(rec.hs)} m, Tz ${num(rec.tz)} s`],
          ['MSE of this record', h('span#record-mse', { dataset: { value: String(mse) } }, `${num(mse)} ${u}²`)],
          ['relative L2 of this record', h('span#record-rel-l2', {}, num(l2))],
          ['compute', `${num(p.compute_ms, 3)} ms on the server`],
        ]),
      );
      charts.hidden = false;
      timeChart(document.getElementById('predict-chart'), {
        yTitle: `${model.response} (${u})`,
        series: [
          { label: 'true (simulator)', t: p.t, y: truth, color: '#333', width: 1.5 },
          { label: 'predicted', t: p.t, y: pred, color: PALETTE[0], width: 1.5, dashed: true },
        ],
      });
      timeChart(document.getElementById('error-chart'), {
        yTitle: `error (${u})`,
        series: [{ label: 'predicted − true', t: p.t, y: err, color: PALETTE[3], width: 1 }],
      });
      timeChart(document.getElementById('eta-chart'), {
        yTitle: 'wave elevation η (m)',
        series: [{ label: 'η', t: rec.t, y: rec.eta, color: PALETTE[2], width: 1 }],
      });
      main.dataset.predicted = String(rec.index);
    } catch (e) {
      showError(errBox, e);
      main.dataset.predicted = 'error';
    } finally {
      predictBtn.disabled = !records.items.length;
    }
  });
  return null;
}
