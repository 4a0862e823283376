// Jobs: the queue with each job's live state and progress (from its event stream, not polling), a
// cancel button, and for a chosen job its request, result and a loss curve that grows with every
// epoch the worker reports.

import { api, listAll } from '../api.js';
import { lossChart, lossSeries, PALETTE } from '../charts.js';
import { followJob, TERMINAL } from '../jobstream.js';
import { clear, errorBox, h, hideError, kv, num, section, shortId, showError, stateBadge, table, when } from '../ui.js';

// Browsers allow six HTTP/1.1 connections per host; a few streams leave room for the page's fetches.
const MAX_STREAMS = 3;

export async function render(main, { id }) {
  const streams = new Map();
  const errBox = errorBox('jobs-error');
  const listBox = h('div#jobs-list');
  const detailBox = h('div#job-detail');
  let closed = false;
  let jobs = [];

  const progressOf = (job) => (job.state === 'succeeded' ? 1 : job.progress ?? 0);

  function row(jobId) {
    return listBox.querySelector(`tr[data-job-id="${CSS.escape(jobId)}"]`);
  }

  function update(jobId, { state, progress, message, cancelRequested }) {
    const tr = row(jobId);
    if (!tr) return;
    if (state) {
      tr.dataset.state = state;
      clear(tr.querySelector('.col-state'), stateBadge(state));
      if (TERMINAL.has(state)) clear(tr.querySelector('.col-actions'));
    }
    if (progress !== undefined) {
      tr.dataset.progress = String(progress);
      clear(tr.querySelector('.col-progress'), progressBar(progress));
    }
    if (message !== undefined) clear(tr.querySelector('.col-message'), message ?? '');
    const stateCell = tr.querySelector('.col-state');
    if (cancelRequested && !TERMINAL.has(tr.dataset.state) && !stateCell.querySelector('.stopping')) {
      stateCell.append(' ', h('span.muted.stopping', {}, '(stopping)'));
    }
  }

  async function cancel(jobId, button) {
    hideError(errBox);
    button.disabled = true;
    try {
      const job = await api(`/v1/jobs/${encodeURIComponent(jobId)}/cancel`, { method: 'POST' });
      update(jobId, { state: job.state, cancelRequested: job.cancel_requested && !TERMINAL.has(job.state) });
    } catch (e) {
      showError(errBox, e);
      button.disabled = false;
    }
  }

  function follow(job) {
    if (streams.has(job.id) || TERMINAL.has(job.state)) return;
    streams.set(
      job.id,
      followJob(job.id, {
        onState: (d) => update(job.id, { state: d.state }),
        onProgress: (d) => update(job.id, { progress: progressFromEvent(d), message: messageFromEvent(d) }),
        onCancelRequested: () => update(job.id, { cancelRequested: true }),
        onEnd: async (state) => {
          // The list's copy learns the end too, or followMore would follow this job again.
          job.state = state;
          streams.delete(job.id);
          if (closed) return;
          try {
            const fresh = await api(`/v1/jobs/${encodeURIComponent(job.id)}`);
            update(job.id, { state: fresh.state, progress: progressOf(fresh), message: fresh.error ?? fresh.message });
          } catch {
            /* the row keeps what the stream said */
          }
          followMore();
        },
      }),
    );
  }

  // Running jobs first, then the oldest queued ones (they start first), up to MAX_STREAMS.
  function followMore() {
    const active = jobs.filter((j) => !TERMINAL.has(j.state) && j.id !== id);
    const order = [...active.filter((j) => j.state === 'running'), ...active.filter((j) => j.state !== 'running').reverse()];
    for (const j of order) {
      if (streams.size >= MAX_STREAMS) break;
      follow(j);
    }
  }

  async function loadList() {
    const page = await listAll('/v1/jobs', {}, 100);
    jobs = page.items;
    const columns = [
      { label: 'job', cell: (j) => h('a', { href: `#/jobs/${j.id}` }, shortId(j.id)) },
      { label: 'kind', cell: (j) => j.kind },
      { label: 'what', cell: (j) => describe(j) },
      { label: 'state', cls: 'col-state', cell: (j) => [stateBadge(j.state), j.cancel_requested && !TERMINAL.has(j.state) ? [' ', h('span.muted.stopping', {}, '(stopping)')] : null] },
      { label: 'progress', cls: 'col-progress', cell: (j) => progressBar(progressOf(j)) },
      { label: 'message', cls: 'col-message', cell: (j) => j.error ?? j.message ?? '' },
      { label: 'created', cell: (j) => when(j.created_at) },
      {
        label: '',
        cls: 'col-actions',
        cell: (j) => (TERMINAL.has(j.state) ? null : h('button.small.danger', { type: 'button', on: { click: (ev) => cancel(j.id, ev.currentTarget) } }, 'Cancel')),
      },
    ];
    clear(
      listBox,
      table(columns, jobs, {
        id: 'jobs-table',
        empty: 'No jobs yet.',
        rowAttrs: (j) => ({ dataset: { jobId: j.id, state: j.state, progress: String(progressOf(j)) }, class: j.id === id ? 'selected' : undefined }),
      }),
    );
    followMore();
  }

  main.append(
    section('Jobs', h('div.toolbar', {}, h('button', { type: 'button', on: { click: () => refresh() } }, 'Refresh'), h('a.button', { href: '#/train' }, 'New training job')), errBox, listBox),
    detailBox,
  );

  function refresh() {
    for (const close of streams.values()) close();
    streams.clear();
    return loadList().catch((e) => showError(errBox, e));
  }

  await loadList();
  let closeDetail = null;
  if (id) closeDetail = await renderDetail(detailBox, id, update, () => closed);

  return () => {
    closed = true;
    for (const close of streams.values()) close();
    streams.clear();
    closeDetail?.();
  };
}

