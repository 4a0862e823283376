// Browser tests of the dashboard, in headless Chromium through playwright-core, against a live
// seakeep server (tests/browser/run.sh starts one with a fresh data directory and an API token).
// Every check compares what the page shows or what a chart holds with numbers read from the API
// independently, so a page that drew stale, rounded or made-up data would fail.
//
//   SEAKEEP_URL=http://127.0.0.1:8080 SEAKEEP_TOKEN=... node --test tests/browser/dashboard.test.mjs

import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdir } from 'node:fs/promises';
import path from 'node:path';
import { chromium } from 'playwright-core';

const BASE = process.env.SEAKEEP_URL ?? 'http://127.0.0.1:8080';
const TOKEN = process.env.SEAKEEP_TOKEN ?? '';
const ARTIFACTS = process.env.SEAKEEP_BROWSER_ARTIFACTS ?? path.resolve('target/browser-artifacts');
const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';
// Epochs of the job submitted through the form: enough (a few seconds of training) to watch the
// loss curve grow through the event stream.
const FORM_EPOCHS = Number(process.env.SEAKEEP_FORM_EPOCHS ?? 40);

const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);

let browser;
let page;
const pageErrors = [];
const timings = {};
// Shared between the steps (they run in order, each on what the previous made).
const ctx = {};

// ---------------------------------------------------------------------------------------------
// The API, read directly (not through the page).

async function call(method, p, body, { token = TOKEN } = {}) {
  const headers = {};
  if (body !== undefined) headers['content-type'] = 'application/json';
  if (token) headers.authorization = `Bearer ${token}`;
  const res = await fetch(BASE + p, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  const text = await res.text();
  let json = null;
  try {
    json = JSON.parse(text);
  } catch {
    json = text;
  }
  return { status: res.status, json };
}

async function get(p) {
  const r = await call('GET', p);
  assert.equal(r.status, 200, `GET ${p} -> ${r.status} ${JSON.stringify(r.json)}`);
  return r.json;
}

async function post(p, body) {
  const r = await call('POST', p, body);
  assert.ok([200, 201, 202].includes(r.status), `POST ${p} -> ${r.status} ${JSON.stringify(r.json)}`);
  return r.json;
}

async function waitJob(id, { timeoutMs = 120_000, until = TERMINAL } = {}) {
  const t0 = Date.now();
  for (;;) {
    const job = await get(`/v1/jobs/${id}`);
    if (until.has(job.state)) return job;
    assert.ok(Date.now() - t0 < timeoutMs, `job ${id} still ${job.state} after ${timeoutMs} ms`);
    await sleep(150);
  }
}

async function lossHistory(runId) {
  const m = await get(`/v1/runs/${runId}/metrics`);
  const pick = (name) => m.metrics.filter((p) => p.name === name).map((p) => ({ x: p.step, y: p.value }));
  return { train: pick('train_loss'), val: pick('val_loss') };
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// ---------------------------------------------------------------------------------------------
// The page.

/** Navigates by hash in the same document and waits until the view has rendered. */
/** Marks the current view stale, so that waiting for data-ready="true" waits for the next render (the
 * hashchange that a click causes fires after the click returns). */
async function markStale() {
  await page.evaluate(() => {
    const v = document.getElementById('view');
    if (v) v.dataset.ready = 'stale';
  });
}

async function show(hash) {
  await markStale();
  await page.evaluate((h) => {
    location.hash = h;
  }, hash);
  await page.waitForSelector('#view[data-ready="true"]', { timeout: 30_000 });
}

/** The numbers a Chart.js chart holds: datasets [{label, data}] and labels. */
async function chartData(selector) {
  return page.evaluate((sel) => {
    const canvas = document.querySelector(sel);
    const chart = canvas && window.Chart.getChart(canvas);
    if (!chart) return null;
    return {
      type: chart.config.type,
      labels: chart.data.labels ?? null,
      datasets: chart.data.datasets.map((d) => ({ label: d.label, data: d.data })),
      scales: Object.fromEntries(Object.entries(chart.scales).map(([k, s]) => [k, { type: s.type, title: s.options.title?.text ?? '' }])),
    };
  }, selector);
}

async function screenshot(name) {
  await page.screenshot({ path: path.join(ARTIFACTS, `${name}.png`), fullPage: true });
}

function assertSeries(actual, expected, what, tol = 0) {
  assert.equal(actual.length, expected.length, `${what}: ${actual.length} points, expected ${expected.length}`);
  for (let i = 0; i < expected.length; i++) {
    const a = actual[i];
    const e = expected[i];
    assert.ok(
      Math.abs(a.x - e.x) <= tol * Math.max(1, Math.abs(e.x)) && Math.abs(a.y - e.y) <= tol * Math.max(1, Math.abs(e.y)),
      `${what}[${i}]: got (${a.x}, ${a.y}), expected (${e.x}, ${e.y})`,
    );
  }
}

async function errorText(selector) {
  await page.waitForSelector(`${selector}:not([hidden])`, { timeout: 15_000 });
  return page.textContent(selector);
}

async function saveToken(token) {
  await page.fill('#token-input', token);
  await page.click('#token-form button[type=submit]');
  assert.equal(await page.evaluate(() => localStorage.getItem('seakeep.apiToken')), token || null);
}

// ---------------------------------------------------------------------------------------------

before(async () => {
  await mkdir(ARTIFACTS, { recursive: true });
  const ready = await fetch(`${BASE}/readyz`);
  assert.equal(ready.status, 200, `${BASE}/readyz`);
  browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
    ],
  });
  const context = await browser.newContext({ viewport: { width: 1360, height: 900 } });
  // Records every EventSource the page opens and the events it receives, to tell a live stream from
  // polling or a reload.
  await context.addInitScript(() => {
    const Native = window.EventSource;
    window.__streams = [];
    window.EventSource = class extends Native {
      constructor(url, options) {
        super(url, options);
        const rec = { url: String(url), events: 0 };
        window.__streams.push(rec);
        for (const kind of ['state', 'progress']) this.addEventListener(kind, () => rec.events++);
      }
    };
  });
  page = await context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.setDefaultTimeout(30_000);
});

