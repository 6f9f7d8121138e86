"""Offline validation of the Kubernetes manifests in deploy/ (`cargo xtask deploy-check` runs it).

- Agones kinds (Fleet, FleetAutoscaler, GameServer, GameServerSet, ...) against the
  openAPIV3Schema of their CustomResourceDefinition in the Agones snapshot's crds.yaml, with
  `kubectl --validate=strict` semantics: an unknown field is an error unless the schema keeps
  unknown fields (x-kubernetes-preserve-unknown-fields); int-or-string and nullable as Kubernetes
  reads them.
- GameServerAllocation (served by the Agones API server, not a CRD) against a schema derived
  from allocation.swagger.json's GameServerSelector, Priority, CounterAction, ListAction and
  MetaPatch, with the Kubernetes spelling: int64 fields are integers, gameServerState is
  Ready/Allocated, the selectors field is `selectors`.
- Core kinds (Service, ...) with kubernetes-validate (PyPI; ships the Kubernetes JSON schemas),
  strict; the Fleet's pod template is validated the same way, as a PodTemplate.
- PodMonitor (Prometheus Operator): its CRD is not in any offline source here, so only its
  shape is checked (a hand-written schema of the fields deploy/ uses, strict).
- Cross-references: the autoscaler's fleetName, the List and Counter the allocation and the
  fleet's priorities name, and the Service/PodMonitor selectors, match the Fleet.

Exit status 1 and one line per problem when anything fails.
"""

import argparse
import copy
import json
import os
import sys

import jsonschema
import kubernetes_validate
import yaml

K8S_VERSION = "1.33"


def load_docs(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def strict(schema):
    """A CRD structural schema as JSON Schema with kubectl's strict field validation."""
    s = copy.deepcopy(schema)

    def walk(node):
        if not isinstance(node, dict):
            return node
        for key in ("properties", "patternProperties"):
            if key in node:
                node[key] = {k: walk(v) for k, v in node[key].items()}
        for key in ("items", "additionalProperties", "not"):
            if isinstance(node.get(key), dict):
                node[key] = walk(node[key])
        for key in ("allOf", "anyOf", "oneOf"):
            if key in node:
                node[key] = [walk(v) for v in node[key]]
        if node.get("x-kubernetes-int-or-string"):
            node.pop("type", None)
            node["anyOf"] = [{"type": "integer"}, {"type": "string"}]
        if node.get("nullable") and "type" in node:
            t = node["type"]
            node["type"] = [t, "null"] if isinstance(t, str) else list(t) + ["null"]
        if node.get("nullable") and "enum" in node:
            node["enum"] = list(node["enum"]) + [None]
        preserve = node.get("x-kubernetes-preserve-unknown-fields")
        if (
            node.get("type") in ("object", ["object", "null"])
            and "properties" in node
            and "additionalProperties" not in node
            and not preserve
        ):
            node["additionalProperties"] = False
        # `format` is not enforced by the API server for unknown formats; leave it out.
        node.pop("format", None)
        return node

    return walk(s)


def crd_schemas(crds_path):
    """(group/version, kind) -> strict JSON Schema of every served version."""
    out = {}
    for crd in load_docs(crds_path):
        if crd.get("kind") != "CustomResourceDefinition":
            continue
        group = crd["spec"]["group"]
        kind = crd["spec"]["names"]["kind"]
        for v in crd["spec"]["versions"]:
            schema = v.get("schema", {}).get("openAPIV3Schema")
            if schema and v.get("served", True):
                schema = strict(schema)
                # apiVersion/kind/metadata are the API server's, not the schema's.
                schema.setdefault("properties", {})
                schema["properties"]["apiVersion"] = {"const": f"{group}/{v['name']}"}
                schema["properties"]["kind"] = {"const": kind}
                schema["properties"]["metadata"] = {"type": "object"}
                schema["required"] = sorted(
                    set(schema.get("required", [])) | {"apiVersion", "kind", "metadata"}
                )
                out[(f"{group}/{v['name']}", kind)] = schema
    return out


def allocation_schema(swagger_path):
    """GameServerAllocation's schema from the Allocator Service's swagger definitions."""
    with open(swagger_path) as f:
        defs = json.load(f)["definitions"]
    renames = {"READY": "Ready", "ALLOCATED": "Allocated"}

    def resolve(node):
        if isinstance(node, dict):
            if "$ref" in node:
                return resolve(defs[node["$ref"].split("/")[-1]])
            node = {k: resolve(v) for k, v in node.items() if k not in ("title", "description", "default")}
            if node.get("type") == "string" and node.get("format") == "int64":
                node = {"type": "integer"}
            if "enum" in node:
                node["enum"] = [renames.get(e, e) for e in node["enum"]]
            if node.get("type") == "object" and "properties" in node:
                node["additionalProperties"] = False
            node.pop("format", None)
            return node
        if isinstance(node, list):
            return [resolve(v) for v in node]
        return node

    selector = resolve(defs["allocationGameServerSelector"])
    request = resolve(defs["allocationAllocationRequest"])["properties"]
    spec = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "selectors": {"type": "array", "items": selector},
            "required": selector,
            "preferred": {"type": "array", "items": selector},
            "scheduling": {"enum": ["Packed", "Distributed"]},
            "priorities": request["priorities"],
            "counters": request["counters"],
            "lists": request["lists"],
            "metadata": request["metadata"],
        },
    }
    return {
        "type": "object",
        "additionalProperties": False,
        "required": ["apiVersion", "kind", "spec"],
        "properties": {
            "apiVersion": {"const": "allocation.agones.dev/v1"},
            "kind": {"const": "GameServerAllocation"},
            "metadata": {"type": "object"},
            "spec": spec,
        },
    }


