// Log-in overlay, first-run password change, user box, log-out.
import { api, auth } from './api.js';

const $ = (id) => document.getElementById(id);

export function initAuth(onReady) {
  const overlay = $('login');
  const showLogin = () => {
    overlay.hidden = false;
    $('login-form').hidden = false;
    $('password-form').hidden = true;
    $('user-box').hidden = true;
  };
  const ready = (me) => {
    overlay.hidden = true;
    $('user-box').hidden = false;
    $('user-name').textContent = me.username;
    $('user-role').textContent = me.role === 'viewer' ? 'viewer · view only' : me.role;
    document.body.dataset.role = me.role;
    onReady(me);
  };
  const askPassword = () => {
    $('login-form').hidden = true;
    $('password-form').hidden = false;
    $('pw-old').focus();
  };
  auth.onUnauthorized(() => { auth.set(''); showLogin(); });

  $('login-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    $('login-error').textContent = '';
    try {
      const t = await api('POST', '/auth/login', { username: $('login-user').value, password: $('login-pass').value });
      auth.set(t.access_token);
      if (t.must_change_password) { $('pw-old').value = $('login-pass').value; askPassword(); return; }
      ready(t);
    } catch (err) {
      $('login-error').textContent = err.body?.message || err.message;
    }
  });
  $('password-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    $('pw-error').textContent = '';
    try {
      ready(await api('POST', '/auth/password', { old_password: $('pw-old').value, new_password: $('pw-new').value }));
    } catch (err) {
      const d = err.body?.detail;
      $('pw-error').textContent = Array.isArray(d) ? d.map((x) => `${x.loc.at(-1)}: ${x.msg}`).join('; ') : (err.body?.message || err.message);
    }
  });
  $('logout').addEventListener('click', async () => {
    try { await api('POST', '/auth/logout'); } catch { /* token already gone */ }
    auth.set('');
    location.reload();
  });

  if (!auth.token) { showLogin(); return; }
  api('GET', '/auth/me').then((me) => (me.must_change_password ? (overlay.hidden = false, askPassword()) : ready(me)))
    .catch(() => { auth.set(''); showLogin(); });
}
