# The replicas: one web process + render process per pod, on one GPU.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ism
  labels:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: replica
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: ism-gi
      app.kubernetes.io/component: replica
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0   # a new pod is ready before an old one drains (needs one spare GPU;
      maxSurge: 1         # on a full cluster use maxUnavailable: 1, maxSurge: 0)
  template:
    metadata:
      labels:
        app.kubernetes.io/name: ism-gi
        app.kubernetes.io/component: replica
    spec:
      # SIGTERM drains: /api/ready says 503 at once (HAProxy and the Service stop sending new users),
      # streams are closed with 1012 after their frame (the pages reconnect to another replica), REST
      # is served while streams remain (a render still running at the stop gets 503), and the server
      # exits within ISM_DRAIN_S (10) plus its own shutdown
      # (a few seconds). The grace period leaves room for both before the kubelet's SIGKILL. No
      # preStop hook: the drain itself is what takes the pod out of rotation, and HAProxy retries a
      # refused connection on another replica.
      terminationGracePeriodSeconds: 30
      # The Service "ism" would give every pod ISM_PORT=tcp://<ip>:8000 (Docker-style links), which the
      # server reads as its port setting and refuses; the container's own ISM_PORT below wins, but an
      # overlay or a copy without it would crash-loop: no service links (the server needs none).
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001   # the image's user "ism"
        seccompProfile:
          type: RuntimeDefault
      nodeSelector:
        nvidia.com/gpu.present: "true"   # GPU feature discovery's label
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: ism
          image: ism-gi
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8000
          env:
            - name: ISM_REPLICA_NAME   # what /api/health, X-ISM-Replica and the hello name
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: ISM_HOST
              value: 0.0.0.0
            - name: ISM_PORT
              value: "8000"
            - name: ISM_ALLOWED_HOSTS   # reached through HAProxy under any name; probes send localhost
              value: '["*"]'
            - name: ISM_MAX_CLIENTS
              value: "16"
            - name: ISM_MAX_CLIENTS_PER_ADDRESS   # behind HAProxy every client has its address
              value: "16"
            - name: FORWARDED_ALLOW_IPS   # uvicorn takes the client address from HAProxy's X-Forwarded-For
              value: "*"
            - name: ISM_DRAIN_S
              value: "10"
            - name: ISM_REQUIRE_GPU   # a pod that got no GPU fails loudly instead of rendering on llvmpipe
              value: "1"
            - name: NVIDIA_DRIVER_CAPABILITIES   # "graphics": the NVIDIA EGL vendor library is mounted
              value: graphics,compute,utility
            - name: HOME   # the root file system is read-only: caches (Mesa, references) go to /cache
              value: /cache
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
            limits:
              memory: 8Gi
              nvidia.com/gpu: 1
          # Readiness is /api/ready: 503 while draining, starting or without a free stream slot.
          readinessProbe:
            httpGet:
              path: /api/ready
              port: http
              httpHeaders:
                - name: Host
                  value: localhost
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 1
          # Liveness is /api/health, answered by the web process alone (never waits on a render).
          livenessProbe:
            httpGet:
              path: /api/health
              port: http
              httpHeaders:
                - name: Host
                  value: localhost
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          startupProbe:
            httpGet:
              path: /api/health
              port: http
              httpHeaders:
                - name: Host
                  value: localhost
            periodSeconds: 2
            failureThreshold: 60
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: cache
              mountPath: /cache
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: cache
          emptyDir:
            sizeLimit: 2Gi
        - name: tmp
          emptyDir: {}
---
# HAProxy finds the replicas here: one DNS A record per pod, ready or not (HAProxy checks /api/ready
# itself every 500 ms, faster than the kubelet; a full replica keeps its address, so its users' cookies
# still find it).
apiVersion: v1
kind: Service
metadata:
  name: ism-replicas
  labels:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: replica
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: replica
  ports:
    - name: http
      port: 8000
      targetPort: http
---
# REST renders inside the cluster without HAProxy (ready replicas only; not sticky: no streams here).
apiVersion: v1
kind: Service
metadata:
  name: ism
  labels:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: replica
spec:
  selector:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: replica
  ports:
    - name: http
      port: 8000
      targetPort: http
---
# A voluntary eviction (node drain, upgrade) takes one replica at a time; its users reconnect elsewhere.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: ism
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: ism-gi
      app.kubernetes.io/component: replica