function progressFromEvent(d) {
  if (typeof d.progress === 'number') return d.progress;
  if (d.records_total) return d.records_done / d.records_total;
  return undefined;
}

function messageFromEvent(d) {
  if (d.epoch !== undefined) return `trial ${d.trial ?? 0}, epoch ${d.epoch}: train ${num(d.train_loss)}, validation ${num(d.val_loss)}`;
  if (d.records_total) return `simulated ${d.records_done} of ${d.records_total} records`;
  return undefined;
}

function progressBar(p) {
  const pct = Math.round(Math.max(0, Math.min(1, p ?? 0)) * 100);
  return h('span.progress', { title: `${pct} %` }, h('span.track', {}, h('span.bar', { style: `width: ${pct}%` })), h('span.pct', {}, `${pct} %`));
}

function describe(job) {
  const r = job.request ?? {};
  if (job.kind === 'train') return `${r.model ?? r.spec?.kind ?? '?'} · ${r.response ?? (r.responses ?? []).join('+')} · ${r.preset ?? (r.spec ? 'spec' : 'paper')}${r.epochs ? ` · ${r.epochs} epochs` : ''}`;
  if (job.kind === 'generate') return `simulate ${r.name ?? ''}`.trim();
  return '';
}

/** One job: facts, result, and its loss curves fed by the job's event stream. */
async function renderDetail(box, id, updateRow, isClosed) {
  const job = await api(`/v1/jobs/${encodeURIComponent(id)}`);
  const canvas = h('canvas#job-loss-chart', { 'aria-label': 'training and validation loss against epoch' });
  const resultBox = h('div#job-result');
  const facts = h('div#job-facts');
  const drawFacts = (j) =>
    clear(
      facts,
      kv([
        ['id', h('code', {}, j.id)],
        ['kind', j.kind],
        ['state', stateBadge(j.state)],
        ['progress', progressBar(j.state === 'succeeded' ? 1 : j.progress)],
        ['message', j.message ?? '–'],
        ['error', j.error ?? '–'],
        ['attempts', `${j.attempts} of ${j.max_attempts}`],
        ['dataset', j.dataset_id ? h('a', { href: `#/datasets/${j.dataset_id}` }, shortId(j.dataset_id)) : '–'],
        ['created', when(j.created_at)],
        ['started', when(j.started_at)],
        ['finished', when(j.finished_at)],
      ]),
    );
  drawFacts(job);
  drawResult(resultBox, job);
  clear(
    box,
    section(
      `Job ${shortId(job.id)} (${job.kind})`,
      h('div.two-col', {}, h('div', {}, facts, h('details', {}, h('summary', {}, 'request'), h('pre', {}, JSON.stringify(job.request, null, 2)))), job.kind === 'train' ? h('div', {}, h('h3', {}, 'Loss'), h('div.chart', {}, canvas)) : null),
      resultBox,
    ),
  );
  if (job.kind !== 'train') canvas.remove();

  const chart = job.kind === 'train' ? lossChart(canvas) : null;
  const series = new Map(); // trial -> {train, val}
  function point(d) {
    if (!chart || d.epoch === undefined) return;
    let s = series.get(d.trial ?? 0);
    if (!s) {
      // One trial: two colours; several: a colour per trial, validation dashed.
      const many = job.request?.trials > 1;
      const color = PALETTE[(many ? series.size : 0) % PALETTE.length];
      const label = many ? ` (trial ${d.trial})` : '';
      s = {
        train: lossSeries(`training${label}`, color),
        val: lossSeries(`validation${label}`, many ? color : PALETTE[1], { dashed: true }),
      };
      series.set(d.trial ?? 0, s);
      chart.data.datasets.push(s.train, s.val);
    }
    upsert(s.train.data, d.epoch, d.train_loss);
    upsert(s.val.data, d.epoch, d.val_loss);
    chart.update('none');
  }

  // The stream replays every event from the start, so a finished job's curve is drawn in full too.
  const close = followJob(job.id, {
    onState: (d) => {
      updateRow(job.id, { state: d.state });
      job.state = d.state;
      drawFacts(job);
    },
    onProgress: (d) => {
      point(d);
      const p = progressFromEvent(d);
      if (p !== undefined) {
        updateRow(job.id, { progress: p, message: messageFromEvent(d) });
        job.progress = p;
      }
    },
    onCancelRequested: () => updateRow(job.id, { cancelRequested: true }),
    onEnd: async () => {
      if (isClosed()) return;
      const fresh = await api(`/v1/jobs/${encodeURIComponent(job.id)}`);
      if (isClosed()) return;
      drawFacts(fresh);
      drawResult(resultBox, fresh);
      updateRow(fresh.id, { state: fresh.state, progress: fresh.state === 'succeeded' ? 1 : fresh.progress, message: fresh.error ?? fresh.message });
      box.dataset.ended = fresh.state;
    },
  });
  return close;
}

