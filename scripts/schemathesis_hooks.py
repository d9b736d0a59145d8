"""Schemathesis hooks for scripts/schemathesis.sh.

- A serializer for `text/csv` bodies (the dataset upload), which schemathesis 3 has none of.
  A string is sent as it is; anything else the negative phase generates (a number, a list,
  an object) as its JSON text, which the server must refuse as a CSV.
- Non-string path and query values (the objects and lists of the negative phase) are sent as
  their JSON text, percent-encoded in a path. Schemathesis 3.39 quotes only string path
  values and sends Python's `str()` of the others raw, so `{'?': 'null'}` cuts the path at
  the `?` and requests another route (405), and an empty list becomes an empty `?cursor=`,
  which on the wire is a valid empty string. Sent as JSON text they reach the parameter
  they were generated for, and the server must refuse them there.
"""

import json
from urllib.parse import quote_plus

import schemathesis


def _text(value):
    if isinstance(value, bytes):
        return value
    if isinstance(value, str):
        return value.encode("utf-8")
    return json.dumps(value).encode("utf-8")


@schemathesis.serializer("text/csv")
class CsvSerializer:
    def as_requests(self, context, value):
        return {"data": _text(value)}

    def as_werkzeug(self, context, value):
        return {"data": _text(value)}


def _jsonify(values, encode):
    if not values:
        return values
    return {
        k: encode(json.dumps(v)) if isinstance(v, (dict, list)) else v
        for k, v in values.items()
    }


@schemathesis.hook
def map_path_parameters(context, path_parameters):
    return _jsonify(path_parameters, quote_plus)


@schemathesis.hook
def map_query(context, query):
    return _jsonify(query, lambda s: s)
