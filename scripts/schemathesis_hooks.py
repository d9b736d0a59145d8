"""Schemathesis 4 hooks for scripts/schemathesis.sh: the checker signs in as an admin and keeps
signed in whatever its own requests do to accounts.

The run is free to rotate and revoke accounts, its own included (`POST /api/users/{name}/rotate`
on the checker's own name makes the old token stale at once, as it must). The hooks follow what
the server answered: a rotation of an account they hold replaces its token, an admin the run
creates becomes a spare, a revoked account is dropped. When no admin token is left, a new admin
is added with `kincal users add` on the server's database (KINCAL_BIN, ST_DB), as an operator
would on the machine.
"""

import os
import subprocess
from urllib.parse import unquote

import schemathesis

# Admin accounts the run holds a current token for: name -> token; CURRENT names the one in use.
ADMINS = {os.environ["ST_ADMIN"]: os.environ["ST_TOKEN"]}
CURRENT = [os.environ["ST_ADMIN"]]


def _fresh_admin():
    name = f"st-admin-{len(ADMINS)}-{os.getpid()}-{os.urandom(3).hex()}"
    out = subprocess.run(
        [os.environ["KINCAL_BIN"], "users", "add", name, "--role", "admin", "--db", os.environ["ST_DB"]],
        check=True, capture_output=True, text=True,
    )
    ADMINS[name] = out.stdout.strip().splitlines()[-1]
    return name


def _token():
    if CURRENT[0] not in ADMINS:
        CURRENT[0] = next(iter(ADMINS), None) or _fresh_admin()
    return ADMINS[CURRENT[0]]


@schemathesis.auth(refresh_interval=None)
class Admin:
    def get(self, case, context):
        return _token()

    def set(self, case, data, context):
        case.headers = case.headers or {}
        case.headers["Authorization"] = f"Bearer {data}"


def _json(response):
    try:
        return response.json()
    except ValueError:
        return None


@schemathesis.hook
def after_call(context, case, response):
    path, method, status = case.operation.path, case.method.upper(), response.status_code
    name = case.path_parameters.get("name") if case.path_parameters else None
    name = unquote(name) if isinstance(name, str) else name
    body = _json(response)
    if method == "POST" and path == "/api/users/{name}/rotate" and status == 200 and name in ADMINS:
        ADMINS[name] = body["token"]
    elif method == "POST" and path == "/api/users" and status == 201 and body.get("role") == "admin":
        ADMINS[body["name"]] = body["token"]
    elif method == "DELETE" and path == "/api/users/{name}" and status == 204:
        ADMINS.pop(name, None)
