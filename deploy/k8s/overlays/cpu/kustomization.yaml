# The same demo on nodes without a GPU: Mesa's llvmpipe renders on the pod's cores.
#   kubectl apply -k deploy/k8s/overlays/cpu
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
patches:
  # No GPU: no nvidia.com/gpu limit, no GPU node selector or toleration.
  - target:
      group: apps
      version: v1
      kind: Deployment
      name: ism
    patch: |-
      - op: remove
        path: /spec/template/spec/containers/0/resources/limits/nvidia.com~1gpu
      - op: remove
        path: /spec/template/spec/nodeSelector
      - op: remove
        path: /spec/template/spec/tolerations
  - path: cpu-replica.yaml
