// The dashboard's shell: hash routing (#/view/id?query), the API-token field, and the footer's
// server version. Each view module exports render(main, {id, query}) and may return a cleanup
// function (closing event streams, stopping polls) that runs when the user leaves the view.

import { api, getToken, setToken } from './api.js';
import { clear, h, plural } from './ui.js';
import * as datasets from './views/datasets.js';
import * as jobs from './views/jobs.js';
import * as train from './views/train.js';
import * as runs from './views/runs.js';
import * as models from './views/models.js';
import * as compare from './views/compare.js';
import * as twin from './views/twin.js';

const VIEWS = { datasets, jobs, train, runs, models, compare, twin };

let cleanup = null;
let generation = 0;

function parseHash() {
  const raw = location.hash.replace(/^#\/?/, '');
  const [path, qs = ''] = raw.split('?');
  const [name = '', ...rest] = path.split('/').filter(Boolean);
  return { name: VIEWS[name] ? name : 'datasets', id: rest.length ? decodeURIComponent(rest.join('/')) : null, query: new URLSearchParams(qs) };
}

async function route() {
  const { name, id, query } = parseHash();
  if (cleanup) {
    try {
      cleanup();
    } catch (e) {
      console.error(e);
    }
    cleanup = null;
  }
  const mine = ++generation;
  for (const a of document.querySelectorAll('#nav a')) a.classList.toggle('active', a.dataset.view === name);
  const main = document.getElementById('view');
  clear(main);
  // The previous view's state marks (data-final, data-predicted, ...) go with it.
  for (const k of Object.keys(main.dataset)) delete main.dataset[k];
  main.dataset.view = name;
  main.dataset.ready = 'false';
  try {
    const c = await VIEWS[name].render(main, { id, query });
    if (mine !== generation) {
      if (typeof c === 'function') c();
      return;
    }
    cleanup = typeof c === 'function' ? c : null;
  } catch (e) {
    console.error(e);
    if (mine === generation) clear(main, h('div.error', { role: 'alert' }, h('strong', {}, e.status ? `${e.status} ${e.code}` : 'error'), ': ', e.message));
  }
  if (mine === generation) main.dataset.ready = 'true';
}

function initToken() {
  const form = document.getElementById('token-form');
  const input = document.getElementById('token-input');
  const state = document.getElementById('token-state');
  const show = () => {
    state.textContent = getToken() ? 'saved' : 'none';
  };
  input.value = getToken();
  show();
  form.addEventListener('submit', (ev) => {
    ev.preventDefault();
    setToken(input.value);
    input.value = getToken();
    show();
  });
}

async function initFooter() {
  try {
    const v = await api('/v1/version');
    clear(
      document.getElementById('footer'),
      `seakeep ${v.seakeep} (${v.git_revision}), libtorch ${v.libtorch}, ${plural(v.workers, 'worker')} × ${plural(v.threads, 'thread')} · `,
      h('a', { href: '/docs' }, 'API reference'),
    );
  } catch {
    /* the footer is informative only */
  }
}

initToken();
initFooter();
window.addEventListener('hashchange', route);
route();
