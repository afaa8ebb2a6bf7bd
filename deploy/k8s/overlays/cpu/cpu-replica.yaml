# llvmpipe renders with every core it is given: ask for them (no CPU limit: throttling stalls frames)
# and tell it how many threads to use; software rendering is what this overlay is for.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ism
spec:
  template:
    spec:
      containers:
        - name: ism
          env:
            - name: ISM_REQUIRE_GPU
              value: "0"
            - name: LP_NUM_THREADS
              value: "4"
            - name: ISM_STREAM_VPL_COUNT
              value: "128"
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
