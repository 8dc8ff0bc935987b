// HTTP client for /api/v1 with the bearer token; non-2xx answers throw ApiError.
export class ApiError extends Error {
  constructor(status, body) {
    super(body?.message || `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

let token = sessionStorage.getItem('ecoswarm.token') || '';
let onUnauthorized = () => {};

export const auth = {
  get token() { return token; },
  set(t) { token = t || ''; t ? sessionStorage.setItem('ecoswarm.token', t) : sessionStorage.removeItem('ecoswarm.token'); },
  onUnauthorized(fn) { onUnauthorized = fn; },
};

export async function api(method, path, body, { raw = false } = {}) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  let res;
  try {
    res = await fetch(`/api/v1${path}`, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (e) {
    throw new ApiError(0, { message: `the GCS server is unreachable (${e.message})` });
  }
  if (!res.ok) {
    let data;
    try { data = await res.json(); } catch { data = { message: await res.text().catch(() => '') || res.statusText }; }
    if (res.status === 401) onUnauthorized(data);
    throw new ApiError(res.status, data);
  }
  if (raw) return res;
  if (res.status === 204) return null;
  return res.json();
}

export async function download(path, fallbackName) {
  const res = await api('GET', path, undefined, { raw: true });
  const cd = res.headers.get('content-disposition') || '';
  const m = /filename="?([^";]+)"?/.exec(cd);
  const blob = await res.blob();
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = m ? m[1] : fallbackName;
  document.body.append(a);
  a.click();
  setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
}