# The Prometheus Operator's CRD is not available offline: the fields deploy/ uses, strict.
PODMONITOR_SCHEMA = {
    "type": "object",
    "additionalProperties": False,
    "required": ["apiVersion", "kind", "metadata", "spec"],
    "properties": {
        "apiVersion": {"const": "monitoring.coreos.com/v1"},
        "kind": {"const": "PodMonitor"},
        "metadata": {"type": "object", "required": ["name"]},
        "spec": {
            "type": "object",
            "additionalProperties": False,
            "required": ["selector", "podMetricsEndpoints"],
            "properties": {
                "selector": {
                    "type": "object",
                    "additionalProperties": False,
                    "properties": {
                        "matchLabels": {"type": "object", "additionalProperties": {"type": "string"}}
                    },
                },
                "namespaceSelector": {"type": "object"},
                "podMetricsEndpoints": {
                    "type": "array",
                    "minItems": 1,
                    "items": {
                        "type": "object",
                        "additionalProperties": False,
                        "properties": {
                            "port": {"type": "string"},
                            "path": {"type": "string", "pattern": "^/"},
                            "interval": {"type": "string", "pattern": "^([0-9]+(ms|s|m|h))+$"},
                            "scheme": {"enum": ["http", "https"]},
                        },
                    },
                },
            },
        },
    },
}


def errors_of(validator, doc):
    return sorted(
        "/".join(str(p) for p in e.absolute_path) + ": " + e.message
        for e in validator.iter_errors(doc)
    )


class Checker:
    def __init__(self, agones_dir):
        self.crds = crd_schemas(os.path.join(agones_dir, "crds.yaml"))
        self.gsa = allocation_schema(os.path.join(agones_dir, "allocation.swagger.json"))

    def check_doc(self, doc):
        """The problems of one manifest (empty when it is valid)."""
        if not isinstance(doc, dict) or "apiVersion" not in doc or "kind" not in doc:
            return ["not a Kubernetes object (no apiVersion/kind)"]
        key = (doc["apiVersion"], doc["kind"])
        if key in self.crds:
            problems = errors_of(jsonschema.Draft7Validator(self.crds[key]), doc)
            if doc["kind"] == "Fleet" and not problems:
                template = doc["spec"]["template"]["spec"].get("template")
                if template is not None:
                    pod = {"apiVersion": "v1", "kind": "PodTemplate", "metadata": {"name": "t"}, "template": template}
                    problems += ["spec.template.spec.template: " + p for p in self.core(pod)]
            return problems
        if key == ("allocation.agones.dev/v1", "GameServerAllocation"):
            return errors_of(jsonschema.Draft7Validator(self.gsa), doc)
        if key == ("monitoring.coreos.com/v1", "PodMonitor"):
            return errors_of(jsonschema.Draft7Validator(PODMONITOR_SCHEMA), doc)
        if "." in doc["apiVersion"].split("/")[0] and not doc["apiVersion"].split("/")[0].endswith("k8s.io"):
            return [f"no schema for {doc['apiVersion']} {doc['kind']}"]
        return self.core(doc)

    @staticmethod
    def core(doc):
        try:
            kubernetes_validate.validate(doc, K8S_VERSION, strict=True)
            return []
        except kubernetes_validate.ValidationError as e:
            return ["/".join(str(p) for p in e.path) + ": " + e.message]
        except kubernetes_validate.SchemaNotFoundError as e:
            return [e.message]


