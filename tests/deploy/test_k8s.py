"""deploy/k8s/: valid against Kubernetes' own schemas (kubernetes-validate ships them, so this
runs offline) and consistent with the service and its image."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import kubernetes_validate
import pytest
import yaml

from app.api.main import create_app
from app.api.settings import ServiceSettings

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "deploy" / "k8s"
VERSION = kubernetes_validate.utils.latest_version()
MANIFESTS = sorted(K8S.glob("*.yaml"))


def documents() -> dict[str, dict]:
    """kind -> the manifest of that kind (one each)."""
    docs = {}
    for path in MANIFESTS:
        for doc in yaml.safe_load_all(path.read_text()):
            assert doc["kind"] not in docs, doc["kind"]
            docs[doc["kind"]] = doc
    return docs


@pytest.mark.parametrize("path", MANIFESTS, ids=lambda p: p.name)
def test_every_manifest_is_valid_kubernetes(path):
    for doc in yaml.safe_load_all(path.read_text()):
        kubernetes_validate.validate(doc, VERSION, strict=True)


def test_the_validator_refuses_a_broken_manifest():
    broken = copy.deepcopy(documents()["Deployment"])
    broken["spec"]["template"]["spec"]["containers"][0]["livenesProbe"] = {}  # a typo
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, VERSION, strict=True)


def test_the_fleet_is_wired_together():
    docs = documents()
    assert set(docs) == {"Deployment", "Service", "HorizontalPodAutoscaler",
                         "PodDisruptionBudget"}
    deployment, service, hpa = docs["Deployment"], docs["Service"], docs["HorizontalPodAutoscaler"]
    pod_labels = deployment["spec"]["template"]["metadata"]["labels"]
    assert deployment["spec"]["selector"]["matchLabels"].items() <= pod_labels.items()
    assert service["spec"]["selector"].items() <= pod_labels.items()
    assert docs["PodDisruptionBudget"]["spec"]["selector"]["matchLabels"].items() <= pod_labels.items()
    (container,) = deployment["spec"]["template"]["spec"]["containers"]
    ports = {p["name"]: p["containerPort"] for p in container["ports"]}
    assert service["spec"]["ports"][0]["targetPort"] in ports
    target = hpa["spec"]["scaleTargetRef"]
    assert (target["kind"], target["name"]) == ("Deployment", deployment["metadata"]["name"])
    assert [m["resource"]["name"] for m in hpa["spec"]["metrics"]] == ["cpu"]
    assert "cpu" in container["resources"]["requests"]  # utilisation is of the request


def test_the_pod_runs_the_service_as_configured():
    (container,) = documents()["Deployment"]["spec"]["template"]["spec"]["containers"]
    env = {e["name"]: e["value"] for e in container["env"]}
    settings = ServiceSettings(**{k.removeprefix("CITRUS_").lower(): v for k, v in env.items()})
    assert {p["containerPort"] for p in container["ports"]} == {settings.port}
    # one planning process per requested core
    assert settings.workers == int(container["resources"]["requests"]["cpu"])
    paths = {route.path for route in _routes(create_app(settings))}
    for probe, path in (("startupProbe", "/livez"), ("livenessProbe", "/livez"),
                        ("readinessProbe", "/readyz")):
        assert container[probe]["httpGet"]["path"] == path and path in paths
        assert container[probe]["httpGet"]["port"] in {p["name"] for p in container["ports"]}


def test_run_as_non_root_matches_the_images_numeric_user():
    pod = documents()["Deployment"]["spec"]["template"]["spec"]
    dockerfile = (ROOT / "Dockerfile").read_text()
    (user,) = re.findall(r"^USER\s+(\S+)", dockerfile, re.M)
    uid, _, gid = user.partition(":")
    assert uid.isdigit(), "runAsNonRoot can only verify a numeric USER"
    assert pod["securityContext"]["runAsNonRoot"] is True
    assert (pod["securityContext"]["runAsUser"], pod["securityContext"]["runAsGroup"]) == (
        int(uid), int(gid))


def _routes(app):
    from app.api.metrics import _flat_routes

    return list(_flat_routes(app.routes))
