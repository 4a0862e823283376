// A job's server-sent event stream (GET /v1/jobs/{id}/events: events state, progress,
// cancel_requested), replayed from the start and followed until the job ends. The stream is closed
// at the terminal state: EventSource would otherwise reconnect when the server ends the response.

export const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);

/**
 * followJob(id, {onState, onProgress, onCancelRequested, onEnd}) -> close().
 * onState(data) gets {state, attempt?, ...}; onProgress(data) the progress payload as the worker
 * wrote it (train: epoch, trial, run_id, train_loss, val_loss, lr, progress; generate:
 * records_done, records_total); onEnd(state) runs once, at the terminal state.
 */
export function followJob(id, { onState, onProgress, onCancelRequested, onEnd } = {}) {
  const es = new EventSource(`/v1/jobs/${encodeURIComponent(id)}/events`);
  let ended = false;
  const parse = (ev) => {
    try {
      return JSON.parse(ev.data);
    } catch {
      return {};
    }
  };
  es.addEventListener('state', (ev) => {
    const d = parse(ev);
    onState?.(d);
    if (TERMINAL.has(d.state) && !ended) {
      ended = true;
      es.close();
      onEnd?.(d.state);
    }
  });
  es.addEventListener('progress', (ev) => onProgress?.(parse(ev)));
  es.addEventListener('cancel_requested', (ev) => onCancelRequested?.(parse(ev)));
  return () => {
    ended = true;
    es.close();
  };
}