def cross_check(docs):
    """References between the manifests that the schemas cannot see."""
    problems = []
    fleets = {d["metadata"]["name"]: d for d in docs if d.get("kind") == "Fleet"}
    pod_labels = {}
    for f in fleets.values():
        spec = f["spec"]["template"]["spec"]
        lists, counters = spec.get("lists") or {}, spec.get("counters") or {}
        for name in ("players",):
            if name not in lists:
                problems.append(f"Fleet {f['metadata']['name']}: no `{name}` List (the server tracks players in it)")
        if "sessions" not in counters:
            problems.append(f"Fleet {f['metadata']['name']}: no `sessions` Counter")
        for p in f["spec"].get("priorities") or []:
            if p["key"] not in (lists if p["type"] == "List" else counters):
                problems.append(f"Fleet priorities name {p['type']} {p['key']}, which the Fleet does not declare")
        pod_labels.update(spec.get("template", {}).get("metadata", {}).get("labels", {}))
    for d in docs:
        kind = d.get("kind")
        if kind == "FleetAutoscaler" and d["spec"]["fleetName"] not in fleets:
            problems.append(f"FleetAutoscaler {d['metadata']['name']}: no Fleet {d['spec']['fleetName']}")
        if kind == "GameServerAllocation":
            for sel in d["spec"].get("selectors", []):
                fleet = sel.get("matchLabels", {}).get("agones.dev/fleet")
                if fleet not in fleets:
                    problems.append(f"GameServerAllocation selects fleet {fleet!r}, which deploy/ does not define")
                    continue
                spec = fleets[fleet]["spec"]["template"]["spec"]
                for name in sel.get("lists", {}):
                    if name not in (spec.get("lists") or {}):
                        problems.append(f"GameServerAllocation selects on List {name!r}, not declared by Fleet {fleet}")
                for k, v in sel.get("matchLabels", {}).items():
                    tmpl = fleets[fleet]["spec"]["template"].get("metadata", {}).get("labels", {})
                    if k != "agones.dev/fleet" and tmpl.get(k) != v:
                        problems.append(f"GameServerAllocation matches label {k}={v}, which Fleet {fleet}'s GameServers do not start with")
        if kind in ("Service", "PodMonitor"):
            sel = d["spec"]["selector"]
            sel = sel.get("matchLabels", sel) if kind == "PodMonitor" else sel
            for k, v in sel.items():
                if pod_labels.get(k) != v:
                    problems.append(f"{kind} {d['metadata']['name']} selects {k}={v}, which no Fleet pod carries")
    return problems


def check_files(checker, paths):
    problems, docs = [], []
    for path in paths:
        try:
            file_docs = load_docs(path)
        except yaml.YAMLError as e:
            problems.append(f"{path}: not YAML: {e}")
            continue
        for i, doc in enumerate(file_docs):
            name = doc.get("metadata", {}).get("name") or doc.get("metadata", {}).get("generateName") if isinstance(doc, dict) else None
            for p in checker.check_doc(doc):
                problems.append(f"{path}: document {i + 1} ({doc.get('kind') if isinstance(doc, dict) else '?'} {name}): {p}")
            docs.append(doc)
    problems += cross_check([d for d in docs if isinstance(d, dict)])
    return problems, len(docs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agones", required=True, help="folder with crds.yaml and allocation.swagger.json")
    ap.add_argument("files", nargs="+")
    args = ap.parse_args()
    checker = Checker(args.agones)
    problems, n = check_files(checker, args.files)
    for p in problems:
        print(p)
    if problems:
        print(f"deploy-check: {len(problems)} problem(s) in {n} manifests")
        return 1
    print(f"deploy-check: {n} manifests valid ({', '.join(os.path.basename(f) for f in args.files)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
