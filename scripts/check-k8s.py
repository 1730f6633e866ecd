#!/usr/bin/python3
"""Checks Kubernetes manifests offline against the API's own schema.

Every object is walked against the typed models of the Kubernetes Python
client (Debian python3-kubernetes, generated from the API's OpenAPI
definition): each field name must exist in its type, each value must have
the field's type (object, list, map, string, integer, boolean), the
required fields must be there, and a few rules the API server enforces are
checked too (a selector that matches the template's labels, probes and
ports that name a declared container port, a StatefulSet's serviceName
naming a headless Service in the same files). What needs a cluster
(admission, defaults, scheduling) is not checked.

  scripts/check-k8s.py deploy/k8s/*.yaml
"""
import re
import sys

import yaml

try:
    import kubernetes.client as k8s
except ImportError:
    sys.exit("check-k8s: needs python3-kubernetes (scripts/install-deps.sh)")

KINDS = {
    ("v1", "ConfigMap"): "V1ConfigMap",
    ("v1", "Service"): "V1Service",
    ("apps/v1", "Deployment"): "V1Deployment",
    ("apps/v1", "StatefulSet"): "V1StatefulSet",
}
# Types the generated client leaves as plain values.
SCALARS = {"str": str, "int": int, "bool": bool, "float": (int, float), "object": object}
errors = []


def error(where, message):
    errors.append(f"{where}: {message}")


def check(value, type_name, where):
    if type_name.startswith("list["):
        if not isinstance(value, list):
            return error(where, f"expected a list, got {type(value).__name__}")
        for i, item in enumerate(value):
            check(item, type_name[5:-1], f"{where}[{i}]")
        return
    if type_name.startswith("dict("):
        if not isinstance(value, dict):
            return error(where, f"expected a map, got {type(value).__name__}")
        inner = re.match(r"dict\(str, (.*)\)", type_name).group(1)
        for k, v in value.items():
            check(v, inner, f"{where}.{k}")
        return
    if type_name in SCALARS:
        if type_name == "str" and isinstance(value, (bool, int, float)):
            return error(where, f"expected a string, got {value!r} (quote it)")
        if type_name == "int" and isinstance(value, bool):
            return error(where, f"expected an integer, got {value!r}")
        if not isinstance(value, SCALARS[type_name]):
            return error(where, f"expected {type_name}, got {type(value).__name__}")
        return
    model = getattr(k8s, type_name, None)
    if model is None:
        return error(where, f"unknown type {type_name}")
    if type_name in ("V1IntOrString",) or not hasattr(model, "attribute_map"):
        return
    if not isinstance(value, dict):
        return error(where, f"expected an object ({type_name}), got {type(value).__name__}")
    by_json = {j: p for p, j in model.attribute_map.items()}
    for key, v in value.items():
        if key not in by_json:
            error(where, f"unknown field '{key}' in {type_name}")
            continue
        check(v, model.openapi_types[by_json[key]], f"{where}.{key}")
    # Required fields: the generated constructor raises on a missing one.
    for python_name, json_name in model.attribute_map.items():
        if json_name in value:
            continue
        try:
            model(**{p: value.get(j) for p, j in model.attribute_map.items() if j in value},
                  local_vars_configuration=k8s.Configuration())
        except ValueError as e:
            return error(where, f"{type_name}: {e}")
        break


def check_workload(doc, where, services):
    spec = doc.get("spec", {})
    template = spec.get("template", {})
    labels = template.get("metadata", {}).get("labels", {})
    wanted = spec.get("selector", {}).get("matchLabels", {})
    if any(labels.get(k) != v for k, v in wanted.items()):
        error(where, f"selector {wanted} does not match the template's labels {labels}")
    for c in template.get("spec", {}).get("containers", []):
        ports = {p.get("name") for p in c.get("ports", [])} | {p.get("containerPort") for p in c.get("ports", [])}
        for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
            port = c.get(probe, {}).get("httpGet", {}).get("port")
            if port is not None and port not in ports:
                error(where, f"container {c.get('name')}: {probe} port {port} is not a declared port")
        if c.get("imagePullPolicy") not in ("IfNotPresent", "Never"):
            error(where, f"container {c.get('name')}: imagePullPolicy {c.get('imagePullPolicy')}")
    if doc["kind"] == "StatefulSet":
        name = spec.get("serviceName")
        svc = services.get(name)
        if svc is None:
            error(where, f"serviceName '{name}' names no Service in these files")
        elif svc.get("spec", {}).get("clusterIP") != "None":
            error(where, f"serviceName '{name}' is not a headless Service (clusterIP: None)")


def main(paths):
    docs = []
    for path in paths:
        with open(path) as f:
            for i, doc in enumerate(yaml.safe_load_all(f)):
                if doc:
                    docs.append((f"{path}#{i}", doc))
    services = {d["metadata"]["name"]: d for _, d in docs if d.get("kind") == "Service"}
    for where, doc in docs:
        kind = (doc.get("apiVersion"), doc.get("kind"))
        if kind not in KINDS:
            error(where, f"apiVersion/kind {kind} not known to this check")
            continue
        check(doc, KINDS[kind], f"{where} {doc['kind']}/{doc.get('metadata', {}).get('name')}")
        if doc["kind"] in ("Deployment", "StatefulSet"):
            check_workload(doc, where, services)
    for e in errors:
        print("check-k8s:", e, file=sys.stderr)
    if errors:
        return 1
    print(f"check-k8s: {len(docs)} objects in {len(paths)} files match the Kubernetes API schema "
          f"(python3-kubernetes {k8s.__version__ if hasattr(k8s, '__version__') else ''})".rstrip())
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: check-k8s.py MANIFEST.yaml...")
    sys.exit(main(sys.argv[1:]))
