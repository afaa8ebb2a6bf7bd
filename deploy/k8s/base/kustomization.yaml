# The demo on Kubernetes (docs/deploy.md): replicas of the image with one NVIDIA GPU each, and
# HAProxy in front with the same config as deploy/haproxy.cfg (sticky streams, readiness checks).
#   kubectl apply -k deploy/k8s/base            # GPU nodes (NVIDIA device plugin)
#   kubectl apply -k deploy/k8s/overlays/cpu    # no GPU: Mesa's llvmpipe on the node's cores
# Set the image with `kustomize edit set image ism-gi=REGISTRY/ism-gi:TAG` (or an overlay).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: ism-gi
resources:
  - ism.yaml
  - front.yaml
# kustomize reads no file outside this folder: haproxy.cfg here is a copy of deploy/haproxy.cfg
# (tests/test_k8s.py checks that they are the same). The name gets a hash of the content, so a
# changed config rolls the HAProxy pods.
configMapGenerator:
  - name: haproxy-config
    files:
      - haproxy.cfg
images:
  - name: ism-gi
    newTag: latest
