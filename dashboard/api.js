// The JSON API as the page sees it: one fetch wrapper that adds the bearer token to every request that
// changes state (the server checks it on everything but GET), and turns the API's error body
// {"error": {"code", "message"}} into an ApiError the views show as it is.

const TOKEN_KEY = 'seakeep.apiToken';

export function getToken() {
  try {
    return localStorage.getItem(TOKEN_KEY) ?? '';
  } catch {
    return '';
  }
}

export function setToken(token) {
  const t = token.trim();
  if (t) localStorage.setItem(TOKEN_KEY, t);
  else localStorage.removeItem(TOKEN_KEY);
}

export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

/** GET (default) or another method with an optional JSON body; resolves to the parsed JSON. */
export async function api(path, { method = 'GET', body } = {}) {
  const headers = { accept: 'application/json' };
  if (body !== undefined) headers['content-type'] = 'application/json';
  if (method !== 'GET') {
    const token = getToken();
    if (token) headers.authorization = `Bearer ${token}`;
  }
  let res;
  try {
    res = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (e) {
    throw new ApiError(0, 'network', `the server did not answer (${e.message})`);
  }
  const text = await res.text();
  let json = null;
  try {
    json = text ? JSON.parse(text) : null;
  } catch {
    json = null;
  }
  if (!res.ok) {
    const err = json && json.error;
    throw new ApiError(
      res.status,
      (err && err.code) || 'error',
      (err && err.message) || text || res.statusText,
    );
  }
  return json;
}

/** Builds `path?k=v&...` from the entries whose value is set. */
export function withQuery(path, params) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) {
    if (v !== undefined && v !== null && v !== '') q.set(k, String(v));
  }
  const s = q.toString();
  return s ? `${path}?${s}` : path;
}

/**
 * Every item of a cursor-paged list, newest first, up to `max`, following next_cursor with
 * `before=`. No `limit=` is sent, so pages come at the server's default size: servers built before
 * the PageQuery fix answered 400 to any `limit` on GET /v1/jobs and /v1/models.
 */
export async function listAll(path, params = {}, max = 200) {
  const items = [];
  let before;
  for (;;) {
    const page = await api(withQuery(path, { ...params, before }));
    items.push(...page.items);
    if (!page.next_cursor || items.length >= max) return { items: items.slice(0, max), more: Boolean(page.next_cursor) };
    before = page.next_cursor;
  }
}
