// The training form: POST /v1/jobs with a dataset, a response, one of the ten model kinds, a preset
// and a budget, or a registered model to fine-tune ("from model", its normaliser kept or refitted; the
// kind is then the model's own). The form does no validation of its own (novalidate): the API judges
// the request and its error message is shown as it is. On success the page follows the new job.

import { api, listAll } from '../api.js';
import { clear, errorBox, field, h, hideError, KINDS, PRESETS, RESPONSES, section, select, showError } from '../ui.js';

export async function render(main, { query }) {
  const [page, models] = await Promise.all([listAll('/v1/datasets'), listAll('/v1/models')]);
  const ready = page.items.filter((d) => d.status === 'ready');
  const wanted = query.get('dataset');
  const datasetSel = select(
    'dataset_id',
    ready.map((d) => [d.id, `${d.name} (${d.summary?.n ?? '?'} records, ${d.id.slice(-8)})`]),
    wanted ?? ready[0]?.id,
  );
  const responseSel = select('response', RESPONSES, 'heave');
  const syncResponses = () => {
    const ds = ready.find((d) => d.id === datasetSel.value);
    const have = new Set(ds?.summary?.responses ?? RESPONSES);
    for (const o of responseSel.options) o.disabled = !have.has(o.value);
    if (responseSel.selectedOptions[0]?.disabled) responseSel.value = [...have][0];
  };
  datasetSel.addEventListener('change', syncResponses);
  syncResponses();

  // Fine-tuning: the parent decides the kind (and its response is the one to train), so the kind
  // select is off and the normaliser choice on while a model is picked.
  const kindSel = select('model', KINDS, 'fno');
  const fromSel = select(
    'from_model',
    [['', 'none: train a new model'], ...models.items.map((m) => [m.id, `${m.name} (${m.kind}, ${m.response}, ${m.id.slice(-8)})`])],
    query.get('from_model') ?? '',
  );
  const normSel = select('normalizer', [['keep', 'keep the model\'s'], ['refit', 'refit on this dataset']], 'keep');
  const syncFrom = () => {
    const parent = models.items.find((m) => m.id === fromSel.value);
    kindSel.disabled = Boolean(parent);
    normSel.disabled = !parent;
    if (parent) {
      kindSel.value = parent.kind;
      responseSel.value = parent.response;
    }
  };
  fromSel.addEventListener('change', syncFrom);
  syncFrom();

  const errBox = errorBox('train-error');
  const submit = h('button.primary', { type: 'submit' }, 'Start training');
  const number = (name, attrs = {}) => h('input', { name, id: `f-${name}`, type: 'number', step: 'any', ...attrs });
  const form = h(
    'form#train-form.form',
    { novalidate: true },
    field('dataset', datasetSel, ready.length ? null : 'no ready dataset yet: generate one on the Datasets page'),
    field('response', responseSel),
    field('from model', fromSel, 'fine-tune a registered model on this dataset: its kind and weights, new records'),
    field('normaliser', normSel, 'with a model to fine-tune: keep its normaliser, or refit one on this dataset'),
    field('model kind', kindSel),
    field('preset', select('preset', PRESETS, 'small'), 'paper: the paper\'s hyperparameters; small: a fast network for trying things'),
    field('epochs', number('epochs', { value: '20', step: '1' })),
    field('trials', number('trials', { value: '1', step: '1' }), 'independent trainings with different seeds'),
    h(
      'details',
      {},
      h('summary', {}, 'more options'),
      field('batch size', number('batch_size', { step: '1', placeholder: 'preset' })),
      field('learning rate', number('learning_rate', { placeholder: 'preset' })),
      field('patience', number('patience', { step: '1', placeholder: 'none' }), 'epochs without validation improvement before stopping early'),
      field('seed', number('seed', { step: '1', placeholder: '0' })),
      field('name', h('input', { name: 'name', id: 'f-name', type: 'text', placeholder: 'optional' })),
    ),
    h('div.toolbar', {}, submit),
    errBox,
  );
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    hideError(errBox);
    submit.disabled = true;
    try {
      const job = await api('/v1/jobs', { method: 'POST', body: trainBody(new FormData(form)) });
      location.hash = `#/jobs/${job.id}`;
    } catch (e) {
      showError(errBox, e);
    } finally {
      submit.disabled = false;
    }
  });
  clear(main, section('Train a model', form));
}

/** The TrainRequest: empty fields are left out (the preset decides), numbers go as typed. Disabled
 * selects are not in the form data: a fine-tuning sends from_model and normalizer, not model. */
function trainBody(fd) {
  const body = {
    dataset_id: fd.get('dataset_id') ?? '',
    response: fd.get('response'),
    preset: fd.get('preset'),
  };
  const model = fd.get('model');
  if (model) body.model = model;
  const from = String(fd.get('from_model') ?? '');
  if (from) {
    body.from_model = from;
    body.normalizer = fd.get('normalizer');
  }
  for (const k of ['epochs', 'trials', 'batch_size', 'learning_rate', 'patience', 'seed']) {
    const v = String(fd.get(k) ?? '').trim();
    if (v !== '') body[k] = Number(v);
  }
  const name = String(fd.get('name') ?? '').trim();
  if (name) body.name = name;
  return body;
}
