"""The Kubernetes manifests (deploy/k8s/): each kustomization is rendered (`kubectl kustomize` where
kubectl exists, else a small stand-in for the few kustomize features the files use, checked against
kubectl where both exist), every object is validated offline against the Kubernetes schemas
(kubernetes-validate's bundled ones), and the invariants the deployment depends on are asserted."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")
kubernetes_validate = pytest.importorskip("kubernetes_validate")

ROOT = Path(__file__).resolve().parent.parent
K8S = ROOT / "deploy" / "k8s"
BASE, CPU = K8S / "base", K8S / "overlays" / "cpu"
KUBECTL = shutil.which("kubectl")
K8S_VERSION = "1.30.0"  # a release still in wide use; the objects use nothing newer
GPU = "nvidia.com/gpu"
SHUTDOWN_MARGIN_S = 10  # after the drain: uvicorn's graceful shutdown (3 s) and reaping the children


def kustomize_with_kubectl(folder: Path) -> list[dict]:
    result = subprocess.run([KUBECTL, "kustomize", str(folder)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return [obj for obj in yaml.safe_load_all(result.stdout) if obj]


def merge(target, patch):
    """A strategic merge patch, as far as these files need it: maps merge, lists of named maps merge
    by name (the patch's items first, as kustomize orders them), anything else is replaced."""
    if isinstance(target, dict) and isinstance(patch, dict):
        return {**target, **{k: merge(target[k], v) if k in target else v for k, v in patch.items()}}
    named = isinstance(target, list) and isinstance(patch, list) and all(
        isinstance(item, dict) and "name" in item for item in target + patch)
    if named:
        originals = {item["name"]: item for item in target}
        patched = [merge(originals[item["name"]], item) if item["name"] in originals else item for item in patch]
        return patched + [item for item in target if item["name"] not in {p["name"] for p in patch}]
    return patch


def apply_json_patch(obj: dict, operations: list[dict]) -> None:
    for operation in operations:
        *parents, last = [p.replace("~1", "/").replace("~0", "~") for p in operation["path"].split("/")[1:]]
        node = obj
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node[part]
        key = int(last) if isinstance(node, list) else last
        if operation["op"] == "remove":
            del node[key]
        else:
            node[key] = operation["value"]


def kustomize_by_hand(folder: Path) -> list[dict]:
    """resources, labels, configMapGenerator (files), images and patches, without name hashes."""
    spec = yaml.safe_load((folder / "kustomization.yaml").read_text())
    objects: list[dict] = []
    for resource in spec.get("resources", []):
        path = folder / resource
        objects += kustomize_by_hand(path) if path.is_dir() else [o for o in yaml.safe_load_all(path.read_text()) if o]
    for generator in spec.get("configMapGenerator", []):
        data = {Path(f).name: (folder / f).read_text() for f in generator["files"]}
        objects.append({"apiVersion": "v1", "kind": "ConfigMap", "metadata": {"name": generator["name"]}, "data": data})
    for pairs in spec.get("labels", []):
        for obj in objects:
            obj["metadata"].setdefault("labels", {}).update(pairs["pairs"])
    for image in spec.get("images", []):
        for container in containers(objects):
            if container["image"] == image["name"]:
                container["image"] = f"{image.get('newName', image['name'])}:{image['newTag']}"
    for patch in spec.get("patches", []):
        if "path" in patch:
            body = yaml.safe_load((folder / patch["path"]).read_text())
            target = {"kind": body["kind"], "name": body["metadata"]["name"]}
        else:
            body, target = yaml.safe_load(patch["patch"]), patch["target"]
        for i, obj in enumerate(objects):
            if obj["kind"] == target["kind"] and obj["metadata"]["name"] == target["name"]:
                if isinstance(body, list):
                    apply_json_patch(obj, body)
                else:
                    objects[i] = merge(obj, body)
    return objects


def render(folder: Path) -> list[dict]:
    return kustomize_with_kubectl(folder) if KUBECTL else kustomize_by_hand(folder)


def containers(objects: list[dict]) -> list[dict]:
    return [c for o in objects if o["kind"] == "Deployment" for c in o["spec"]["template"]["spec"]["containers"]]


def find(objects: list[dict], kind: str, name: str) -> dict:
    matches = [o for o in objects if o["kind"] == kind and o["metadata"]["name"] == name]
    assert len(matches) == 1, f"{kind} {name}: {len(matches)} objects"
    return matches[0]


def env_of(container: dict) -> dict[str, str]:
    return {e["name"]: e.get("value") for e in container.get("env", [])}


@pytest.fixture(scope="module", params=[BASE, CPU], ids=["base", "cpu"])
def rendered(request) -> tuple[Path, list[dict]]:
    return request.param, render(request.param)


def test_every_object_validates_against_the_kubernetes_schemas(rendered):
    folder, objects = rendered
    kinds = sorted(o["kind"] for o in objects)
    assert kinds == ["ConfigMap", "Deployment", "Deployment", "PodDisruptionBudget", "Service", "Service", "Service"]
    for obj in objects:
        kubernetes_validate.validate(obj, K8S_VERSION, strict=True)


def test_the_validation_can_fail():
    """A misspelt field, a missing one or a wrong type in a rendered object is caught."""
    deployment = find(render(BASE), "Deployment", "ism")
    misspelt, missing, wrong = (copy.deepcopy(deployment) for _ in range(3))
    misspelt["spec"]["template"]["spec"]["containers"][0]["readinessProbe"]["httpget"] = {"path": "/api/ready"}
    del missing["spec"]["selector"]
    wrong["spec"]["template"]["spec"]["terminationGracePeriodSeconds"] = "30"
    for broken in (misspelt, missing, wrong):
        with pytest.raises(kubernetes_validate.ValidationError):
            kubernetes_validate.validate(broken, K8S_VERSION, strict=True)


def test_the_replicas_probe_readiness_and_liveness_and_drain_within_the_grace_period(rendered):
    _, objects = rendered
    pod = find(objects, "Deployment", "ism")["spec"]["template"]["spec"]
    (container,) = pod["containers"]
    ports = {p["name"] for p in container["ports"]}
    assert container["readinessProbe"]["httpGet"]["path"] == "/api/ready"
    assert container["livenessProbe"]["httpGet"]["path"] == "/api/health"
    assert {container[p]["httpGet"]["port"] for p in ("readinessProbe", "livenessProbe", "startupProbe")} <= ports
    env = env_of(container)
    from server.settings import Settings

    drain_s = float(env.get("ISM_DRAIN_S") or getattr(Settings(), "drain_s", 10))
    assert pod["terminationGracePeriodSeconds"] >= drain_s + SHUTDOWN_MARGIN_S
    assert env["ISM_HOST"] == "0.0.0.0" and json.loads(env["ISM_ALLOWED_HOSTS"]) == ["*"]
    assert int(env["ISM_MAX_CLIENTS_PER_ADDRESS"]) > 8, "behind HAProxy every client has its address"
    assert env["NVIDIA_DRIVER_CAPABILITIES"] == "graphics,compute,utility"
    assert pod["securityContext"]["runAsNonRoot"] and container["securityContext"]["readOnlyRootFilesystem"]
    assert any(m["mountPath"] == env["HOME"] for m in container["volumeMounts"]), "caches need a writable HOME"


def test_the_base_asks_one_gpu_per_pod_and_the_cpu_overlay_none():
    base_pod = find(render(BASE), "Deployment", "ism")["spec"]["template"]["spec"]
    cpu_pod = find(render(CPU), "Deployment", "ism")["spec"]["template"]["spec"]
    assert base_pod["containers"][0]["resources"]["limits"][GPU] == 1
    assert env_of(base_pod["containers"][0])["ISM_REQUIRE_GPU"] == "1"
    assert "nodeSelector" in base_pod and "tolerations" in base_pod
    cpu = cpu_pod["containers"][0]
    assert GPU not in json.dumps(cpu_pod), "no GPU limit, node selector or toleration"
    assert env_of(cpu)["ISM_REQUIRE_GPU"] == "0" and "cpu" in cpu["resources"]["requests"]
    assert cpu["image"] == base_pod["containers"][0]["image"], "the same image"


def test_the_front_door_is_haproxy_with_the_same_config_over_the_headless_service(rendered):
    _, objects = rendered
    config = (ROOT / "deploy" / "haproxy.cfg").read_text()
    assert (BASE / "haproxy.cfg").read_text() == config, "deploy/k8s/base/haproxy.cfg is a copy of deploy/haproxy.cfg"
    (config_map,) = [o for o in objects if o["kind"] == "ConfigMap"]
    assert config_map["data"]["haproxy.cfg"] == config
    front = find(objects, "Deployment", "ism-front")["spec"]["template"]["spec"]
    (haproxy,) = front["containers"]
    mount = next(m for m in haproxy["volumeMounts"] if m["name"] == "config")
    volume = next(v for v in front["volumes"] if v["name"] == "config")
    assert volume["configMap"]["name"] == config_map["metadata"]["name"]
    assert haproxy["command"][-1] == f"{mount['mountPath']}/haproxy.cfg"
    # HAProxy resolves the headless Service's pods, ready or not (it checks /api/ready itself).
    headless = find(objects, "Service", "ism-replicas")["spec"]
    host, port = env_of(haproxy)["ISM_REPLICAS_DNS"].rsplit(":", 1)
    assert host.startswith("ism-replicas.$(POD_NAMESPACE).svc.") and int(port) == headless["ports"][0]["port"]
    assert headless["clusterIP"] == "None" and headless["publishNotReadyAddresses"] is True
    replica_labels = find(objects, "Deployment", "ism")["spec"]["template"]["metadata"]["labels"]
    for name in ("ism", "ism-replicas"):
        assert find(objects, "Service", name)["spec"]["selector"].items() <= replica_labels.items(), name
    front_labels = find(objects, "Deployment", "ism-front")["spec"]["template"]["metadata"]["labels"]
    assert find(objects, "Service", "ism-front")["spec"]["selector"].items() <= front_labels.items()
    compose = yaml.safe_load((ROOT / "deploy" / "compose.yaml").read_text())["services"]
    assert haproxy["image"] == compose["haproxy"]["image"]
    assert find(objects, "Deployment", "ism")["spec"]["template"]["spec"]["containers"][0]["image"] == \
        compose["ism"]["image"], "the image compose builds"


@pytest.mark.skipif(KUBECTL is None, reason="kubectl is not installed")
@pytest.mark.parametrize("folder", [BASE, CPU], ids=["base", "cpu"])
def test_the_stand_in_renders_what_kubectl_renders(folder):
    """Where kubectl is missing (CI) the stand-in renders; here both do, and agree (bar name hashes)."""

    def normal(objects: list[dict]) -> list[str]:
        text = [json.dumps(o, sort_keys=True) for o in objects]
        hashed = find(objects, "ConfigMap", next(o["metadata"]["name"] for o in objects if o["kind"] == "ConfigMap"))
        name = hashed["metadata"]["name"]
        return sorted(t.replace(f'"{name}"', '"haproxy-config"') for t in text)

    assert normal(kustomize_by_hand(folder)) == normal(kustomize_with_kubectl(folder))
