// Every error reaches the operator: a toast with the server's message and the field at fault.
const box = () => document.getElementById('toasts');

export function describe(err) {
  if (!err) return 'unknown error';
  if (typeof err === 'string') return err;
  if (err.body) {
    const b = err.body;
    const head = (b.field || '').split(/[.[]/)[0];
    const named = (m) => (b.field && !m.includes(head) ? `${b.field}: ${m}` : m);
    if (b.message && !(Array.isArray(b.detail) && b.detail.length > 1)) return named(b.message);
    if (Array.isArray(b.detail) && b.detail.length) {
      return b.detail.slice(0, 4).map((d) => {
        const loc = (d.loc || []).filter((x) => x !== 'body').join('.');
        return loc ? `${loc}: ${d.msg}` : d.msg;
      }).join('\n');
    }
    if (b.message) return named(b.message);
    if (typeof b.detail === 'string') return b.detail;
  }
  return err.message || String(err);
}

export function showError(title, err) {
  toast(title, describe(err), 'error', 12000);
  console.warn(title, err);
}

export function showInfo(title, text = '') {
  toast(title, text, 'info', 4000);
}

// an action that succeeds clears its earlier failure: no stale red boxes
export function clearErrors(title) {
  [...box().querySelectorAll('.toast.error')].filter((t) => t.dataset.title === title).forEach((t) => t.remove());
}

function toast(title, text, kind, ms) {
  clearErrors(title);
  const el = document.createElement('div');
  el.dataset.title = title;
  el.className = `toast ${kind}`;
  el.setAttribute('role', kind === 'error' ? 'alert' : 'status');
  const b = document.createElement('b');
  b.textContent = title;
  const p = document.createElement('div');
  p.style.whiteSpace = 'pre-line';
  p.textContent = text;
  el.append(b, p);
  el.addEventListener('click', () => el.remove());
  box().append(el);
  while (box().children.length > 5) box().firstChild.remove();
  setTimeout(() => el.remove(), ms);
}

window.addEventListener('unhandledrejection', (e) => showError('Unexpected error', e.reason));
