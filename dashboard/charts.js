// Chart.js (vendored UMD build, window.Chart) configured once for the dashboard: loss curves on a
// log scale, time series against t in seconds, the sea-state bubble chart and metric bars. Every
// chart holds exactly the numbers the API returned (no decimation, no smoothing), so what is drawn
// can be checked against the API.

const Chart = globalThis.Chart;

export const PALETTE = ['#1f6fb2', '#d9730d', '#2e9e5b', '#b03a48', '#7b4fb3', '#8c6d1f', '#1aa3a3', '#c2549b', '#5a6b7a'];

Chart.defaults.animation = false;
Chart.defaults.font.family = getComputedStyle(document.documentElement).getPropertyValue('--font') || 'system-ui';
Chart.defaults.font.size = 12;
Chart.defaults.color = '#333';
Chart.defaults.maintainAspectRatio = false;
Chart.defaults.plugins.legend.labels.boxHeight = 3;
Chart.defaults.plugins.legend.labels.boxWidth = 28;

function axis(title, extra = {}) {
  return { title: { display: true, text: title }, ...extra };
}

// Log axes: a label at 1, 2 and 5 of each decade (Chart.js would skip some of them).
const LOG_TICKS = {
  autoSkip: false,
  callback: (v) => {
    const m = v / 10 ** Math.floor(Math.log10(v) + 1e-9);
    return [1, 2, 5].some((k) => Math.abs(m - k) < 1e-6) ? Number(v.toPrecision(3)).toString() : '';
  },
};

function make(canvas, config) {
  Chart.getChart(canvas)?.destroy();
  return new Chart(canvas, config);
}

/** Empty loss chart: epochs on x, loss on a log y axis; add series with lossSeries(). */
export function lossChart(canvas, { title, series = [] } = {}) {
  return make(canvas, {
    type: 'line',
    data: { datasets: series },
    options: {
      parsing: false,
      normalized: true,
      interaction: { mode: 'nearest', intersect: false },
      plugins: { title: { display: Boolean(title), text: title }, legend: { position: 'bottom' } },
      scales: {
        x: axis('epoch', { type: 'linear', ticks: { precision: 0 } }),
        y: axis('loss (normalised MSE, log scale)', { type: 'logarithmic', ticks: LOG_TICKS }),
      },
    },
  });
}

export function lossSeries(label, color, { dashed = false, points = [] } = {}) {
  return {
    label,
    data: points,
    borderColor: color,
    backgroundColor: color,
    borderWidth: 2,
    borderDash: dashed ? [6, 4] : [],
    pointRadius: 2,
    tension: 0,
  };
}

/** Lines against t (s): series [{label, t, y, color}]. */
export function timeChart(canvas, { title, yTitle, series }) {
  return make(canvas, {
    type: 'line',
    data: {
      datasets: series.map((s, i) => ({
        label: s.label,
        data: s.y.map((y, k) => ({ x: s.t[k], y })),
        borderColor: s.color ?? PALETTE[i],
        backgroundColor: s.color ?? PALETTE[i],
        borderWidth: s.width ?? 1.5,
        borderDash: s.dashed ? [5, 3] : [],
        pointRadius: 0,
        tension: 0,
      })),
    },
    options: {
      parsing: false,
      normalized: true,
      interaction: { mode: 'index', intersect: false },
      plugins: { title: { display: Boolean(title), text: title }, legend: { position: 'bottom' } },
      scales: { x: axis('t (s)', { type: 'linear' }), y: axis(yTitle) },
    },
  });
}

/** Hs (m) against Tz (s), one bubble per sea state, its area proportional to the record count. */
export function seaStateChart(canvas, seaStates) {
  const max = Math.max(1, ...seaStates.map((s) => s.count));
  return make(canvas, {
    type: 'bubble',
    data: {
      datasets: [
        {
          label: 'records per sea state',
          data: seaStates.map((s) => ({ x: s.tz, y: s.hs, r: 4 + 18 * Math.sqrt(s.count / max), count: s.count })),
          backgroundColor: 'rgba(31, 111, 178, 0.45)',
          borderColor: '#1f6fb2',
        },
      ],
    },
    options: {
      // Parsed (not parsing: false): the bubble controller reads r from the data while parsing.
      plugins: {
        legend: { display: false },
        tooltip: {
          callbacks: { label: (c) => `Hs ${c.raw.y} m, Tz ${c.raw.x} s: ${c.raw.count} records` },
        },
      },
      scales: {
        x: axis('Tz, zero-crossing period (s)', { type: 'linear', grace: '10%' }),
        y: axis('Hs, significant wave height (m)', { type: 'linear', grace: '10%' }),
      },
    },
  });
}

/** Bars: one per label, one dataset per metric [{label, values}]. */
export function barChart(canvas, { labels, datasets, yTitle, log = false }) {
  return make(canvas, {
    type: 'bar',
    data: {
      labels,
      datasets: datasets.map((d, i) => ({ label: d.label, data: d.values, backgroundColor: d.color ?? PALETTE[i] })),
    },
    options: {
      plugins: { legend: { position: 'bottom' } },
      scales: { x: axis('run'), y: axis(yTitle, log ? { type: 'logarithmic', ticks: LOG_TICKS } : { beginAtZero: true }) },
    },
  });
}