after(async () => {
  await browser?.close();
  console.log(`timings (ms): ${JSON.stringify(timings)}`);
});

test('prepare: a small dataset and a trained model through the API', async () => {
  let t0 = Date.now();
  const gen = await post('/v1/datasets/generate', {
    name: 'browser-case1', case: { case: 1, response: 'heave', scale: 0.05 }, seed: 1,
  });
  assert.equal((await waitJob(gen.job.id)).state, 'succeeded');
  timings.generate = Date.now() - t0;
  ctx.dataset = await get(`/v1/datasets/${gen.dataset_id}`);
  assert.equal(ctx.dataset.status, 'ready');
  assert.equal(ctx.dataset.summary.nt, 1000);

  t0 = Date.now();
  // seed 1: another initialisation than the form's job (seed 0), so the compared curves differ.
  const job = await post('/v1/jobs', { dataset_id: ctx.dataset.id, response: 'heave', model: 'fno', preset: 'small', epochs: 8, seed: 1 });
  const done = await waitJob(job.id);
  assert.equal(done.state, 'succeeded', JSON.stringify(done.error));
  timings.train = Date.now() - t0;
  ctx.run1 = await get(`/v1/runs/${done.result.trials[0].run_id}`);
  ctx.model = await get(`/v1/models/${done.result.trials[0].model_id}`);

  await page.goto(`${BASE}/#/datasets`);
  await page.waitForSelector('#view[data-ready="true"]');
});

