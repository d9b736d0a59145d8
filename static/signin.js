// Sign-in: the API token, kept in sessionStorage (this tab only) and sent on every request
// (api.js). A 401 from any call opens the box again with the server's message.

import { getToken, setToken } from './api.js';
import { $ } from './state.js';

function render(message) {
  const signed = Boolean(getToken());
  $('signin-form').hidden = signed && !message;
  $('signed-in').hidden = !signed || Boolean(message);
  $('signin-msg').textContent = message || '';
  $('signin-msg').hidden = !message;
}

export function setupSignin() {
  $('signin-form').addEventListener('submit', (e) => {
    e.preventDefault();
    const t = $('token-input').value.trim();
    if (!t) return;
    setToken(t);
    $('token-input').value = '';
    render('');
  });
  $('sign-out').addEventListener('click', () => {
    setToken('');
    render('');
  });
  window.addEventListener('kincal:unauthorized', (e) => {
    setToken('');
    render(`${e.detail}: sign in with an API token`);
    $('token-input').focus();
  });
  render('');
}