/** Keeps a series sorted by epoch with one point per epoch (a resumed job repeats a few epochs). */
function upsert(data, x, y) {
  if (typeof y !== 'number' || !(y > 0)) return; // log scale: a loss of 0 has no place on it
  const last = data[data.length - 1];
  if (!last || last.x < x) {
    data.push({ x, y });
    return;
  }
  const i = data.findIndex((p) => p.x >= x);
  if (data[i].x === x) data[i] = { x, y };
  else data.splice(i, 0, { x, y });
}

function drawResult(box, job) {
  const trials = job.result?.trials;
  if (job.kind !== 'train' || !trials) {
    clear(box);
    return;
  }
  const runsById = new Map((job.runs ?? []).map((r) => [r.id, r]));
  clear(
    box,
    h('h3', {}, 'Result'),
    table(
      [
        { label: 'trial', cell: (t) => t.trial },
        { label: 'run', cell: (t) => h('a', { href: `#/runs/${t.run_id}` }, shortId(t.run_id)) },
        { label: 'model', cell: (t) => (t.model_id ? h('a', { href: `#/models/${t.model_id}` }, shortId(t.model_id)) : '–') },
        { label: 'state', cell: (t) => stateBadge(runsById.get(t.run_id)?.state ?? 'succeeded') },
        { label: 'test MSE', cls: 'num', cell: (t) => num(t.test?.test_mse) },
        { label: 'test relative L2', cls: 'num', cell: (t) => num(t.test?.test_rel_l2) },
        { label: 'skill', cls: 'num', cell: (t) => num(t.test?.test_skill) },
        { label: 'fluctuation rel. L2', cls: 'num', cell: (t) => num(t.test?.test_fluct_rel_l2) },
        { label: 'train time (s)', cls: 'num', cell: (t) => num(t.train_seconds) },
      ],
      trials,
      { id: 'job-trials' },
    ),
  );
}