test('datasets: the form generates (401 until the token is saved); table and scatter match the API', async () => {
  // Without the token the API refuses, and the page says so and what to do.
  await page.selectOption('#f-mode', 'sea_states');
  await page.fill('#generate-form input[name=name]', 'browser-sea-states');
  await page.fill('#generate-form textarea[name=sea_states]', '5.5 13.5 6\n3 9 4\n2 7.5 2');
  await page.fill('#generate-form input[name=seed]', '3');
  const before401 = (await get('/v1/datasets')).items.length;
  await page.click('#generate-form button[type=submit]');
  const denied = await call('POST', '/v1/datasets/generate', { sea_states: [{ hs: 2, tz: 7.5, count: 2 }] }, { token: '' });
  assert.equal(denied.status, 401);
  let text = await errorText('#generate-error');
  assert.ok(text.includes('401') && text.includes(denied.json.error.message), `shown: ${text}`);
  assert.match(text, /API token/);
  assert.equal((await get('/v1/datasets')).items.length, before401, 'a refused request left a dataset behind');

  await saveToken(TOKEN);
  await markStale();
  await page.click('#generate-form button[type=submit]');
  await page.waitForFunction(() => /^#\/datasets\/./.test(location.hash));
  const id = (await page.evaluate(() => location.hash)).split('/')[2];
  // The detail follows the generation job and redraws with the scatter once it is ready.
  await page.waitForFunction(() => {
    const c = document.querySelector('#sea-state-chart');
    return c && window.Chart.getChart(c);
  }, null, { timeout: 60_000 });
  await page.waitForSelector('#view[data-ready="true"]');
  const ds = await get(`/v1/datasets/${id}`);
  assert.equal(ds.status, 'ready');
  ctx.formDataset = ds;
  const typed = [{ hs: 5.5, tz: 13.5, count: 6 }, { hs: 3, tz: 9, count: 4 }, { hs: 2, tz: 7.5, count: 2 }];
  assert.deepEqual(
    ds.summary.sea_states.map((s) => [s.hs, s.tz, s.count]).sort(),
    typed.map((s) => [s.hs, s.tz, s.count]).sort(),
    'the API holds the sea states typed into the form',
  );
  const scatter = await chartData('#sea-state-chart');
  assert.equal(scatter.type, 'bubble');
  const points = scatter.datasets[0].data;
  assert.deepEqual(points.map((p) => ({ hs: p.y, tz: p.x, count: p.count })), ds.summary.sea_states.map((s) => ({ hs: s.hs, tz: s.tz, count: s.count })));
  // Bubbles grow with the record count.
  const byCount = [...points].sort((a, b) => a.count - b.count);
  for (let i = 1; i < byCount.length; i++) assert.ok(byCount[i].r > byCount[i - 1].r, `bubble sizes ${JSON.stringify(byCount)}`);
  assert.match(scatter.scales.x.title, /Tz.*\(s\)/);
  assert.match(scatter.scales.y.title, /Hs.*\(m\)/);
  assert.equal(new Set(points.map((p) => `${p.y}/${p.x}`)).size, 3, 'three distinct sea states');

  // The table: one row per dataset, with the API's counts.
  const api = (await get('/v1/datasets')).items;
  const rows = await page.$$eval('#datasets-table tbody tr', (trs) => trs.map((tr) => ({ id: tr.dataset.id, cells: [...tr.cells].map((c) => c.textContent.trim()) })));
  assert.deepEqual(rows.map((r) => r.id), api.map((d) => d.id));
  for (const d of api) {
    const r = rows.find((x) => x.id === d.id);
    const [name, status, , records, nt, dt, responses] = r.cells;
    assert.equal(name, d.name);
    assert.equal(status, d.status);
    assert.equal(Number(records), d.summary.n);
    assert.equal(Number(nt), d.summary.nt);
    assert.equal(Number(dt), d.summary.dt);
    assert.equal(responses, d.summary.responses.join(', '));
  }
  await screenshot('datasets-generated');

  // The prepared dataset's scatter: case 1 is one sea state of 50 records.
  await show(`#/datasets/${ctx.dataset.id}`);
  const s1 = await chartData('#sea-state-chart');
  assert.deepEqual(s1.datasets[0].data.map((p) => ({ hs: p.y, tz: p.x, count: p.count })), ctx.dataset.summary.sea_states);
  assert.equal(s1.datasets[0].data.reduce((n, p) => n + p.count, 0), ctx.dataset.summary.n);
  // The predictability table: one row per response, the API's R² and trivial MSE.
  const pred = ctx.dataset.summary.predictability;
  assert.ok(pred?.heave, 'the summary holds the heave predictability');
  assert.ok(pred.heave.explained_variance > 0, `a linear filter explains some of heave: ${JSON.stringify(pred.heave)}`);
  const prow = await page.$$eval('#predictability-table tbody tr', (trs) => trs.map((tr) => ({ response: tr.dataset.response, cells: [...tr.cells].map((c) => c.textContent.trim()) })));
  assert.deepEqual(prow.map((r) => r.response), Object.keys(pred));
  const [, r2, , skillCell, trivialCell] = prow.find((r) => r.response === 'heave').cells;
  const close = (shown, v, what) => assert.ok(Math.abs(Number(shown) - v) <= 1e-3 * Math.abs(v), `${what}: shown ${shown}, API ${v}`);
  close(r2, pred.heave.explained_variance, 'R²');
  close(skillCell, pred.heave.linear_skill, 'linear skill');
  close(trivialCell, pred.heave.trivial_mse, 'trivial MSE');
  await screenshot('datasets');
});

test('runs: the run page plots the run\'s whole loss history on a log scale', async () => {
  await show('#/runs');
  const apiRuns = (await get('/v1/runs')).items;
  const ids = await page.$$eval('#runs-table tbody tr', (trs) => trs.map((tr) => tr.dataset.runId));
  assert.deepEqual(ids, apiRuns.map((r) => r.id), 'runs listed newest first, as the API lists them');
  await screenshot('runs');

  await show(`#/runs/${ctx.run1.id}`);
  await page.waitForSelector('#view[data-final="true"]');
  const chart = await chartData('#run-loss-chart');
  const hist = await lossHistory(ctx.run1.id);
  assert.equal(hist.val.length, ctx.run1.test_metrics.epochs);
  assertSeries(chart.datasets.find((d) => d.label === 'training').data, hist.train, 'training loss');
  assertSeries(chart.datasets.find((d) => d.label === 'validation').data, hist.val, 'validation loss');
  assert.equal(chart.scales.y.type, 'logarithmic');
  assert.equal(chart.scales.x.title, 'epoch');
  await screenshot('run');
});

test('models: predicting a test record draws the API\'s prediction, the truth and their difference', async () => {
  await show('#/models');
  const listed = await page.$$eval('#models-table tbody tr', (trs) => trs.map((tr) => tr.dataset.modelId));
  assert.deepEqual(listed, (await get('/v1/models')).items.map((m) => m.id));
  await screenshot('models');

  const model = ctx.model;
  await show(`#/models/${model.id}`);
  const seed = ctx.run1.params.seed;
  const tests = (await get(`/v1/datasets/${model.dataset_id}/records?split=test&seed=${seed}`)).items;
  const options = await page.$$eval('#record-select option', (os) => os.map((o) => Number(o.value)));
  assert.deepEqual(options, tests.map((r) => r.index), 'the picker offers the test records');
  const index = tests[1].index;
  await page.selectOption('#record-select', String(index));
  await page.click('#predict-button');
  await page.waitForSelector(`#view[data-predicted="${index}"]`);

  const record = await get(`/v1/datasets/${model.dataset_id}/records/${index}?seed=${seed}`);
  assert.equal(record.split, 'test');
  const truth = record.responses[model.response];
  const predicted = await post(`/v1/models/${model.id}/predict`, { eta: record.eta });
  const want = predicted.prediction;
  assert.equal(want.length, model.nt);

  const chart = await chartData('#predict-chart');
  const pred = chart.datasets.find((d) => d.label === 'predicted').data;
  const tru = chart.datasets.find((d) => d.label.startsWith('true')).data;
  assert.equal(pred.length, model.nt, 'one predicted point per time step');
  assertSeries(pred, want.map((y, k) => ({ x: predicted.t[k], y })), 'predicted', 1e-9);
  assertSeries(tru, truth.map((y, k) => ({ x: record.t[k], y })), 'true', 0);
  assert.match(chart.scales.x.title, /t \(s\)/);
  assert.match(chart.scales.y.title, /heave \(m\)/);

  const error = (await chartData('#error-chart')).datasets[0].data;
  assertSeries(error, want.map((y, k) => ({ x: predicted.t[k], y: y - truth[k] })), 'error = predicted − true', 1e-9);
  const mse = want.reduce((s, y, k) => s + (y - truth[k]) ** 2, 0) / want.length;
  const shown = Number(await page.getAttribute('#record-mse', 'data-value'));
  assert.ok(Math.abs(shown - mse) <= 1e-9 * mse, `record MSE shown ${shown}, computed ${mse}`);
  assert.match(await page.textContent('#record-mse'), /m²/);
  await screenshot('model-predict');
});

test('train form: the API\'s errors are shown; a job sent through the form is followed live to succeeded', async () => {
  await show(`#/train?dataset=${ctx.dataset.id}`);
  await screenshot('train-form');
  await page.selectOption('#f-dataset_id', ctx.dataset.id);
  await page.selectOption('#f-response', 'heave');
  await page.selectOption('#f-model', 'fno');
  await page.selectOption('#f-preset', 'small');
  const jobsBefore = (await get('/v1/jobs')).items.length;

  // epochs 0: the API's 422 and its message, as it is.
  await page.fill('#f-epochs', '0');
  await page.click('#train-form button[type=submit]');
  const invalid = await call('POST', '/v1/jobs', { dataset_id: ctx.dataset.id, response: 'heave', model: 'fno', preset: 'small', epochs: 0, trials: 1 });
  assert.equal(invalid.status, 422);
  let text = await errorText('#train-error');
  assert.ok(text.includes(`422 ${invalid.json.error.code}`) && text.includes(invalid.json.error.message), `shown: ${text}`);
  await screenshot('train-error-422');

  // Without a token: 401, with the hint to enter it.
  await saveToken('');
  await page.fill('#f-epochs', '3');
  await page.click('#train-form button[type=submit]');
  await page.waitForFunction(() => document.querySelector('#train-error')?.textContent.includes('401'));
  text = await page.textContent('#train-error');
  assert.match(text, /401 unauthorized/);
  assert.match(text, /enter it in the "API token" field/);
  assert.equal((await get('/v1/jobs')).items.length, jobsBefore, 'a refused submission left a job behind');
  await screenshot('train-error-401');
  await saveToken(TOKEN);

  // A real job: the page moves to it and follows its event stream.
  await page.evaluate(() => {
    window.__sameDocument = true;
  });
  await page.fill('#f-epochs', String(FORM_EPOCHS));
  const t0 = Date.now();
  await page.click('#train-form button[type=submit]');
  await page.waitForFunction(() => /^#\/jobs\/./.test(location.hash));
  const jobId = (await page.evaluate(() => location.hash)).split('/')[2];
  const samples = [];
  for (;;) {
    const s = await page.evaluate((id) => {
      const tr = document.querySelector(`#jobs-table tr[data-job-id="${id}"]`);
      const c = document.querySelector('#job-loss-chart');
      const chart = c && window.Chart.getChart(c);
      const val = chart?.data.datasets.find((d) => d.label.startsWith('validation'));
      return { state: tr?.dataset.state ?? null, progress: Number(tr?.dataset.progress ?? NaN), n: val ? val.data.length : 0 };
    }, jobId);
    samples.push(s);
    if (TERMINAL.has(s.state)) break;
    assert.ok(Date.now() - t0 < 150_000, `job ${jobId} not finished on the page: ${JSON.stringify(s)}`);
    await sleep(80);
  }
  timings.formJob = Date.now() - t0;
  const job = await get(`/v1/jobs/${jobId}`);
  assert.equal(job.state, 'succeeded', JSON.stringify(job.error));
  assert.equal(samples.at(-1).state, 'succeeded');
  assert.deepEqual(job.request.epochs, FORM_EPOCHS);
  assert.equal(job.request.model, 'fno');
  assert.equal(job.request.preset, 'small');
  // Live: the row went through running, and the curve grew point by point before the end.
  assert.ok(samples.some((s) => s.state === 'running'), `states seen: ${[...new Set(samples.map((s) => s.state))]}`);
  const growing = samples.filter((s) => s.n > 0 && s.n < FORM_EPOCHS);
  assert.ok(growing.length >= 2 && new Set(growing.map((s) => s.n)).size >= 2, `curve sizes seen: ${samples.map((s) => s.n)}`);
  for (let i = 1; i < samples.length; i++) assert.ok(samples[i].n >= samples[i - 1].n, 'the curve never shrinks');
  assert.equal(await page.evaluate(() => window.__sameDocument), true, 'the page was not reloaded');
  const streams = await page.evaluate(() => window.__streams);
  const stream = streams.find((s) => s.url.endsWith(`/v1/jobs/${jobId}/events`));
  assert.ok(stream && stream.events > FORM_EPOCHS, `event streams: ${JSON.stringify(streams)}`);

  // At the end the curve is the run's whole history.
  await page.waitForSelector('#job-detail[data-ended="succeeded"]');
  await page.waitForFunction((id) => document.querySelector(`#jobs-table tr[data-job-id="${id}"]`)?.dataset.progress === '1', jobId);
  ctx.run2 = await get(`/v1/runs/${job.result.trials[0].run_id}`);
  const hist = await lossHistory(ctx.run2.id);
  assert.equal(hist.val.length, FORM_EPOCHS);
  const chart = await chartData('#job-loss-chart');
  assertSeries(chart.datasets.find((d) => d.label === 'training').data, hist.train, 'live training loss');
  assertSeries(chart.datasets.find((d) => d.label === 'validation').data, hist.val, 'live validation loss');
  const trialRun = await page.textContent('#job-trials tbody tr td:nth-child(2)');
  assert.equal(trialRun.trim(), ctx.run2.id.slice(-8));
  await screenshot('jobs');
});

test('train form: "from model" fine-tunes a registered model with the normaliser choice', async () => {
  await show(`#/train?dataset=${ctx.dataset.id}`);
  await page.selectOption('#f-dataset_id', ctx.dataset.id);
  // Picking the model sets its response and kind and turns the kind off; the normaliser choice on.
  assert.equal(await page.isDisabled('#f-normalizer'), true, 'no normaliser choice without a model');
  await page.selectOption('#f-from_model', ctx.model.id);
  assert.equal(await page.isDisabled('#f-model'), true);
  assert.equal(await page.isDisabled('#f-normalizer'), false);
  assert.equal(await page.inputValue('#f-response'), ctx.model.response);
  assert.equal(await page.inputValue('#f-model'), ctx.model.kind);
  await page.selectOption('#f-normalizer', 'refit');
  await page.selectOption('#f-preset', 'small');
  await page.fill('#f-epochs', '2');
  await page.fill('#f-trials', '1');
  await screenshot('train-from-model');
  await markStale();
  await page.click('#train-form button[type=submit]');
  await page.waitForFunction(() => /^#\/jobs\/./.test(location.hash));
  const jobId = (await page.evaluate(() => location.hash)).split('/')[2];
  const job = await waitJob(jobId);
  assert.equal(job.state, 'succeeded', JSON.stringify(job.error));
  assert.equal(job.request.from_model, ctx.model.id);
  assert.equal(job.request.normalizer, 'refit');
  assert.equal(job.request.model ?? null, null, 'the kind is the parent\'s, not sent');
  const child = await get(`/v1/models/${job.result.trials[0].model_id}`);
  assert.deepEqual(child.metrics.from_model, { model_id: ctx.model.id, normalizer: 'refit' });
  assert.equal(child.kind, ctx.model.kind);
  const run = await get(`/v1/runs/${job.result.trials[0].run_id}`);
  assert.equal(run.params.from_model.model_id, ctx.model.id);

  // Back to a new model: the kind is sent again and the normaliser choice is off.
  await show(`#/train?dataset=${ctx.dataset.id}`);
  await page.selectOption('#f-from_model', ctx.model.id);
  await page.selectOption('#f-from_model', '');
  assert.equal(await page.isDisabled('#f-model'), false);
  assert.equal(await page.isDisabled('#f-normalizer'), true);
});

test('a running job: its run page polls the growing history; the cancel button stops it', async () => {
  const job = await post('/v1/jobs', { dataset_id: ctx.dataset.id, response: 'heave', model: 'fno', preset: 'small', epochs: 100_000 });
  assert.equal((await waitJob(job.id, { until: new Set(['running', ...TERMINAL]) })).state, 'running');
  let runs;
  for (let i = 0; i < 100 && !(runs = (await get(`/v1/runs?job_id=${job.id}`)).items).length; i++) await sleep(100);
  assert.equal(runs.length, 1);

  // The run page while the run is running: new epochs arrive (since_step polls), and what is drawn
  // is the API's history so far.
  await show(`#/runs/${runs[0].id}`);
  await page.waitForFunction(() => Number(document.getElementById('view').dataset.points) >= 2, null, { timeout: 60_000 });
  const n1 = Number(await page.getAttribute('#view', 'data-points'));
  await page.waitForFunction((n) => Number(document.getElementById('view').dataset.points) > n, n1, { timeout: 60_000 });
  const drawn = (await chartData('#run-loss-chart')).datasets.find((d) => d.label === 'validation').data;
  const hist = await lossHistory(runs[0].id);
  assert.ok(drawn.length > n1 && drawn.length <= hist.val.length);
  assertSeries(drawn, hist.val.slice(0, drawn.length), 'validation loss while running');
  assert.equal(await page.getAttribute('#view', 'data-final'), null, 'still polling');
  await screenshot('run-live');

  await show('#/jobs');
  const row = `#jobs-table tr[data-job-id="${job.id}"]`;
  await page.waitForSelector(`${row}[data-state="running"]`);
  await page.click(`${row} .col-actions button`);
  await page.waitForSelector(`${row}[data-state="cancelled"]`, { timeout: 60_000 });
  assert.equal((await get(`/v1/jobs/${job.id}`)).state, 'cancelled');
  // The ended stream stays closed (an EventSource left open reconnects and replays the job).
  await sleep(1500);
  const opened = (await page.evaluate(() => window.__streams)).filter((s) => s.url.endsWith(`/v1/jobs/${job.id}/events`));
  assert.equal(opened.length, 1, `streams opened for the cancelled job: ${opened.length}`);
  assert.equal(await page.getAttribute(row, 'data-state'), 'cancelled');
  assert.equal(await page.$(`${row} .col-actions button`), null, 'no cancel button on a finished job');
  const rows = await page.$$eval('#jobs-table tbody tr', (trs) => trs.map((tr) => [tr.dataset.jobId, tr.dataset.state]));
  const api = (await get('/v1/jobs')).items.map((j) => [j.id, j.state]);
  assert.deepEqual(rows, api, 'every row shows its job\'s state');
  await screenshot('jobs-cancelled');
});

test('compare: two runs\' validation curves, test metrics table and bars', async () => {
  // The runs list's filters are the API's.
  await show('#/runs');
  await page.selectOption('#f-state', 'cancelled');
  await markStale();
  await page.click('#runs-filter button[type=submit]');
  await page.waitForFunction(() => location.hash.includes('state=cancelled'));
  await page.waitForSelector('#view[data-ready="true"]');
  const cancelled = (await get('/v1/runs?state=cancelled')).items.map((r) => r.id);
  assert.equal(cancelled.length, 1);
  assert.deepEqual(await page.$$eval('#runs-table tbody tr', (trs) => trs.map((tr) => tr.dataset.runId)), cancelled);

  await show('#/runs');
  for (const r of [ctx.run1, ctx.run2]) await page.check(`#runs-table input[type=checkbox][value="${r.id}"]`);
  await screenshot('runs-selected');
  await markStale();
  await page.click('#compare-selected');
  await page.waitForFunction(() => location.hash.startsWith('#/compare?'));
  await page.waitForSelector('#view[data-ready="true"]');
  await page.waitForSelector('#compare-loss-chart');
  const runs = [ctx.run1, ctx.run2];
  const loss = await chartData('#compare-loss-chart');
  assert.equal(loss.datasets.length, 2);
  for (const r of runs) {
    const d = loss.datasets.find((x) => x.label.endsWith(r.id.slice(-8)));
    assert.ok(d, `a curve for run ${r.id}`);
    assertSeries(d.data, (await lossHistory(r.id)).val, `validation loss of ${r.id}`);
  }
  const rows = await page.$$eval('#compare-table tbody tr', (trs) => trs.map((tr) => tr.dataset.runId));
  assert.deepEqual([...rows].sort(), runs.map((r) => r.id).sort());
  const mse = await chartData('#compare-mse-chart');
  const l2 = await chartData('#compare-l2-chart');
  for (let i = 0; i < rows.length; i++) {
    const r = runs.find((x) => x.id === rows[i]);
    assert.ok(mse.labels[i].endsWith(r.id.slice(-8)));
    assert.equal(mse.datasets[0].data[i], r.test_metrics.test_mse);
    assert.equal(l2.datasets[0].data[i], r.test_metrics.test_rel_l2);
  }
  await screenshot('compare');
});

test('twin: a test record replayed through the platform stream draws its predictions against the truth', async () => {
  const platform = await post('/v1/platforms', { name: 'browser-twin', models: { heave: ctx.model.id } });
  await show('#/twin');
  const listed = await page.$$eval('#platforms-table tbody tr', (trs) => trs.map((tr) => tr.dataset.platformId));
  assert.deepEqual(listed, (await get('/v1/platforms')).items.map((p) => p.id));
  await show(`#/twin/${platform.id}`);
  const index = await page.inputValue('#twin-record');
  await page.selectOption('#twin-speed', '0');
  await page.click('#twin-start');
  // 40 updates of one second each: the window (200 s) is not yet full, the padding is calm water.
  await page.waitForFunction(() => Number(document.getElementById('view').dataset.streamed) >= 40, null, { timeout: 60_000 });
  await page.click('#twin-stop');
  const rec = await get(`/v1/datasets/${ctx.dataset.id}/records/${index}`);
  const eta = await chartData('#twin-eta');
  const heave = await chartData('#twin-heave');
  const streamed = heave.datasets[1].data.length;
  assert.ok(streamed >= 200 && streamed % 5 === 0, `${streamed} predicted points`);
  // The scrolling wave elevation and the truth are the record's samples at their times.
  assertSeries(eta.datasets[0].data, rec.eta.slice(0, streamed).map((y, k) => ({ x: k * 0.2, y })), 'eta', 1e-9);
  assertSeries(heave.datasets[0].data, rec.responses.heave.slice(0, streamed).map((y, k) => ({ x: k * 0.2, y })), 'true heave', 1e-9);
  // The last chunk's predictions are the model's own for the window that ends with it.
  const nt = ctx.model.nt;
  const window = Array.from({ length: nt }, (_, k) => k - nt + streamed).map((i) => (i < 0 ? 0 : rec.eta[i]));
  const own = await post(`/v1/models/${ctx.model.id}/predict`, { eta: window });
  const last = heave.datasets[1].data.slice(-5);
  own.prediction.slice(-5).forEach((y, k) => {
    assert.ok(Math.abs(last[k].y - y) <= 1e-4 * Math.max(1, Math.abs(y)), `predicted heave ${last[k].y} vs the model's ${y}`);
    assert.ok(Math.abs(last[k].x - (streamed - 5 + k) * 0.2) < 1e-9);
  });
  assert.equal((await chartData('#twin-heave')).scales.x.type, 'linear');
  await screenshot('twin-live');
  await call('DELETE', `/v1/platforms/${platform.id}`);
});

test('no uncaught errors in the page', () => {
  assert.deepEqual(pageErrors, []);
});
